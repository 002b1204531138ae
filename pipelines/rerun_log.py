"""The episode as a Rerun recording (``graspdemo run --rerun``: ``<scenario>_seed<S>.rrd``).

Everything is on the ``sim_time`` timeline (simulated seconds since the episode's start), in the
robot base frame (``world``, z up):

- ``world/belt``, ``world/bins/<name>``: the belt and the bins, as boxes (static);
- ``world/camera``: the camera at its *calibrated* pose, perception's view (Transform3D and
  Pinhole, static), with ``rgb`` (the frame the controller got, JPEG), ``depth`` [mm] and
  ``segmentation`` (the detections' instance masks, labelled with class and score) at each
  camera frame, at most ``video.fps`` a second;
- ``world/camera_true``: the camera's true pose beside it (Transform3D and Pinhole, static);
- ``world/perceived/clouds`` and ``/jaws``: each camera frame's detections as point clouds
  through the calibration (decimated, coloured by class) and their grasps' jaw boxes (oriented,
  as wide as the jaws open for the object);
- ``world/grasp`` (and ``/jaws``): the grasp pose of each attempt, axes and jaw box;
- ``world/robot/tcp``, ``world/robot/tcp_path``: the TCP's pose and its path over the last
  TRAIL_S, ``video.fps`` a second;
- ``robot/joints/<name>``: the arm's measured joint positions [rad], scalars, ``video.fps`` a second;
- ``events``: each attempt, each object's outcome and the episode's end, as text log lines.

The file also carries the viewer's default layout: the 3D view beside the camera's view, the
joints and the events, on the ``sim_time`` timeline.

Images are compressed (JPEG, PNG depth) and clouds decimated to at most CLOUD_POINTS per object,
so that the default episode's file stays within a few tens of MB. rerun is imported here only:
runs without ``--rerun`` never load it. The file format goes with the viewer's version: open it
with the ``rerun`` viewer of the pinned rerun-sdk.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

APPLICATION_ID = "graspdemo"
TIMELINE = "sim_time"
CLOUD_POINTS = 400  # per object, at most
JPEG_QUALITY = 80
TRAIL_S = 4.0  # the TCP path shown behind the TCP [s]
JOINT_BATCH = 256  # joint samples sent together (one chunk)
JAW_DEPTH_M = 0.04  # the jaw box's height along the approach axis [m]
JAW_THICKNESS_M = 0.012  # ... and along the jaw faces, per finger [m]
BELT_SLAB_M = 0.04  # the belt drawn as a slab this thick under its carrying surface [m]
CLASS_COLOURS = ((255, 200, 0), (0, 200, 255), (255, 80, 200), (120, 255, 90), (255, 140, 60), (170, 120, 255))
CALIBRATED_COLOUR = (80, 200, 255)
TRUE_COLOUR = (255, 120, 60)


def _quaternion_xyzw(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(R, dtype=float)[:3, :3]).as_quat()


class RerunLog:
    """One episode's recording, written to ``path`` as it goes (module docstring).

    scenario: its name, seed and video rate; world: the cell (belt, bins, camera, arm);
    T_base_cam (4, 4): the calibrated camera pose perception uses.
    """

    def __init__(self, path: Path, scenario, seed: int, world, T_base_cam: np.ndarray):
        import rerun as rr

        self.rr = rr
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"{scenario.name}_seed{seed}")
        self.rec.save(str(self.path))
        self.rec.send_recording_name(f"{scenario.name}, seed {seed}")
        self.classes = tuple(world.config.classes)
        self.min_frame_s = 1.0 / scenario.video.fps
        self._last_image_s = -np.inf
        self.joint_names = list(world.chain.joint_names)
        self._joints: list[tuple[float, np.ndarray]] = []
        self._trail: list[tuple[float, np.ndarray]] = []
        self._static(world, np.asarray(T_base_cam, dtype=float))
        self.rec.send_blueprint(self._layout())

    def _layout(self):
        """The viewer's default layout: the cell in 3D, beside the camera's view, the joints and
        the events."""
        import rerun.blueprint as rrb

        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Spatial3DView(name="cell (robot base frame)", origin="world"),
                rrb.Vertical(rrb.Spatial2DView(name="cell camera", origin="world/camera"),
                             rrb.TimeSeriesView(name="joints [rad]", origin="robot/joints"),
                             rrb.TextLogView(name="events", origin="events"), row_shares=[3, 2, 2]),
                column_shares=[3, 2]),
            rrb.TimePanel(timeline=TIMELINE), collapse_panels=True)

    # -- the scene ------------------------------------------------------------------------------
    def _static(self, world, T_base_cam: np.ndarray) -> None:
        rr, rec = self.rr, self.rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        c = world.conveyor
        if c is not None:
            centre = c.pick_point - c.config.pick_offset_m * c.direction
            half_h = BELT_SLAB_M / 2
            yaw = np.arctan2(c.direction[1], c.direction[0])
            rec.log("world/belt", rr.Boxes3D(centers=[[centre[0], centre[1], c.pick_point[2] - half_h]],
                                             half_sizes=[[c.config.length_m / 2, c.config.width_m / 2, half_h]],
                                             rotation_axis_angles=[rr.RotationAxisAngle([0, 0, 1], radians=yaw)],
                                             colors=[(90, 90, 100)], labels=["belt"]), static=True)
            rec.log("world/belt/pick_line", rr.LineStrips3D(
                [[c.pick_point - c.lateral * c.config.width_m / 2, c.pick_point + c.lateral * c.config.width_m / 2]],
                colors=[(255, 220, 0)], labels=["pick line"]), static=True)
        for name, b in world.bins.items():
            h = b.rim_height_m / 2
            rec.log(f"world/bins/{name}", rr.Boxes3D(
                centers=[[b.centre_xy_m[0], b.centre_xy_m[1], h]],
                half_sizes=[[b.inner_size_m[0] / 2, b.inner_size_m[1] / 2, h]],
                colors=[self._colour(b.class_name)], labels=[f"bin {name}"]), static=True)
        cam = world.camera
        K, W, H = cam.K, cam.config.width_px, cam.config.height_px
        for entity, T, colour in (("world/camera", T_base_cam, CALIBRATED_COLOUR),
                                  ("world/camera_true", cam.T_base_cam, TRUE_COLOUR)):
            rec.log(entity, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), static=True)
            rec.log(entity, rr.Pinhole(image_from_camera=K, resolution=[W, H], camera_xyz=rr.ViewCoordinates.RDF,
                                       image_plane_distance=0.3, color=colour), static=True)
        rec.log("world/camera_true/label", rr.Points3D([[0, 0, 0]], labels=["true camera pose"], colors=[TRUE_COLOUR]),
                static=True)
        rec.log("world/camera/segmentation", rr.AnnotationContext([(0, "background", (0, 0, 0, 0))]), static=True)

    def _colour(self, class_name: str) -> tuple[int, int, int]:
        i = self.classes.index(class_name) if class_name in self.classes else len(self.classes)
        return CLASS_COLOURS[i % len(CLASS_COLOURS)]

    def _time(self, t_s: float) -> None:
        self.rec.set_time(TIMELINE, duration=float(t_s))

    # -- what happened ----------------------------------------------------------------------------
    def camera_frame(self, view) -> None:
        """A frame the controller got (pipelines.camera_view.CameraView): images at most at the video
        rate; the perceived clouds and grasps."""
        if view.time_s - self._last_image_s < self.min_frame_s - 1e-9:
            return
        self._last_image_s = view.time_s
        rr, rec = self.rr, self.rec
        self._time(view.time_s)
        rec.log("world/camera/rgb", rr.Image(view.rgb).compress(jpeg_quality=JPEG_QUALITY))
        depth_mm = np.clip(np.nan_to_num(view.depth_m, nan=0.0) * 1000.0, 0, 65535).astype(np.uint16)
        rec.log("world/camera/depth", rr.DepthImage(depth_mm, meter=1000.0).compress())
        seg = np.zeros(view.depth_m.shape, dtype=np.uint16)
        entries = [(0, "background", (0, 0, 0, 0))]
        points, colours, jaws = [], [], []
        for k, (det, obj) in enumerate(zip(view.detections, view.perceived()), start=1):
            seg[det.mask] = k
            colour = self._colour(det.class_name)
            entries.append((k, f"{det.class_name} {det.score:.2f}", colour))
            if obj is None:
                continue
            pts = obj.points_base
            if len(pts) > CLOUD_POINTS:
                pts = pts[np.linspace(0, len(pts) - 1, CLOUD_POINTS).astype(int)]
            points.append(pts)
            colours.append(np.tile(colour, (len(pts), 1)))
            jaws.append((obj.grasp, f"{det.class_name} {det.score:.2f}", colour))
        rec.log("world/camera/segmentation", rr.AnnotationContext(entries))
        rec.log("world/camera/segmentation", rr.SegmentationImage(seg))
        if points:
            rec.log("world/perceived/clouds", rr.Points3D(np.concatenate(points), colors=np.concatenate(colours),
                                                          radii=0.003))
        else:
            rec.log("world/perceived/clouds", rr.Clear(recursive=False))
        if jaws:
            rec.log("world/perceived/jaws", rr.Boxes3D(
                centers=[g.T_base_tcp[:3, 3] for g, _, _ in jaws],
                half_sizes=[self._jaw_half_sizes(g.width_m) for g, _, _ in jaws],
                quaternions=[rr.Quaternion(xyzw=_quaternion_xyzw(g.T_base_tcp)) for g, _, _ in jaws],
                labels=[label for _, label, _ in jaws], colors=[c for _, _, c in jaws]))
        else:
            rec.log("world/perceived/jaws", rr.Clear(recursive=False))

    @staticmethod
    def _jaw_half_sizes(width_m: float) -> list[float]:
        """TCP frame: x along the jaw faces, y the closing direction, z the approach."""
        return [JAW_THICKNESS_M / 2, width_m / 2 + 0.015, JAW_DEPTH_M / 2]

    def arm_state(self, t_s: float, world) -> None:
        """The arm's measured joints (batched) and its TCP pose and recent path."""
        rr, rec = self.rr, self.rec
        q = world.arm.q()
        self._joints.append((t_s, q))
        if len(self._joints) >= JOINT_BATCH:
            self._send_joints()
        T = world.chain.forward(q)
        self._time(t_s)
        rec.log("world/robot/tcp", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), rr.TransformAxes3D(0.12))
        self._trail.append((t_s, T[:3, 3].copy()))
        while self._trail and self._trail[0][0] < t_s - TRAIL_S:
            self._trail.pop(0)
        if len(self._trail) > 1:
            rec.log("world/robot/tcp_path", rr.LineStrips3D([[p for _, p in self._trail]], colors=[(255, 255, 255)]))

    def _send_joints(self) -> None:
        if not self._joints:
            return
        rr = self.rr
        times = [t for t, _ in self._joints]
        q = np.array([q for _, q in self._joints])
        for j, name in enumerate(self.joint_names):
            rr.send_columns(f"robot/joints/{name}", indexes=[rr.TimeColumn(TIMELINE, duration=times)],
                            columns=rr.Scalars.columns(scalars=q[:, j]), recording=self.rec)
        self._joints.clear()

    def attempt(self, t_s: float, att, rec_row) -> None:
        """An attempt the controller finished: its grasp pose and a line in the events."""
        rr, rec = self.rr, self.rec
        self._time(t_s)
        if att.grasp_T_base_tcp is not None:
            T = np.asarray(att.grasp_T_base_tcp, dtype=float)
            rec.log("world/grasp", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), rr.TransformAxes3D(0.1))
            width = att.grasp_width_m if np.isfinite(att.grasp_width_m) else 0.05
            rec.log("world/grasp/jaws", rr.Boxes3D(half_sizes=[self._jaw_half_sizes(width)],
                                                   colors=[self._colour(att.class_name)],
                                                   labels=[f"attempt {att.index + 1}: {att.class_name}"]))
        text = f"attempt {att.index + 1} (track {att.track}, {att.class_name} {att.score:.2f}): {att.result}"
        if att.reason:
            text += f" ({att.reason})"
        if rec_row is not None:
            text += f"; object {rec_row.index + 1} ({rec_row.true_class}) {rec_row.outcome}"
            if rec_row.outcome == "placed":
                text += f" in bin {rec_row.placed_bin}" + ("" if rec_row.correct else " (wrong bin)")
        level = "INFO" if rec_row is not None and rec_row.correct else "WARN"
        rec.log("events", rr.TextLog(text, level=level))

    def outcome(self, t_s: float, row) -> None:
        """An object the scorer settled without an attempt finishing (missed, fell)."""
        self._time(t_s)
        self.rec.log("events", self.rr.TextLog(f"object {row.index + 1} ({row.true_class}): {row.outcome}"
                                               + (f" ({row.reason})" if row.reason else ""), level="WARN"))

    def close(self, t_s: float, text: str) -> Path:
        self._send_joints()
        self._time(t_s)
        self.rec.log("events", self.rr.TextLog(text, level="INFO"))
        self.rec.flush()
        self.rec.disconnect()
        return self.path
