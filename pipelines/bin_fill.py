"""The controller's own model of a bin's contents: a height map over its floor (pure numpy).

The controller knows only what it put in: for each release, the object's measured footprint and
height (from the point cloud it was grasped by) and where it let go. The model keeps the height
of the pile over a grid of RESOLUTION_M cells. A new object goes where its footprint (a square
of the longer side of its measured top, plus GAP_M) fits inside the walls with WALL_MARGIN_M to
spare and comes to rest lowest, and among
those on the flattest support, then the first in row order: the floor fills row by row, then
the next layer. A bin is full when no position keeps the object's top RIM_MARGIN_M, and a
quarter of its height, below the rim (or when ``capacity`` objects are in).

The release height: the object's bottom DROP_M above where it will come to rest, but never
lower than RIM_CLEAR_M above the rim (the carry does not reach into the bin), so the drop shrinks
as the pile grows and an object never falls onto a pile that reaches the rim.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

RESOLUTION_M = 0.01  # the height map's cell
WALL_MARGIN_M = 0.025  # footprints keep this clear of the walls (release error, a bounce)
GAP_M = 0.015  # ... and this clear of each other
RIM_MARGIN_M = 0.05  # no object's top above the rim minus this,
TOP_BELOW_RIM_SHARE = 0.25  # ... nor above the rim minus this share of its height (a tall one that tips stays in)
DROP_M = 0.02  # release with the object's bottom this far above where it comes to rest
RIM_CLEAR_M = 0.03  # ... but at least this far above the rim
LEVEL_STEP_M = 0.01  # rest heights this close count as one layer (then the flattest, then row order)


@dataclass(frozen=True)
class Placement:
    """Where one object goes: the footprint's centre (2,) [m] in the base frame, the height its
    bottom comes to rest at and the height to release it at (its bottom) [m]."""

    xy: np.ndarray
    rest_z: float
    release_z: float
    cells: tuple[slice, slice]


class BinFill:
    """The height map of one bin: ``centre_xy`` (2,) [m], ``inner_size`` (x, y) [m] (axis-aligned
    in the base frame), ``floor_z`` and ``rim_z`` [m]; ``capacity``: the most objects (0: no limit
    but the space)."""

    def __init__(self, centre_xy, inner_size, floor_z: float, rim_z: float, capacity: int = 0):
        self.centre_xy = np.asarray(centre_xy, dtype=float)
        self.floor_z, self.rim_z = float(floor_z), float(rim_z)
        self.capacity = int(capacity)
        usable = np.asarray(inner_size, dtype=float) - 2 * WALL_MARGIN_M
        if np.any(usable < RESOLUTION_M) or self.rim_z <= self.floor_z:
            raise ValueError(f"BinFill: inner size {tuple(inner_size)} m and floor/rim {floor_z}/{rim_z} m leave no "
                             f"room (walls keep {WALL_MARGIN_M} m clear)")
        self.shape = tuple(int(v // RESOLUTION_M) for v in usable)
        self.corner = self.centre_xy - np.array(self.shape) * RESOLUTION_M / 2
        self.reset()

    def reset(self) -> None:
        """An empty bin (after a bin change)."""
        self.heights = np.zeros(self.shape)  # pile height above the floor per cell [m]
        self.count = 0

    def plan(self, footprint_m: float, height_m: float) -> Placement | None:
        """Where an object of ``footprint_m`` (the longer of its measured top's width and length)
        and ``height_m`` [m] goes now; None when the bin has no room for it."""
        return next(self.plans(footprint_m, height_m), None)

    def plans(self, footprint_m: float, height_m: float):
        """Every place the object fits now, best first (lowest layer, flattest support, row order)."""
        if self.capacity and self.count >= self.capacity:
            return
        k = math.ceil((footprint_m + GAP_M) / RESOLUTION_M)
        if k > min(self.shape):
            return
        windows = sliding_window_view(self.heights, (k, k))
        rest = windows.max(axis=(2, 3))
        unevenness = rest - windows.min(axis=(2, 3))
        room = self.rim_z - max(RIM_MARGIN_M, TOP_BELOW_RIM_SHARE * height_m) - self.floor_z
        fits = rest + height_m <= room + 1e-9
        level = np.where(fits, np.floor(rest / LEVEL_STEP_M + 1e-9), np.inf).ravel()
        flat = np.where(fits, np.floor(unevenness / LEVEL_STEP_M + 1e-9), np.inf).ravel()
        for index in np.lexsort((np.arange(level.size), flat, level))[:int(fits.sum())]:
            i, j = np.unravel_index(index, rest.shape)
            xy = self.corner + (np.array([i, j]) + k / 2) * RESOLUTION_M
            rest_z = self.floor_z + float(rest[i, j])
            release_z = max(rest_z + DROP_M, self.rim_z + RIM_CLEAR_M)
            yield Placement(xy, rest_z, release_z, (slice(i, i + k), slice(j, j + k)))

    def commit(self, placement: Placement, height_m: float) -> None:
        """Count the object placed there: its cells now reach its top."""
        top = placement.rest_z - self.floor_z + height_m
        self.heights[placement.cells] = np.maximum(self.heights[placement.cells], top)
        self.count += 1

    def capacity_for(self, footprint_m: float, height_m: float) -> int:
        """How many objects of one size this bin holds in the pattern, from empty (the bin's model
        is left as it was)."""
        saved = self.heights.copy(), self.count
        self.reset()
        n = 0
        while (placement := self.plan(footprint_m, height_m)) is not None:
            self.commit(placement, height_m)
            n += 1
        self.heights, self.count = saved
        return n
