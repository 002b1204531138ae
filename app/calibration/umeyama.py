"""Least-squares rigid fit of paired 3D points (Kabsch / Umeyama 1991, scale fixed at 1).

SVD of the cross-covariance of the centred points; the last singular direction is flipped when
the SVD would return a reflection. This is the maximum-likelihood estimate under isotropic
Gaussian noise and uses every point equally.
"""

from __future__ import annotations

import numpy as np

from app.calibration.result import Calibration, point_residuals_mm
from app.calibration.validation import check_pairs
from app.spatial import invert_transform

MIN_POINTS = 3


def fit_rigid_batch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigid fits dst ~ R src + t for a batch of point sets, no validation.

    src, dst: (B, M, 3) [m]. Returns R (B, 3, 3) with det +1 and t (B, 3) [m].
    """
    mean_src = src.mean(axis=1)
    mean_dst = dst.mean(axis=1)
    H = np.einsum("bmi,bmj->bij", src - mean_src[:, None], dst - mean_dst[:, None])
    U, _, Vt = np.linalg.svd(H)
    # Flip the weakest direction where U V^T would be a reflection (det -1).
    d = np.sign(np.linalg.det(np.einsum("bij,bjk->bik", U, Vt)))
    d[d == 0] = 1.0
    Vt = Vt.copy()
    Vt[:, 2, :] *= d[:, None]
    R = np.einsum("bji,bkj->bik", Vt, U)  # V diag(1, 1, d) U^T
    t = mean_dst - np.einsum("bij,bj->bi", R, mean_src)
    return R, t


def fit_rigid(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """(M, 3) -> (M, 3) rigid fit without validation; returns the (4, 4) transform dst <- src."""
    R, t = fit_rigid_batch(src[None], dst[None])
    T = np.eye(4)
    T[:3, :3] = R[0]
    T[:3, 3] = t[0]
    return T


def estimate_umeyama(points_base, points_cam) -> Calibration:
    """Fit T_cam_base to all pairs. points_base, points_cam: (N, 3) [m], N >= 3, not collinear."""
    base, cam = check_pairs(points_base, points_cam, "umeyama", min_points=MIN_POINTS, allow_coplanar=True)
    T_cam_base = fit_rigid(base, cam)
    return Calibration(
        method="umeyama",
        T_cam_base=T_cam_base,
        T_base_cam=invert_transform(T_cam_base),
        residuals_mm=point_residuals_mm(T_cam_base, base, cam),
    )
