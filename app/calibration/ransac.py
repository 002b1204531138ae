"""Outlier-robust rigid fit: RANSAC over 3-point Umeyama hypotheses, then an Umeyama refit.

Hypotheses are scored by inlier count (residual <= threshold), ties broken by the truncated
sum of squared residuals (MSAC). When C(N, 3) is within the iteration budget every triple is
tried, so small sets are searched exhaustively and the result does not depend on the seed.
The refit on the inliers is repeated until the inlier set stops changing (bounded).
"""

from __future__ import annotations

from itertools import combinations
from math import comb

import numpy as np

from app.calibration.result import Calibration, point_residuals_mm
from app.calibration.umeyama import fit_rigid, fit_rigid_batch
from app.calibration.validation import DEGENERACY_RTOL, check_pairs, spread_ratios
from app.spatial import invert_transform

MIN_POINTS = 4  # three for a hypothesis plus at least one to vote on it
DEFAULT_THRESHOLD_MM = 10.0  # ~4.6 sigma of a 3D residual at 2 mm per-axis noise; far below gross errors
DEFAULT_MAX_ITERATIONS = 256  # P(no clean triple) < 1e-14 at 50 % outliers
MAX_REFITS = 10


def _triples(n: int, max_iterations: int, rng: np.random.Generator) -> np.ndarray:
    if comb(n, 3) <= max_iterations:
        return np.array(list(combinations(range(n), 3)), dtype=int)
    # Three distinct indices per row: the first three of a random permutation.
    return np.argsort(rng.random((max_iterations, n)), axis=1)[:, :3]


def estimate_umeyama_ransac(
    points_base,
    points_cam,
    *,
    threshold_mm: float = DEFAULT_THRESHOLD_MM,
    rng: np.random.Generator | None = None,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
) -> Calibration:
    """Fit T_cam_base ignoring gross outliers.

    points_base, points_cam: (N, 3) [m], N >= 4. threshold_mm: inlier distance [mm].
    rng: seeded generator for the hypothesis draws (default: seed 0, so runs repeat).
    Returns a Calibration whose ``inliers`` marks the pairs used by the final Umeyama refit.
    """
    method = "umeyama-ransac"
    base, cam = check_pairs(points_base, points_cam, method, min_points=MIN_POINTS, allow_coplanar=True)
    if not (np.isfinite(threshold_mm) and threshold_mm > 0):
        raise ValueError(f"{method}: threshold_mm must be a positive number, got {threshold_mm}")
    if int(max_iterations) < 1:
        raise ValueError(f"{method}: max_iterations must be >= 1, got {max_iterations}")
    rng = np.random.default_rng(0) if rng is None else rng
    threshold = threshold_mm / 1000.0
    n = base.shape[0]

    idx = _triples(n, int(max_iterations), rng)
    src, dst = base[idx], cam[idx]  # (H, 3, 3)
    # A near-collinear triple fixes no rotation; score it out rather than trust its fit.
    area = np.linalg.norm(np.cross(src[:, 1] - src[:, 0], src[:, 2] - src[:, 0]), axis=1)
    extent = np.ptp(base, axis=0).max()
    usable = area > DEGENERACY_RTOL * extent**2
    R, t = fit_rigid_batch(src, dst)
    mapped = np.einsum("hij,nj->hni", R, base) + t[:, None, :]
    resid = np.linalg.norm(mapped - cam[None], axis=2)  # (H, N) [m]
    inlier = resid <= threshold
    count = np.where(usable, inlier.sum(axis=1), -1)
    cost = np.minimum(resid, threshold) ** 2
    cost = cost.sum(axis=1)
    best = np.lexsort((cost, -count))[0]
    mask = inlier[best]
    if count[best] < 3:
        raise ValueError(
            f"{method}: no three pairs agree within threshold_mm={threshold_mm:g}; "
            f"the smallest residual spread is larger (raise --threshold-mm or check the pairs)"
        )

    T_cam_base = fit_rigid(base[mask], cam[mask])
    for _ in range(MAX_REFITS):
        new_mask = point_residuals_mm(T_cam_base, base, cam) <= threshold_mm
        if (
            np.array_equal(new_mask, mask)
            or new_mask.sum() < 3
            or spread_ratios(base[new_mask])[1] < DEGENERACY_RTOL
        ):
            break
        mask = new_mask
        T_cam_base = fit_rigid(base[mask], cam[mask])
    return Calibration(
        method=method,
        T_cam_base=T_cam_base,
        T_base_cam=invert_transform(T_cam_base),
        residuals_mm=point_residuals_mm(T_cam_base, base, cam),
        inliers=mask,
    )
