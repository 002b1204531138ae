"""Faults a scenario can inject into the cell, to test how the controller copes.

:class:`SpuriousDetections` wraps a frame detector and adds false positives to its frames: a
Poisson number (mean ``per_frame``) of disc-shaped masks 6-10 px in radius, at random pixels of
the central band of the image (where the belt is), with a random class of the detector and a
confident score. Perception turns them into whatever the depth under them is (usually the bare
belt); the controller must attempt or reject them by its sensors alone.
"""

from __future__ import annotations

import numpy as np

from detectors.detection import Detection

RADIUS_PX = (6, 10)
BAND = (0.25, 0.75)  # the image rows and columns (fractions) spurious detections are drawn in
SCORE = 0.9


class SpuriousDetections:
    """``detector`` with false positives; ``rng``: the fault's own generator (seeded)."""

    def __init__(self, detector, per_frame: float, rng: np.random.Generator):
        self.detector = detector
        self.per_frame = float(per_frame)
        self.rng = rng
        self.classes = detector.classes
        self.injected = 0

    def detect(self, frame, min_score: float | None = None) -> list[Detection]:
        detections = list(self.detector.detect(frame, min_score=min_score))
        H, W = frame.depth_m.shape
        for _ in range(int(self.rng.poisson(self.per_frame))):
            r = int(self.rng.integers(RADIUS_PX[0], RADIUS_PX[1] + 1))
            u = float(self.rng.uniform(BAND[0] * W, BAND[1] * W))
            v = float(self.rng.uniform(BAND[0] * H, BAND[1] * H))
            yy, xx = np.mgrid[0:H, 0:W]
            mask = (xx - u) ** 2 + (yy - v) ** 2 <= r * r
            label = int(self.rng.integers(1, len(self.classes) + 1))
            box = np.array([u - r, v - r, u + r + 1, v + r + 1], dtype=float)
            detections.append(Detection(self.classes[label - 1], label, SCORE, box, mask))
            self.injected += 1
        return detections
