"""Episode video: an overview of the cell beside the cell camera's view, annotated, as H.264 MP4.

Frames are rendered every k physics steps at a modest size (rendering dominates the wall time)
and piped to the ffmpeg binary that imageio-ffmpeg ships: libx264, yuv420p (what browsers
play), +faststart. The cell camera's view carries the latest detections (mask tint, centroid,
class and score) while they are current, and every frame the phase and the counters.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from app.sim import pinhole
from app.sim.camera import render_rgbd

OVERVIEW_EYE_M = (-1.9, -2.6, 3.0)
OVERVIEW_TARGET_M = (0.3, 0.0, 0.7)
OVERVIEW_FOVY_DEG = 55.0
MASK_ALPHA = 0.45
CLASS_COLOURS = ((255, 200, 0), (0, 200, 255), (255, 80, 200), (120, 255, 90), (255, 140, 60), (170, 120, 255))


class EpisodeVideo:
    """Renders and encodes frames; ``capture(world, state)`` once every ``every_steps`` steps.

    width_px, height_px: each view's size; fps: playback rate (240 / every_steps plays in real time).
    """

    def __init__(self, path: Path, width_px: int, height_px: int, fps: float, classes: tuple[str, ...]):
        import imageio_ffmpeg

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.W, self.H = width_px, height_px
        self.colours = {c: CLASS_COLOURS[i % len(CLASS_COLOURS)] for i, c in enumerate(classes)}
        self._writer = imageio_ffmpeg.write_frames(
            str(self.path), (2 * width_px, height_px), fps=fps, codec="libx264", pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p", macro_block_size=16, ffmpeg_log_level="error",
            output_params=["-movflags", "+faststart", "-crf", "26", "-preset", "veryfast"])
        self._writer.send(None)
        self.frames = 0
        self._overview_view = pinhole.view_matrix_gl(pinhole.look_at(OVERVIEW_EYE_M, OVERVIEW_TARGET_M))
        self._overview_proj = pinhole.projection_matrix_gl(width_px, height_px, OVERVIEW_FOVY_DEG, 0.1, 20.0)
        self._cam = None

    def capture(self, world, phase: str, detections: list, caption: str) -> None:
        """One frame of ``world`` now; ``detections``: (Detection, colour key) pairs to draw."""
        import cv2

        sim = world.sim
        overview, _, _ = render_rgbd(sim, world.renderer, self._overview_view, self._overview_proj, self.W, self.H,
                                     0.1, 20.0)
        if self._cam is None:
            c = world.camera.config
            self._cam = (pinhole.view_matrix_gl(world.camera.T_base_cam),
                         pinhole.projection_matrix_gl(self.W, self.H, c.fovy_deg, c.near_m, c.far_m))
        view, _, _ = render_rgbd(sim, world.renderer, *self._cam, self.W, self.H, 0.3, 6.0)
        view = view.copy()
        for det in detections:
            self._draw_detection(cv2, view, det)
        overview = np.ascontiguousarray(overview)
        cv2.putText(overview, phase, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (20, 20, 20), 2)
        cv2.putText(overview, caption, (8, self.H - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (20, 20, 20), 1)
        cv2.putText(view, "cell camera", (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1)
        frame = np.concatenate([overview, view], axis=1)
        self._writer.send(np.ascontiguousarray(frame, dtype=np.uint8).tobytes())
        self.frames += 1

    def _draw_detection(self, cv2, view: np.ndarray, det) -> None:
        mask = cv2.resize(det.mask.astype(np.uint8), (self.W, self.H), interpolation=cv2.INTER_NEAREST).astype(bool)
        if not mask.any():
            return
        colour = np.array(self.colours.get(det.class_name, (255, 255, 255)), dtype=np.float32)
        view[mask] = ((1 - MASK_ALPHA) * view[mask] + MASK_ALPHA * colour).astype(np.uint8)
        ys, xs = np.nonzero(mask)
        u, v = int(round(xs.mean())), int(round(ys.mean()))
        cv2.drawMarker(view, (u, v), (255, 255, 255), cv2.MARKER_CROSS, 10, 2)
        cv2.putText(view, f"{det.class_name} {det.score:.2f}", (u + 6, v - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    tuple(int(c) for c in colour), 1)

    def close(self) -> Path:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        return self.path
