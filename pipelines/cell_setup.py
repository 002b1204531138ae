"""What a run needs before its first frame: the camera extrinsics and the detector.

Both the episodes and ``graspdemo eval-grasp`` use these, so the two read a calibration file,
calibrate in the cell, and build a detector the same way. Perception always uses the *estimated*
T_base_cam returned here, never the simulator's true camera pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.sim import pinhole

DETECTOR_KINDS = ("oracle", "maskrcnn")


@dataclass(frozen=True)
class Extrinsics:
    """T_base_cam (4, 4): the camera pose in the robot base frame; method: the estimator that
    produced it; source: "file" or "sim"; poses: sphere poses used (sim only)."""

    T_base_cam: np.ndarray
    method: str
    source: str
    poses: int | None = None


def extrinsics(calibration_file=None, *, camera, seed: int, poses: int, method: str | None = None,
               depth_noise_mm: float | None = None, renderer: str | None = None, cell=None) -> Extrinsics:
    """Read ``calibration_file`` (docs/calibration.md; refused as :func:`read_checked_calibration`
    says), or calibrate in the simulated cell now:
    the sphere tool at ``poses`` poses seen by ``camera`` (app.sim.config.CameraConfig), with
    ``depth_noise_mm`` (sigma at 1 m), estimator ``method``, in ``cell`` (None: the default cell).
    Arguments left None take pipelines.sim_calibration.SimCalibrationConfig's defaults."""
    if calibration_file:
        record, _ = read_checked_calibration(calibration_file, camera=camera, cell=cell)
        return Extrinsics(record.T_base_cam, record.method, "file")
    from pipelines.sim_calibration import SimCalibrationConfig, calibrate_in_sim

    given = {"method": method, "depth_noise_mm": depth_noise_mm, "renderer": renderer, "cell": cell}
    config = SimCalibrationConfig(poses=poses, seed=seed, camera=camera,
                                  **{k: v for k, v in given.items() if v is not None})
    report, _, _, calibration = calibrate_in_sim(config)
    return Extrinsics(np.linalg.inv(calibration.T_cam_base), calibration.method, "sim", report["poses_used"])


def belt_pick_point(cell) -> np.ndarray:
    """The belt's pick point (3,) [m] in the robot-base frame, from the cell's configuration alone
    (what app.sim.conveyor.Conveyor.pick_point gives once built): ``pick_offset_m`` downstream of
    the belt centre, on its top. A cell without a belt: the camera's target."""
    belt = cell.belt
    if belt is None:
        return np.asarray(cell.camera.target_m, dtype=float)
    yaw = np.radians(belt.yaw_deg)
    return np.array([belt.centre_xy_m[0] + belt.pick_offset_m * np.cos(yaw),
                     belt.centre_xy_m[1] + belt.pick_offset_m * np.sin(yaw), belt.top_height_m])


def check_sees_point(T_base_cam: np.ndarray, camera, point, label: str, whose: str = "the calibrated camera") -> None:
    """ValueError starting with ``label`` unless ``point`` (3,) [m, base frame], the belt's pick
    point, projects, with the intrinsics of ``camera`` (app.sim.config.CameraConfig) and the pose
    T_base_cam, inside the image and between the near and far planes. ``whose`` names the pose in
    the message."""
    W, H = camera.width_px, camera.height_px
    K = pinhole.intrinsics(W, H, camera.fovy_deg)
    point = np.asarray(point, dtype=float)
    uv, depth = pinhole.project(K, pinhole.transform_points(np.linalg.inv(T_base_cam), point))
    (u, v), z = uv[0], float(depth[0])
    in_image = -0.5 <= u <= W - 0.5 and -0.5 <= v <= H - 0.5
    if camera.near_m <= z <= camera.far_m and in_image:
        return
    xyz = ", ".join(f"{c:.3g}" for c in point)
    where = (f"behind the camera (depth {z:.3g} m)" if z <= 0 else f"at pixel ({u:.4g}, {v:.4g}), depth {z:.4g} m")
    raise ValueError(f"{label}: {whose} does not see the pick zone: the belt's pick point ({xyz}) m lands {where}; "
                     f"expected inside the {W}x{H} image, {camera.near_m:g} to {camera.far_m:g} m in front of the "
                     "camera")


