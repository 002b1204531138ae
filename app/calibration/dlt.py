"""Direct Linear Transform (paper eqs. 4-13): camera matrix from robot-frame points and pixels.

Each pair adds the rows a_x, a_y of eqs. 6-7 to M (eq. 8); the camera matrix T = K R [I | -X_o]
is the right singular vector of M with the smallest singular value (eqs. 10-11); X_o follows
from eq. 12 and K, R from a QR decomposition of the inverse 3x3 block (eq. 13).

Points and pixels are first centred and scaled (Hartley normalisation) and the result mapped
back: this changes only the conditioning of M, not the algebra, and keeps the noise-free
solution exact to rounding. Camera axes are OpenCV's: x right, y down, z forward.
"""

from __future__ import annotations

import numpy as np

from app.calibration.result import DLTResult
from app.calibration.validation import check_pairs

MIN_POINTS = 6  # 11 unknowns, two equations per point


def _similarity(points: np.ndarray) -> np.ndarray:
    """Homogeneous transform moving ``points`` (N, d) to zero mean and mean distance sqrt(d)."""
    d = points.shape[1]
    centre = points.mean(axis=0)
    scale = np.sqrt(d) / np.linalg.norm(points - centre, axis=1).mean()
    T = np.eye(d + 1)
    T[:d, :d] *= scale
    T[:d, d] = -scale * centre
    return T


def project(P: np.ndarray, points_base: np.ndarray) -> np.ndarray:
    """Pixels (N, 2) of robot-frame points (N, 3) [m] under the camera matrix P (3, 4)."""
    h = points_base @ P[:, :3].T + P[:, 3]
    return h[:, :2] / h[:, 2:3]


def estimate_dlt(points_base, pixels) -> DLTResult:
    """Fit K, R, t from N >= 6 non-coplanar robot-frame points (N, 3) [m] and their pixels (N, 2) [px]."""
    base, px = check_pairs(
        points_base,
        pixels,
        "dlt",
        min_points=MIN_POINTS,
        allow_coplanar=False,
        other_name="pixels",
        other_width=2,
    )
    n = base.shape[0]
    N3 = _similarity(base)
    N2 = _similarity(px)
    Xn = base @ N3[:3, :3].T + N3[:3, 3]
    un = px @ N2[:2, :2].T + N2[:2, 2]

    Xh = np.column_stack([Xn, np.ones(n)])
    zeros = np.zeros((n, 4))
    a_x = np.hstack([-Xh, zeros, un[:, :1] * Xh])  # eq. 6
    a_y = np.hstack([zeros, -Xh, un[:, 1:2] * Xh])  # eq. 7
    M = np.empty((2 * n, 12))
    M[0::2], M[1::2] = a_x, a_y  # eq. 8
    _, s, Vt = np.linalg.svd(M, full_matrices=False)  # eq. 11
    if s.size >= 11 and s[10] <= s[0] * 1e-12:
        raise ValueError(
            "dlt: the pairs leave the camera matrix undetermined (M has a null space of dim > 1)"
        )
    P = np.linalg.inv(N2) @ Vt[-1].reshape(3, 4) @ N3

    # The SVD fixes P up to sign; K R has positive determinant for a camera looking at the points.
    if np.linalg.det(P[:, :3]) < 0:
        P = -P
    M3 = P[:, :3]
    X_o = -np.linalg.solve(M3, P[:, 3])  # eq. 12
    Q, U = np.linalg.qr(np.linalg.inv(M3))  # eq. 13: inv(M3) = inv(R) inv(K)
    D = np.diag(np.sign(np.diag(U)))
    Q, U = Q @ D, D @ U  # make K's diagonal positive
    R = Q.T
    K = np.linalg.inv(U)
    K /= K[2, 2]
    t = -R @ X_o
    P = K @ np.column_stack([R, t])

    reproj = np.linalg.norm(project(P, base) - px, axis=1)
    points_cam = base @ R.T + t
    rays = np.column_stack([px, np.ones(n)]) @ np.linalg.inv(K).T
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    along = np.einsum("ij,ij->i", points_cam, rays)
    off_ray = np.linalg.norm(points_cam - along[:, None] * rays, axis=1)
    return DLTResult(
        K=K,
        R=R,
        t=t,
        P=P,
        camera_center_base=X_o,
        reprojection_error_px=reproj,
        residuals_mm=1000.0 * off_ray,
    )
