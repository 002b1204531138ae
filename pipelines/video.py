"""Episode video: the cell overview, the cell camera's annotated view and the counters, as an
H.264 MP4 that plays in browsers (yuv420p, +faststart).

Each frame (``video.width_px`` x ``video.height_px``, 1280 x 720 by default) holds:

- the **overview** (left): the cell seen by a camera framed from its geometry
  (pipelines/cell_overview.py), bins labelled with what they hold;
- the **inset** (top right): the last frame the cell camera gave the controller, with its
  detections: mask tint, class and score, and where perception put the grasp point and the jaw
  line (the closing direction, as wide as the jaws open for the object);
- the **panel** (below the inset): the outcome of every object so far, latest first;
- the **caption bar** (bottom): scenario, seed, phase, placed and missed counters, simulated time.

The recorder calls :meth:`EpisodeVideo.capture` at ``video.fps`` frames per *simulated* second
and the file plays at that rate, so playback is real time. Only the overview is rendered per
frame, colour only (app.sim.camera.render_rgb); the inset is drawn once per camera frame; the
frame buffer is reused; frames go to the ffmpeg binary that imageio-ffmpeg ships (libx264,
``veryfast`` preset) through a pipe, so encoding runs beside the simulation.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.sim import pinhole
from app.sim.camera import render_rgb
from pipelines.cell_overview import OVERVIEW_FOVY_DEG, overview_pose

MASK_ALPHA = 0.45
CLASS_COLOURS = ((255, 200, 0), (0, 200, 255), (255, 80, 200), (120, 255, 90), (255, 140, 60), (170, 120, 255))
OUTCOME_COLOURS = {"placed": (90, 220, 110), "wrong bin": (255, 170, 40)}  # every other outcome: red
FAIL_COLOUR = (255, 90, 80)
BACKGROUND = (28, 30, 34)
TEXT = (235, 235, 235)
DIM_TEXT = (160, 165, 170)
X264_PRESET = "veryfast"
X264_CRF = 23
FONT = 0  # cv2.FONT_HERSHEY_SIMPLEX


@dataclass(frozen=True)
class VideoLayout:
    """Where each part sits in a ``width_px`` x ``height_px`` frame [px]: the caption bar along the
    bottom, a right column ``column_px`` wide holding the inset (the camera's aspect) above the
    panel, and the overview filling the rest."""

    width_px: int
    height_px: int
    caption_px: int
    column_px: int
    inset_px: tuple[int, int]  # (width, height)

    @classmethod
    def for_frame(cls, width_px: int, height_px: int, camera_aspect: float) -> VideoLayout:
        """camera_aspect: the cell camera's width / height."""
        column = int(round(width_px * 0.325 / 16)) * 16
        return cls(width_px, height_px, max(28, int(round(height_px * 0.06))), column,
                   (column, int(round(column / camera_aspect))))

    @property
    def overview_px(self) -> tuple[int, int]:
        return self.width_px - self.column_px, self.height_px - self.caption_px

    @property
    def scale(self) -> float:
        """Text scale: 1 at 720 rows."""
        return self.height_px / 720.0


@dataclass
class FrameState:
    """What one frame shows besides the overview: the caption's fields, the outcomes so far
    (label, outcome) in order, and how many objects each bin holds."""

    scenario: str
    seed: int
    phase: str
    time_s: float
    placed: int
    missed: int
    objects: int
    outcomes: list[tuple[str, str]] = field(default_factory=list)
    bin_counts: dict[str, int] = field(default_factory=dict)


class EpisodeVideo:
    """Renders, composes and encodes the frames of one episode (module docstring).

    path: the MP4; layout: :class:`VideoLayout`; fps: frames per simulated second (the playback
    rate); classes: the detector's classes (their colours); world: the cell, for the overview's
    framing and the bins' places in it.
    """

    def __init__(self, path: Path, layout: VideoLayout, fps: float, classes: tuple[str, ...], world):
        import imageio_ffmpeg

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.layout = layout
        self.colours = {c: CLASS_COLOURS[i % len(CLASS_COLOURS)] for i, c in enumerate(classes)}
        W, H = layout.width_px, layout.height_px
        self._writer = imageio_ffmpeg.write_frames(
            str(self.path), (W, H), fps=fps, codec="libx264", pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
            quality=None, macro_block_size=16, ffmpeg_log_level="error",
            output_params=["-movflags", "+faststart", "-crf", str(X264_CRF), "-preset", X264_PRESET, "-threads", "1"])
        self._writer.send(None)
        self.frames = 0
        self.frame = np.zeros((H, W, 3), dtype=np.uint8)  # every frame is composed here, then piped as it is
        ow, oh = layout.overview_px
        T_base_view = overview_pose(world, ow, oh)
        self._view = pinhole.view_matrix_gl(T_base_view)
        self._projection = pinhole.projection_matrix_gl(ow, oh, OVERVIEW_FOVY_DEG, 0.1, 30.0)
        K = pinhole.intrinsics(ow, oh, OVERVIEW_FOVY_DEG)
        T_view_base = np.linalg.inv(T_base_view)
        self._bin_labels = {}  # bin name -> (u, v) [px] above its rim in the overview
        for name, b in world.bins.items():
            uv, _ = pinhole.project(K, pinhole.transform_points(T_view_base, [[*b.centre_xy_m, b.rim_height_m]]))
            self._bin_labels[name] = (int(uv[0, 0]), int(uv[0, 1]))
        self._inset = np.zeros((layout.inset_px[1], layout.inset_px[0], 3), dtype=np.uint8)
        self._inset_key = None

    def capture(self, world, state: FrameState, observation) -> None:
        """One frame of ``world`` now. observation: the recorder's last camera frame
        (``rgb``, ``time_s``, ``detections`` and their ``grasps``, ``K``, ``T_cam_base`` from the
        calibration), or None before the first."""
        import cv2

        L, f = self.layout, self.frame
        ow, oh = L.overview_px
        f[:oh, :ow] = render_rgb(world.sim, world.renderer, self._view, self._projection, ow, oh)
        s = L.scale
        for name, (u, v) in self._bin_labels.items():
            if 0 <= u < ow and 0 <= v < oh:
                _label(cv2, f, f"{name}: {state.bin_counts.get(name, 0)}", (u - int(40 * s), v - int(14 * s)),
                       0.55 * s, (20, 20, 20), (245, 245, 245))
        iw, ih = L.inset_px
        if observation is not None and self._inset_key is not observation:
            self._draw_inset(cv2, observation)
            self._inset_key = observation
        f[:ih, ow:ow + iw] = self._inset
        title = "cell camera: no frame yet" if observation is None else (
            f"cell camera at {observation.time_s:.1f} s: {len(observation.detections)} detected")
        cv2.putText(f, title, (ow + int(8 * s), int(22 * s)), FONT, 0.55 * s, (255, 255, 255), max(1, int(s)),
                    cv2.LINE_AA)
        self._draw_panel(cv2, state, ow, ih)
        self._draw_caption(cv2, state)
        self._writer.send(f)
        self.frames += 1

    def _draw_inset(self, cv2, obs) -> None:
        """The camera frame with its detections into the inset buffer: masks tinted at the frame's
        resolution, then outlines, labels, grasp points and jaw lines drawn at the inset's."""
        view = obs.rgb.copy()
        H, W = view.shape[:2]
        iw, ih = self.layout.inset_px
        k = iw / W  # frame pixels to inset pixels
        shown = [(d, g) for d, g in zip(obs.detections, obs.grasps) if d.mask.shape == (H, W) and d.mask.any()]
        for det, _ in shown:
            colour = np.array(self.colours.get(det.class_name, (255, 255, 255)), dtype=np.float32)
            view[det.mask] = ((1 - MASK_ALPHA) * view[det.mask] + MASK_ALPHA * colour).astype(np.uint8)
        self._inset[:] = cv2.resize(view, (iw, ih), interpolation=cv2.INTER_AREA)
        for det, grasp in shown:
            colour = tuple(int(c) for c in self.colours.get(det.class_name, (255, 255, 255)))
            small = cv2.resize(det.mask.astype(np.uint8), (iw, ih), interpolation=cv2.INTER_NEAREST)
            contours, _ = cv2.findContours(small, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(self._inset, contours, -1, colour, 1, cv2.LINE_AA)
            x0, y0 = int(det.box_xyxy[0] * k), int(det.box_xyxy[1] * k)
            _label(cv2, self._inset, f"{det.class_name} {det.score:.2f}", (x0, max(14, y0 - 6)), 0.45, colour,
                   (20, 20, 24))
            if grasp is not None:
                self._draw_grasp(cv2, self._inset, grasp, obs, k)

    @staticmethod
    def _draw_grasp(cv2, image: np.ndarray, grasp, obs, scale: float) -> None:
        """The grasp point (a cross) and the jaw line: the closing axis (TCP y) through it, as long
        as the object is wide plus the jaws' clearance, projected through the calibrated camera
        pose and K, then ``scale``d to ``image``."""
        T = grasp.T_base_tcp
        half = grasp.width_m / 2 + 0.015
        ends = np.array([T[:3, 3], T[:3, 3] - half * T[:3, 1], T[:3, 3] + half * T[:3, 1]])
        uv, z = pinhole.project(obs.K, pinhole.transform_points(obs.T_cam_base, ends))
        if not np.all(z > 0):
            return
        (cu, cv), a, b = (tuple(int(round(x * scale)) for x in p) for p in uv)
        cv2.line(image, a, b, (255, 255, 255), 2, cv2.LINE_AA)
        cv2.circle(image, a, 3, (255, 255, 255), -1)
        cv2.circle(image, b, 3, (255, 255, 255), -1)
        cv2.drawMarker(image, (cu, cv), (255, 40, 40), cv2.MARKER_CROSS, 12, 2)

    def _draw_panel(self, cv2, state: FrameState, x0: int, y0: int) -> None:
        L, f, s = self.layout, self.frame, self.layout.scale
        f[y0:L.height_px - L.caption_px, x0:] = BACKGROUND
        line_px = int(22 * s)
        y = y0 + int(26 * s)
        cv2.putText(f, "outcomes, latest first", (x0 + int(10 * s), y), FONT, 0.55 * s, DIM_TEXT, 1, cv2.LINE_AA)
        bottom = L.height_px - L.caption_px - int(6 * s)
        for label, outcome in reversed(state.outcomes):
            y += line_px
            if y > bottom:
                break
            colour = OUTCOME_COLOURS.get(outcome, FAIL_COLOUR)
            cv2.putText(f, f"{label}: {outcome}", (x0 + int(10 * s), y), FONT, 0.5 * s, colour, 1, cv2.LINE_AA)

    def _draw_caption(self, cv2, state: FrameState) -> None:
        L, f, s = self.layout, self.frame, self.layout.scale
        top = L.height_px - L.caption_px
        f[top:] = (12, 12, 14)
        y = top + int(L.caption_px * 0.68)
        text = (f"{state.scenario}   seed {state.seed}   {state.phase}   placed {state.placed}/{state.objects}   "
                f"missed {state.missed}")
        cv2.putText(f, text, (int(12 * s), y), FONT, 0.7 * s, TEXT, max(1, int(round(1.4 * s))), cv2.LINE_AA)
        clock = f"t = {state.time_s:6.1f} s"
        (w, _), _ = cv2.getTextSize(clock, FONT, 0.7 * s, max(1, int(round(1.4 * s))))
        cv2.putText(f, clock, (L.width_px - w - int(14 * s), y), FONT, 0.7 * s, TEXT, max(1, int(round(1.4 * s))),
                    cv2.LINE_AA)

    def close(self) -> Path:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        return self.path


def _label(cv2, image: np.ndarray, text: str, origin: tuple[int, int], scale: float, colour, background) -> None:
    """Text on a filled box (readable over any part of the scene)."""
    (w, h), base = cv2.getTextSize(text, FONT, scale, 1)
    x, y = origin
    cv2.rectangle(image, (x - 3, y - h - 4), (x + w + 3, y + base), background, -1)
    cv2.putText(image, text, (x, y), FONT, scale, colour, 1, cv2.LINE_AA)