def read_checked_calibration(path, *, camera=None, cell=None, option: str | None = None):
    """Read a calibration file and refuse an implausible one; returns (record, warnings).

    Refused with a ValueError naming ``option`` (e.g. "--calibration") and the file: what
    app.calibration.read_calibration refuses, what app.calibration.sanity.check_record refuses
    (millimetres, a camera kilometres away, large residuals, ...), and a camera that does not see
    the belt's pick point (:func:`check_sees_point`; ``cell``: app.sim.config.CellConfig, None the
    default cell; ``camera``: its intrinsics, default the cell's). warnings: the sanity warnings'
    messages."""
    from app.calibration import check_record, read_calibration

    label = f"{option} {path}" if option else str(path)
    try:
        record = read_calibration(path)
    except ValueError as exc:
        raise ValueError(f"{option} {exc}" if option else str(exc)) from None
    report = check_record(record)
    report.raise_if_refused(label)
    if cell is None:
        from app.sim.config import CellConfig

        cell = CellConfig()
    check_sees_point(record.T_base_cam, camera or cell.camera, belt_pick_point(cell), label,
                     "the calibrated camera (is this a calibration of this cell's camera, in metres?)")
    return record, [w.message for w in report.warnings]


def check_cell_camera(cell, label: str) -> None:
    """ValueError starting with ``label`` unless the cell's camera has a pose (eye and target
    apart, up not along the view) from which it sees the belt's pick point."""
    c = cell.camera
    try:
        T_base_cam = pinhole.look_at(c.eye_m, c.target_m, c.up)
    except ValueError as exc:
        raise ValueError(f"{label}: camera.eye_m {list(c.eye_m)}, camera.target_m {list(c.target_m)}: "
                         f"{str(exc).removeprefix('look_at: ')}") from None
    check_sees_point(T_base_cam, c, belt_pick_point(cell), label,
                     f"the camera at camera.eye_m {list(c.eye_m)} looking at camera.target_m {list(c.target_m)}")


def extrinsic_errors(T_base_cam: np.ndarray, T_base_cam_true: np.ndarray) -> dict:
    """The estimate against the simulator's true camera pose (evaluation only): translation [mm]
    and rotation [deg] of T_cam_base."""
    from app.calibration import rotation_error_deg, translation_error_mm

    T_cam_base, T_cam_base_true = np.linalg.inv(T_base_cam), np.linalg.inv(T_base_cam_true)
    return {"translation_error_mm": translation_error_mm(T_cam_base, T_cam_base_true),
            "rotation_error_deg": rotation_error_deg(T_cam_base, T_cam_base_true)}


def load_learned_detector(weights=None, scoring: str = "class"):
    """The shipped (or ``weights``) Mask R-CNN, scoring its detections by ``scoring`` ("class" or
    "objectness", detectors.model); a missing or bad file fails here, before any work."""
    from detectors import DEFAULT_WEIGHTS
    from detectors.predictor import MaskRCNNDetector

    return MaskRCNNDetector.load(weights or DEFAULT_WEIGHTS, scoring=scoring)


def make_detector(kind: str, world, learned=None, scoring: str = "class"):
    """A frame detector (``detect(frame) -> list[Detection]``): "oracle" (the segmentation buffer
    and the world's object registry) or "maskrcnn" (the learned model on frame.rgb, loaded with
    ``scoring``, a scenario's ``detector_scoring``; ``learned``: an already loaded
    :func:`load_learned_detector`, used with the scoring it was loaded with)."""
    from detectors.oracle import OracleDetector, frame_detector

    if kind == "maskrcnn":
        return frame_detector(learned if learned is not None else load_learned_detector(scoring=scoring))
    if kind == "oracle":
        return OracleDetector.for_world(world)
    raise ValueError(f"detector: got {kind!r}; expected one of {', '.join(DETECTOR_KINDS)}")
