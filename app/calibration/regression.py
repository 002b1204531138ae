"""The paper's extrinsic calibration by linear regression (eqs. 14-25), anchored on one point p0.

Frame names follow the paper: b robot base, a camera, r auxiliary frame at p0 with a's
orientation. Each difference vector p_k - p0 gives one row of X (b-frame components) and one
row of Y (a-frame components); X (b i_r) = Y_x and X (b j_r) = Y_y are solved by least squares
(eqs. 24-25), b k_r = b i_r x b j_r, and aTb = aTr inv(bTr) (eq. 15).

The left-hand sides of eqs. 20-21 read |b u| v_x with v = a u / |a u|; for rigid data that is
the a-frame component a u_x, which is what the paper's eq. 44 lists, so Y holds a-frame
components. Nothing in the paper orthonormalises (i_r, j_r): ``orthonormal=True`` projects the
rotation block onto the nearest rotation afterwards (method "regression-orthonormal").
"""

from __future__ import annotations

import numpy as np

from app.calibration.result import Calibration, point_residuals_mm
from app.calibration.validation import check_pairs
from app.spatial import invert_transform, nearest_rotation

MIN_POINTS = 4  # p0 plus three difference vectors u, g, e


def _check_anchor(anchor: int, n: int, method: str) -> int:
    if isinstance(anchor, bool) or not isinstance(anchor, int | np.integer):
        raise ValueError(f"{method}: anchor must be a point index (int), got {anchor!r}")
    if not -n <= anchor < n:
        raise ValueError(f"{method}: anchor index {anchor} is out of range for {n} points")
    return int(anchor) % n


def regression_axes(base: np.ndarray, cam: np.ndarray, anchor: int = 0, method: str = "regression"):
    """The linear model of eqs. 20-25 for validated (N, 3) points [m].

    Returns X (N-1, 3) rows b p_k - b p0, Y (N-1, 3) rows a p_k - a p0 (columns 0 and 1 are the
    left sides of eqs. 20 and 21), and the least-squares b i_r, b j_r (3,) of eq. 25.
    """
    rest = np.arange(base.shape[0]) != anchor
    X = base[rest] - base[anchor]
    Y = cam[rest] - cam[anchor]
    zero = np.flatnonzero(np.linalg.norm(Y, axis=1) == 0.0)
    if zero.size:
        k = np.flatnonzero(rest)[zero[0]]
        raise ValueError(f"{method}: points_cam[{k}] coincides with p0 (anchor {anchor})")
    # Eq. 25's (X^T X)^-1 X^T Y, solved without squaring X's condition number.
    beta, *_ = np.linalg.lstsq(X, Y[:, :2], rcond=None)
    return X, Y, beta[:, 0], beta[:, 1]


def estimate_regression(
    points_base, points_cam, *, orthonormal: bool = False, anchor: int = 0
) -> Calibration:
    """Fit T_cam_base by the paper's regression.

    points_base, points_cam: (N, 3) [m], N >= 4, not coplanar. ``anchor`` is the index of p0, the
    point every difference vector starts from (the paper: the result rests on its accuracy).
    Returns a Calibration whose residuals_mm (N,) are zero at the anchor by construction.
    """
    method = "regression-orthonormal" if orthonormal else "regression"
    base, cam = check_pairs(points_base, points_cam, method, min_points=MIN_POINTS, allow_coplanar=False)
    anchor = _check_anchor(anchor, base.shape[0], method)
    _, _, i_r, j_r = regression_axes(base, cam, anchor, method)
    R_base_r = np.column_stack([i_r, j_r, np.cross(i_r, j_r)])
    if orthonormal:
        R_base_r = nearest_rotation(R_base_r)
    T_base_r = np.eye(4)
    T_base_r[:3, :3] = R_base_r
    T_base_r[:3, 3] = base[anchor]
    T_cam_r = np.eye(4)
    T_cam_r[:3, 3] = cam[anchor]  # eq. 14
    if orthonormal:
        T_cam_base = T_cam_r @ invert_transform(T_base_r)
        T_base_cam = invert_transform(T_cam_base)
    else:
        # General inverse: the regression's 3x3 block need not be a rotation.
        T_cam_base = T_cam_r @ np.linalg.inv(T_base_r)  # eq. 15
        T_base_cam = T_base_r @ invert_transform(T_cam_r)
    return Calibration(
        method=method,
        T_cam_base=T_cam_base,
        T_base_cam=T_base_cam,
        residuals_mm=point_residuals_mm(T_cam_base, base, cam),
    )
