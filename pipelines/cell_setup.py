"""What a run needs before its first frame: the camera extrinsics and the detector.

Both the episodes and ``graspdemo eval-grasp`` use these, so the two read a calibration file,
calibrate in the cell, and build a detector the same way. Perception always uses the *estimated*
T_base_cam returned here, never the simulator's true camera pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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
    """Read ``calibration_file`` (docs/calibration.md), or calibrate in the simulated cell now:
    the sphere tool at ``poses`` poses seen by ``camera`` (app.sim.config.CameraConfig), with
    ``depth_noise_mm`` (sigma at 1 m), estimator ``method``, in ``cell`` (None: the default cell).
    Arguments left None take pipelines.sim_calibration.SimCalibrationConfig's defaults."""
    if calibration_file:
        from app.calibration import read_calibration

        record = read_calibration(calibration_file)
        return Extrinsics(record.T_base_cam, record.method, "file")
    from pipelines.sim_calibration import SimCalibrationConfig, calibrate_in_sim

    given = {"method": method, "depth_noise_mm": depth_noise_mm, "renderer": renderer, "cell": cell}
    config = SimCalibrationConfig(poses=poses, seed=seed, camera=camera,
                                  **{k: v for k, v in given.items() if v is not None})
    report, _, _, calibration = calibrate_in_sim(config)
    return Extrinsics(np.linalg.inv(calibration.T_cam_base), calibration.method, "sim", report["poses_used"])


def extrinsic_errors(T_base_cam: np.ndarray, T_base_cam_true: np.ndarray) -> dict:
    """The estimate against the simulator's true camera pose (evaluation only): translation [mm]
    and rotation [deg] of T_cam_base."""
    from app.calibration import rotation_error_deg, translation_error_mm

    T_cam_base, T_cam_base_true = np.linalg.inv(T_base_cam), np.linalg.inv(T_base_cam_true)
    return {"translation_error_mm": translation_error_mm(T_cam_base, T_cam_base_true),
            "rotation_error_deg": rotation_error_deg(T_cam_base, T_cam_base_true)}


def load_learned_detector(weights=None):
    """The shipped (or ``weights``) Mask R-CNN; a missing or bad file fails here, before any work."""
    from detectors import DEFAULT_WEIGHTS
    from detectors.predictor import MaskRCNNDetector

    return MaskRCNNDetector.load(weights or DEFAULT_WEIGHTS)


def make_detector(kind: str, world, learned=None):
    """A frame detector (``detect(frame) -> list[Detection]``): "oracle" (the segmentation buffer
    and the world's object registry) or "maskrcnn" (the learned model on frame.rgb; ``learned``:
    an already loaded :func:`load_learned_detector`)."""
    from detectors.oracle import OracleDetector, frame_detector

    if kind == "maskrcnn":
        return frame_detector(learned if learned is not None else load_learned_detector())
    if kind == "oracle":
        return OracleDetector.for_world(world)
    raise ValueError(f"detector: got {kind!r}; expected one of {', '.join(DETECTOR_KINDS)}")
