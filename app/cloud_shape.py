"""How flat-faced a point cloud is: the share of its points on its largest plane (pure numpy).

A brick, a prism or a box shows flat faces: from the cell's camera, half or more of the points
above the belt lie within a few millimetres of one plane. A curved object (a duck, a ball) has no
such face: its largest plane holds a third of its points. The plane is found by RANSAC: planes
through three points drawn with a fixed seed, so the same cloud always gives the same share
(Open3D's segment_plane draws from one process-wide generator: episodes would not repeat).
"""

from __future__ import annotations

import numpy as np

PLANE_DISTANCE_M = 0.003  # a point within this of the plane lies on it
PLANE_TRIALS = 200  # planes tried (three points each)


def largest_plane_share(points, distance_m: float = PLANE_DISTANCE_M, trials: int = PLANE_TRIALS,
                        seed: int = 0) -> float:
    """The largest share of ``points`` (N, 3) [m] within ``distance_m`` of one plane, in [0, 1]:
    the best of ``trials`` planes through three points drawn by ``default_rng(seed)``. Fewer than
    three points, or points that span no plane (all on one line): 1.0."""
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    n = len(P)
    if n < 3:
        return 1.0
    picks = np.random.default_rng(seed).integers(0, n, size=(trials, 3))
    a, b, c = P[picks[:, 0]], P[picks[:, 1]], P[picks[:, 2]]
    normals = np.cross(b - a, c - a)
    length = np.linalg.norm(normals, axis=1)
    spans = length > 1e-12
    if not np.any(spans):
        return 1.0
    normals, a = normals[spans] / length[spans, None], a[spans]
    distance = np.abs(P @ normals.T - np.sum(a * normals, axis=1))  # (N, planes)
    return float(np.max(np.count_nonzero(distance <= distance_m, axis=0)) / n)
