"""Top-down parallel-jaw grasps from an object's point cloud in the robot base frame (pure numpy).

The approach axis is the TCP's z axis pointing down (-z of the base), the jaws close along the
TCP's y axis, set across the object's narrow horizontal side (its direction of least extent). The
grasp point is the middle of the extent of the object's top surface in x, y: the camera sees every
object's top face whole, whereas the centroid of all visible points is pulled towards the camera
by the sides it happens to see.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TOP_BAND_M = 0.005  # points within this of the highest point form the top surface
EXTENT_PERCENTILE = 1.0  # extents from the 1st-99th percentiles, robust to stray points
SUPPORT_BAND_M = 0.005  # points this close to the lowest one belong to the support (belt), not the object
MIN_POINTS = 10
AXIS_STEP_DEG = 2.0  # jaw directions tried for the narrowest extent
AXIS_PCA_SLACK = 0.02  # PCA's minor axis kept while its extent is within this share of the narrowest


@dataclass(frozen=True)
class GraspPose:
    """A top-down grasp: T_base_tcp (4, 4) and the object's extent [m] across and along the jaws."""

    T_base_tcp: np.ndarray
    centroid_base: np.ndarray  # (3,) centroid of all points [m]
    top_z_m: float  # highest point [m]
    width_m: float  # extent across the jaws (the narrow side)
    length_m: float  # extent along the jaws' faces
    points: int


def principal_axes_xy(points_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit major and minor axes (2,) of a horizontal point set (PCA)."""
    centred = points_xy - points_xy.mean(axis=0)
    w, V = np.linalg.eigh(centred.T @ centred)
    return _canonical(V[:, 1])


def _canonical(major: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(major, minor) with a canonical sign of ``major``, so a yaw is repeatable."""
    if major[0] < 0 or (major[0] == 0 and major[1] < 0):
        major = -major
    return major, np.array([-major[1], major[0]])


def narrowest_axes_xy(points_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit major and minor axes (2,) of a horizontal point set, the minor one the direction of
    least extent (1st-99th percentile, over AXIS_STEP_DEG steps), so the jaws close across the
    narrow side even where the footprint is about square: PCA's axes are arbitrary there
    (measured: jaws set 114-117 mm wide on lego bricks 92 mm square, which slipped from the
    fingers; 82-87 mm with these axes, and held). PCA's axes, smoother than the sampled ones, are
    kept while their extent is within AXIS_PCA_SLACK of the narrowest."""
    pts = np.asarray(points_xy, dtype=float)
    angles = np.radians(np.arange(0.0, 180.0, AXIS_STEP_DEG))
    directions = np.column_stack([np.cos(angles), np.sin(angles)])
    lo, hi = np.percentile(pts @ directions.T, [EXTENT_PERCENTILE, 100.0 - EXTENT_PERCENTILE], axis=0)
    extents = hi - lo
    major, minor = principal_axes_xy(pts)
    lo_pca, hi_pca = np.percentile(pts @ minor, [EXTENT_PERCENTILE, 100.0 - EXTENT_PERCENTILE])
    if hi_pca - lo_pca <= extents.min() * (1.0 + AXIS_PCA_SLACK):
        return major, minor
    minor = directions[int(np.argmin(extents))]
    return _canonical(np.array([minor[1], -minor[0]]))


def top_down_grasp(points_base, grip_depth_m: float = 0.03, min_clearance_m: float = 0.005) -> GraspPose:
    """Grasp pose for an object's points (N, 3) in the base frame [m].

    grip_depth_m: how far below the top the finger pads' centre goes (clamped so the fingertips
    stay ``min_clearance_m`` above the lowest point of the object, i.e. above the belt).
    """
    pts = np.asarray(points_base, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points_base: expected shape (N, 3), got {pts.shape}")
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < MIN_POINTS:
        raise ValueError(f"points_base: need at least {MIN_POINTS} finite points, got {len(pts)}")
    top_z = float(pts[:, 2].max())
    bottom_z = float(pts[:, 2].min())
    top = pts[pts[:, 2] >= top_z - TOP_BAND_M]
    if len(top) < MIN_POINTS:
        top = pts
    # Axes and extents from the points above the support: a learned mask that spills onto the belt
    # around the object adds belt-level points that widened the extents by 2-4 cm and turned the
    # axes by up to 10 deg (measured on boxes at the pick zone).
    body = pts[pts[:, 2] > bottom_z + SUPPORT_BAND_M]
    if len(body) < MIN_POINTS:
        body = pts
    major, minor = narrowest_axes_xy(body[:, :2])
    # The middle of the top surface's extent: unbiased by the edge of a side face in the band,
    # unlike its mean.
    centre_xy = np.zeros(2)
    for axis in (major, minor):
        lo, hi = np.percentile(top[:, :2] @ axis, [EXTENT_PERCENTILE, 100.0 - EXTENT_PERCENTILE])
        centre_xy += 0.5 * (lo + hi) * axis
    rel = body[:, :2] - centre_xy
    length, width = (float(np.subtract(*np.percentile(rel @ axis, [100.0 - EXTENT_PERCENTILE, EXTENT_PERCENTILE])))
                     for axis in (major, minor))
    z = max(top_z - grip_depth_m, bottom_z + min_clearance_m)
    # TCP frame: z down (approach), y along the minor axis (closing direction), x = y cross z.
    z_axis = np.array([0.0, 0.0, -1.0])
    y_axis = np.array([minor[0], minor[1], 0.0])
    x_axis = np.cross(y_axis, z_axis)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x_axis, y_axis, z_axis])
    T[:3, 3] = [centre_xy[0], centre_xy[1], z]
    return GraspPose(T, pts.mean(axis=0), top_z, width, length, len(pts))
