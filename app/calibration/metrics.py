"""Error measures between an estimated and a reference camera <- robot transform.

All take (4, 4) T_cam_base matrices (estimate first, reference second) unless stated.
"""

from __future__ import annotations

import numpy as np

from app.spatial import nearest_rotation, paper_error_vector, rotation_angle


def translation_error_mm(T_est, T_ref) -> float:
    """|t_est - t_ref| [mm]: how far the estimate puts the robot-base origin in the camera frame."""
    return 1000.0 * float(np.linalg.norm(np.asarray(T_est)[:3, 3] - np.asarray(T_ref)[:3, 3]))


def rotation_error_deg(T_est, T_ref) -> float:
    """Geodesic angle [deg] between the rotation blocks.

    A non-orthonormal estimate (the paper's plain regression) is measured by the nearest
    rotation to R_ref^T R_est; :func:`orthonormality_error` reports how far it is from one.
    """
    R_rel = np.asarray(T_ref)[:3, :3].T @ np.asarray(T_est)[:3, :3]
    return float(np.degrees(rotation_angle(nearest_rotation(R_rel))))


def orthonormality_error(T) -> float:
    """max |R^T R - I| of the rotation block (0 for a rigid transform)."""
    R = np.asarray(T)[:3, :3]
    return float(np.abs(R.T @ R - np.eye(3)).max())


def paper_metric(T_est, T_ref) -> float:
    """The paper's error between two homogeneous matrices: norm of eq. 38 without its last element.

    ||[t_ref - t_est ; -1 + n_est.n_ref ; -1 + o_est.o_ref]||, translation in [m], as in the
    paper's Results (1.788e-7 for its eq. 47).
    """
    return float(np.linalg.norm(paper_error_vector(T_ref, T_est)[:5]))


def heldout_errors_mm(T_cam_base, points_base, points_cam) -> np.ndarray:
    """Per-point distance [mm], shape (N,), between T_cam_base applied to held-out robot points
    (N, 3) [m] and their camera-frame positions (N, 3) [m] (measured or true)."""
    T = np.asarray(T_cam_base, dtype=float)
    base = np.asarray(points_base, dtype=float)
    mapped = base @ T[:3, :3].T + T[:3, 3]
    return 1000.0 * np.linalg.norm(mapped - np.asarray(points_cam, dtype=float), axis=1)
