"""What a detector returns, and the interface every detector (learned or oracle) implements.

No torch import here: the perception pipeline and the oracle twin depend on this module only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True, eq=False)
class Detection:
    """One detected object instance in an RGB frame.

    class_name: the object class (one of the detector's ``classes``); label: its index in
    1..len(classes) (0 is background and never returned); score: confidence in [0, 1] (an oracle
    gives 1.0); box_xyxy: (4,) float64 [x0, y0, x1, y1] in pixels, x right, y down, x1/y1
    exclusive; mask: (H, W) bool instance mask at the frame's resolution; class_share: how much of
    the object probability its class holds, in (0, 1] (1.0 where the detector scores by class).
    """

    class_name: str
    label: int
    score: float
    box_xyxy: np.ndarray
    mask: np.ndarray
    class_share: float = 1.0

    def __post_init__(self):
        box = np.asarray(self.box_xyxy, dtype=np.float64)
        if box.shape != (4,) or not np.all(np.isfinite(box)):
            raise ValueError(f"Detection.box_xyxy: got shape {box.shape}; expected 4 finite numbers [x0, y0, x1, y1]")
        mask = np.asarray(self.mask)
        if mask.ndim != 2 or mask.dtype != np.bool_:
            raise ValueError(f"Detection.mask: got {mask.dtype} array of shape {mask.shape}; expected (H, W) bool")
        if not 0.0 <= float(self.score) <= 1.0:
            raise ValueError(f"Detection.score: got {self.score}; expected a number in [0, 1]")
        if int(self.label) < 1:
            raise ValueError(f"Detection.label: got {self.label}; expected >= 1 (0 is background)")
        box.setflags(write=False)
        mask.setflags(write=False)
        object.__setattr__(self, "box_xyxy", box)
        object.__setattr__(self, "mask", mask)
        object.__setattr__(self, "score", float(self.score))
        object.__setattr__(self, "label", int(self.label))

    @property
    def area_px(self) -> int:
        """Number of mask pixels."""
        return int(self.mask.sum())


@runtime_checkable
class Detector(Protocol):
    """Anything that finds object instances in an RGB frame.

    classes: the class names, in label order (label k is classes[k - 1]).
    detect(rgb): rgb is (H, W, 3) uint8; returns the detections, best score first; an empty
    list when nothing is found.
    """

    @property
    def classes(self) -> tuple[str, ...]: ...

    def detect(self, rgb: np.ndarray) -> list[Detection]: ...


def check_rgb(rgb, expected_hw: tuple[int, int] | None = None) -> np.ndarray:
    """The one input check for frames: (H, W, 3) uint8, optionally of size ``expected_hw`` (H, W)."""
    if not isinstance(rgb, np.ndarray):
        raise ValueError(f"rgb: got {type(rgb).__name__}; expected a numpy array (H, W, 3) uint8")
    expected = "(H, W, 3)" if expected_hw is None else f"({expected_hw[0]}, {expected_hw[1]}, 3)"
    if rgb.dtype != np.uint8:
        raise ValueError(f"rgb: got dtype {rgb.dtype}; expected uint8 of shape {expected} (RGB, 0..255)")
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb: got shape {rgb.shape}; expected {expected} uint8 RGB")
    if expected_hw is not None and tuple(rgb.shape[:2]) != tuple(expected_hw):
        raise ValueError(f"rgb: got shape {rgb.shape}; expected {expected}: the detector's input size "
                         "(the camera resolution it was trained at)")
    return rgb
