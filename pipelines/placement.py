"""Where objects go on the belt: 2-D footprints and seeded, overlap-free placement (pure numpy).

Every object resting on the belt is reduced to its footprint, a convex polygon in the base
frame's x-y plane (circles as circumscribed polygons, so a footprint never under-covers its
object). Two objects collide exactly when their footprints overlap (they all stand on the same
surface), which the separating-axis test decides. A :class:`Layout` places footprints one by
one in a :class:`PickZone`, either anywhere free or *touching* an already placed one (the gap
found by bisection along a random direction, then a chosen gap added).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CIRCLE_SIDES = 16
BISECTION_STEPS = 20  # the contact distance to ~1e-6 of its bracket (< 1 micrometre)
FREE_ATTEMPTS = 40
TOUCH_ATTEMPTS = 12


def circle_footprint(radius_m: float) -> np.ndarray:
    """(CIRCLE_SIDES, 2) polygon circumscribing a circle of ``radius_m`` about the origin."""
    angles = (np.arange(CIRCLE_SIDES) + 0.5) * (2 * np.pi / CIRCLE_SIDES)
    r = radius_m / np.cos(np.pi / CIRCLE_SIDES)
    return r * np.column_stack([np.cos(angles), np.sin(angles)])


def rectangle_footprint(lo_xy, hi_xy) -> np.ndarray:
    """(4, 2) counter-clockwise rectangle with corners ``lo_xy`` and ``hi_xy`` (2,) [m], local frame."""
    (x0, y0), (x1, y1) = np.asarray(lo_xy, dtype=float), np.asarray(hi_xy, dtype=float)
    if x1 <= x0 or y1 <= y0:
        raise ValueError(f"rectangle_footprint: got lo {lo_xy}, hi {hi_xy}; expected hi > lo in x and y")
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def posed(footprint_local: np.ndarray, xy, yaw_rad: float) -> np.ndarray:
    """The footprint turned by ``yaw_rad`` about the local origin and moved to ``xy`` (2,) [m]."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return footprint_local @ np.array([[c, s], [-s, c]]) + np.asarray(xy, dtype=float)


def _axes(polygon: np.ndarray) -> np.ndarray:
    edges = np.roll(polygon, -1, axis=0) - polygon
    normals = np.column_stack([-edges[:, 1], edges[:, 0]])
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def overlap(a: np.ndarray, b: np.ndarray, margin_m: float = 0.0) -> bool:
    """Whether convex polygons ``a`` and ``b`` (N, 2) overlap, or come closer than ``margin_m``
    along every edge normal (the separating-axis test; measured along those axes, the margin
    can be undercut near corners by up to about margin * (1 - cos of half the corner angle))."""
    axes = np.vstack([_axes(a), _axes(b)])
    pa, pb = a @ axes.T, b @ axes.T
    separated = (pa.max(axis=0) + margin_m <= pb.min(axis=0)) | (pb.max(axis=0) + margin_m <= pa.min(axis=0))
    return not bool(separated.any())


@dataclass(frozen=True)
class PickZone:
    """A rectangle on the belt: ``centre_xy`` (2,) [m], ``along`` the unit travel direction (2,),
    half-lengths along and across [m]; footprints must lie wholly inside."""

    centre_xy: tuple[float, float]
    along: tuple[float, float]
    half_along_m: float
    half_across_m: float

    def __post_init__(self):
        if not (self.half_along_m > 0 and self.half_across_m > 0):
            raise ValueError(f"PickZone: half sizes must be > 0, got {self.half_along_m}, {self.half_across_m}")
        if abs(np.hypot(*self.along) - 1.0) > 1e-9:
            raise ValueError(f"PickZone.along: got {self.along}; expected a unit vector")

    def _local(self, points: np.ndarray) -> np.ndarray:
        a = np.asarray(self.along, dtype=float)
        rel = np.asarray(points, dtype=float) - np.asarray(self.centre_xy, dtype=float)
        return np.column_stack([rel @ a, rel @ np.array([-a[1], a[0]])])

    def contains(self, polygon: np.ndarray) -> bool:
        local = self._local(polygon)
        return bool(np.all(np.abs(local[:, 0]) <= self.half_along_m)
                    and np.all(np.abs(local[:, 1]) <= self.half_across_m))

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """A uniform point (2,) [m] in the zone."""
        s, t = rng.uniform(-1.0, 1.0, size=2)
        a = np.asarray(self.along, dtype=float)
        return (np.asarray(self.centre_xy, dtype=float) + s * self.half_along_m * a
                + t * self.half_across_m * np.array([-a[1], a[0]]))


class Layout:
    """Footprints placed so far in one zone; ``margin_m``: the clearance kept between free placements."""

    def __init__(self, zone: PickZone, margin_m: float = 0.0):
        self.zone = zone
        self.margin_m = float(margin_m)
        self.polygons: list[np.ndarray] = []
        self.centres: list[np.ndarray] = []

    def _fits(self, polygon: np.ndarray, margin_m: float, skip: int | None = None) -> bool:
        if not self.zone.contains(polygon):
            return False
        return not any(overlap(polygon, other, margin_m) for k, other in enumerate(self.polygons) if k != skip)

    def _add(self, polygon: np.ndarray, xy: np.ndarray) -> None:
        self.polygons.append(polygon)
        self.centres.append(np.asarray(xy, dtype=float))

    def place_free(self, footprint_local: np.ndarray, yaw_rad: float, rng: np.random.Generator,
                   attempts: int = FREE_ATTEMPTS) -> np.ndarray | None:
        """A random position (2,) [m] where the footprint fits with the layout's margin, or None."""
        for _ in range(attempts):
            xy = self.zone.sample(rng)
            polygon = posed(footprint_local, xy, yaw_rad)
            if self._fits(polygon, self.margin_m):
                self._add(polygon, xy)
                return xy
        return None

    def place_touching(self, footprint_local: np.ndarray, yaw_rad: float, rng: np.random.Generator,
                       gap_m: tuple[float, float] = (0.0, 0.003), attempts: int = TOUCH_ATTEMPTS) -> np.ndarray | None:
        """A position (2,) [m] ``gap_m`` (drawn uniformly) from a random placed footprint, clear of
        the others; None when nothing is placed yet or no attempt fits."""
        if not self.polygons:
            return None
        reach = float(np.max(np.linalg.norm(footprint_local, axis=1)))
        for _ in range(attempts):
            k = int(rng.integers(len(self.polygons)))
            anchor, centre = self.polygons[k], self.centres[k]
            theta = rng.uniform(-np.pi, np.pi)
            direction = np.array([np.cos(theta), np.sin(theta)])
            lo, hi = 0.0, float(np.max(np.linalg.norm(anchor - centre, axis=1))) + reach + 1e-3
            for _ in range(BISECTION_STEPS):  # overlap holds on [0, t*) along the ray (convex shapes)
                mid = 0.5 * (lo + hi)
                if overlap(posed(footprint_local, centre + mid * direction, yaw_rad), anchor):
                    lo = mid
                else:
                    hi = mid
            xy = centre + (hi + rng.uniform(*gap_m)) * direction
            polygon = posed(footprint_local, xy, yaw_rad)
            if self._fits(polygon, 0.0, skip=k) and not overlap(polygon, anchor):
                self._add(polygon, xy)
                return xy
        return None
