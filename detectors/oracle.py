"""The oracle twin of the learned detector: exact instance masks from the segmentation buffer.

Both detectors are driven the same way, through a *frame detector*: anything with ``classes``
and ``detect(frame) -> list[Detection]``, where ``frame`` is a CameraFrame (or anything with
``rgb`` (H, W, 3) uint8 and ``segmentation`` (H, W) int body ids, -1 for none)::

    detector = OracleDetector.for_world(world)                  # reads the world's object registry
    detector = frame_detector(MaskRCNNDetector.load())          # the learned one, fed frame.rgb
    detections = detector.detect(world.camera.render(world.steps))

The oracle needs the segmentation buffer, which an RGB-only ``detect(rgb)`` cannot carry, so
the learned detector keeps its ``Detector`` interface and :func:`frame_detector` adapts it; the
oracle never sees more than a real camera frame plus the simulator's body ids. A body counts if
the registry maps it to one of ``classes`` (the robot, scenery and distractors do not); each
visible instance with at least ``min_area_px`` pixels becomes a Detection with score 1.0.
No torch or PyBullet import here.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Protocol, runtime_checkable

import numpy as np

from detectors.detection import Detection, Detector

MIN_AREA_PX = 30  # as pipelines.dataset's MIN_VISIBLE_PX: what the training annotations keep


@runtime_checkable
class FrameDetector(Protocol):
    """A detector driven by whole camera frames (see the module docstring)."""

    @property
    def classes(self) -> tuple[str, ...]: ...

    def detect(self, frame, min_score: float | None = None) -> list[Detection]: ...


def mask_box_xyxy(mask: np.ndarray) -> np.ndarray:
    """(4,) [x0, y0, x1, y1] of a non-empty (H, W) bool mask, x1/y1 exclusive [px]."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    return np.array([cols[0], rows[0], cols[-1] + 1, rows[-1] + 1], dtype=np.float64)


class OracleDetector:
    """Detections straight from the segmentation buffer.

    classes: class names in label order (label k = classes[k - 1]); body_class: body id -> class
    name, or None for bodies that are not objects (a mapping, or a callable looked up at each
    frame, so objects spawned later are known); min_area_px: fewer visible pixels, no detection.
    """

    def __init__(self, classes, body_class: Mapping[int, str] | Callable[[int], str | None],
                 min_area_px: int = MIN_AREA_PX):
        self._classes = tuple(classes)
        if not self._classes or len(set(self._classes)) != len(self._classes):
            raise ValueError(f"classes: got {self._classes!r}; expected distinct, non-empty class names")
        if not isinstance(min_area_px, int) or min_area_px < 1:
            raise ValueError(f"min_area_px: got {min_area_px!r}; expected an integer >= 1")
        self._lookup = body_class.get if isinstance(body_class, Mapping) else body_class
        self._label = {name: k + 1 for k, name in enumerate(self._classes)}
        self.min_area_px = min_area_px

    @classmethod
    def for_world(cls, world, classes=None, min_area_px: int = MIN_AREA_PX) -> OracleDetector:
        """Bound to ``world.objects`` (body -> SpawnedObject), read at every frame; classes
        default to the cell's (``world.config.classes``)."""

        def lookup(body: int) -> str | None:
            obj = world.objects.get(body)
            return None if obj is None else obj.class_name

        return cls(world.config.classes if classes is None else classes, lookup, min_area_px)

    @property
    def classes(self) -> tuple[str, ...]:
        return self._classes

    def detect(self, frame, min_score: float | None = None) -> list[Detection]:
        """Detections of ``frame`` (its ``segmentation``), in body-id order; [] when none. Every
        score is 1, so ``min_score`` changes nothing."""
        return self.detect_segmentation(frame.segmentation)

    def detect_segmentation(self, segmentation: np.ndarray) -> list[Detection]:
        """Detections from an (H, W) integer array of body ids (-1 for none)."""
        seg = np.asarray(segmentation)
        if seg.ndim != 2 or not np.issubdtype(seg.dtype, np.integer):
            raise ValueError(f"segmentation: got {seg.dtype} array of shape {seg.shape}; expected (H, W) integer "
                             "body ids")
        ids, counts = np.unique(seg[seg >= 0], return_counts=True)
        out = []
        for body, count in zip(ids.tolist(), counts.tolist()):
            name = self._lookup(int(body))
            if name not in self._label or count < self.min_area_px:
                continue
            mask = seg == body
            out.append(Detection(name, self._label[name], 1.0, mask_box_xyxy(mask), mask))
        return out


class RGBFrameDetector:
    """A ``Detector`` (``detect(rgb)``) driven by frames: passes ``frame.rgb`` through."""

    def __init__(self, detector: Detector):
        self.detector = detector

    @property
    def classes(self) -> tuple[str, ...]:
        return tuple(self.detector.classes)

    def detect(self, frame, min_score: float | None = None) -> list[Detection]:
        """The RGB detector on ``frame.rgb``; ``min_score`` (a threshold for this frame) where given."""
        if min_score is None:
            return self.detector.detect(frame.rgb)
        return self.detector.detect(frame.rgb, min_score=min_score)


def frame_detector(detector) -> FrameDetector:
    """``detector`` as a frame detector: the oracle as it is, an RGB detector wrapped."""
    if isinstance(detector, OracleDetector | RGBFrameDetector):
        return detector
    if not isinstance(detector, Detector):
        raise ValueError(f"detector: got {type(detector).__name__}; expected a Detector (classes, detect(rgb)) or "
                         "an OracleDetector")
    return RGBFrameDetector(detector)
