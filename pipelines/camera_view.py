"""What the recorder keeps of each camera frame the controller got, and the detector it watches
through (pipelines/recorder.py). It observes; it changes nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class CameraView:
    """One frame the controller got, as the recorder keeps it: simulated time [s], rgb (H, W, 3),
    depth_m (H, W) [m], K (3, 3), the camera's true pose T_base_cam_true (4, 4), the calibrated
    T_cam_base (4, 4), the far plane [m] and the detections. :meth:`perceived` runs perception on
    them with the calibration, once, for the recordings."""

    time_s: float
    rgb: np.ndarray
    depth_m: np.ndarray
    K: np.ndarray
    T_base_cam_true: np.ndarray
    T_base_cam: np.ndarray
    far_m: float
    detections: list
    _perceived: list | None = field(default=None, repr=False)

    @property
    def T_cam_base(self) -> np.ndarray:
        return np.linalg.inv(self.T_base_cam)

    def perceived(self) -> list:
        """Per detection its PerceivedObject (robot-frame cloud, grasp), or None where perception
        kept too few points."""
        if self._perceived is None:
            from pipelines.perception import perceive

            self._perceived = [next(iter(perceive([d], self.depth_m, self.K, self.T_base_cam, far_m=self.far_m)), None)
                               for d in self.detections]
        return self._perceived

    @property
    def grasps(self) -> list:
        return [None if p is None else p.grasp for p in self.perceived()]


class WatchedDetector:
    """A frame detector whose every frame and detections the recorder sees; it changes nothing."""

    def __init__(self, detector, recorder):
        self.detector = detector
        self.classes = detector.classes
        self._recorder = recorder

    def detect(self, frame, min_score: float | None = None) -> list:
        detections = self.detector.detect(frame, min_score=min_score)
        self._recorder.observed(frame, list(detections))
        return detections
