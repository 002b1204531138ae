"""Rigid-transform helpers in pure numpy: checks, conversions and error measures.

Conventions: 4x4 homogeneous matrices ``T_a_b`` map points in frame b to frame a;
roll-pitch-yaw is the URDF convention, R = Rz(yaw) Ry(pitch) Rx(roll); angles in [rad].
"""

from __future__ import annotations

import numpy as np

RIGID_TOLERANCE = 1e-6  # max |R^T R - I| and |det R - 1| accepted as a rotation


def as_transform(T, name: str = "transform", tolerance: float = RIGID_TOLERANCE) -> np.ndarray:
    """Return ``T`` as a float (4, 4) array, raising ValueError unless it is a finite rigid transform."""
    arr = np.asarray(T, dtype=float)
    if arr.shape != (4, 4):
        raise ValueError(f"{name}: expected a 4x4 homogeneous matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains non-finite values (NaN or inf)")
    if not np.allclose(arr[3], [0.0, 0.0, 0.0, 1.0], atol=tolerance):
        raise ValueError(f"{name}: last row must be [0, 0, 0, 1], got {arr[3].tolist()}")
    R = arr[:3, :3]
    ortho = np.abs(R.T @ R - np.eye(3)).max()
    det = np.linalg.det(R)
    if ortho > tolerance or abs(det - 1.0) > tolerance:
        raise ValueError(
            f"{name}: rotation block is not a rotation (|R^T R - I| = {ortho:.2e}, det = {det:.6f}); "
            f"expected orthonormal with det +1 within {tolerance:g}"
        )
    return arr


def rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_to_matrix(rpy) -> np.ndarray:
    """(3,) roll, pitch, yaw [rad] -> (3, 3) rotation Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(v) for v in rpy)
    return rot_z(y) @ rot_y(p) @ rot_x(r)


def matrix_to_rpy(R) -> np.ndarray:
    """(3, 3) rotation -> roll, pitch, yaw [rad], the inverse of :func:`rpy_to_matrix`."""
    R = np.asarray(R, dtype=float)
    pitch = np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))
    if np.hypot(R[0, 0], R[1, 0]) < 1e-12:  # gimbal lock: put everything into roll
        return np.array([np.arctan2(-R[1, 2], R[1, 1]), pitch, 0.0])
    return np.array([np.arctan2(R[2, 1], R[2, 2]), pitch, np.arctan2(R[1, 0], R[0, 0])])


def make_transform(R=None, t=None) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if t is not None:
        T[:3, 3] = t
    return T


def pose_to_transform(xyz_rpy) -> np.ndarray:
    """(6,) x, y, z [m], roll, pitch, yaw [rad] -> (4, 4) transform."""
    v = np.asarray(xyz_rpy, dtype=float)
    return make_transform(rpy_to_matrix(v[3:6]), v[:3])


def invert_transform(T) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def skew(v) -> np.ndarray:
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rotation_angle(R) -> float:
    """Geodesic angle [rad] of a rotation, arccos((tr R - 1) / 2) computed stably near 0 and pi."""
    R = np.asarray(R, dtype=float)
    s = 0.5 * np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    c = 0.5 * (np.trace(R) - 1.0)
    return float(np.arctan2(s, c))


def angle_between(R_a, R_b) -> float:
    """Geodesic angle [rad] between two rotations."""
    return rotation_angle(np.asarray(R_a).T @ np.asarray(R_b))


def nearest_rotation(M) -> np.ndarray:
    """Project a 3x3 matrix onto SO(3) (closest rotation in the Frobenius norm)."""
    U, _, Vt = np.linalg.svd(np.asarray(M, dtype=float))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def paper_error_vector(T_d, T_n) -> np.ndarray:
    """The paper's eq. 38 vector F for desired pose ``T_d`` and current pose ``T_n``.

    F = [t_d - t_n ; -1 + n_n.n_d ; -1 + o_n.o_d ; -1 + a_n.a_d], where n, o, a are the
    rotation columns. Returns shape (6,).
    """
    T_d = np.asarray(T_d, dtype=float)
    T_n = np.asarray(T_n, dtype=float)
    dots = np.einsum("ij,ij->j", T_n[:3, :3], T_d[:3, :3])
    return np.concatenate([T_d[:3, 3] - T_n[:3, 3], dots - 1.0])


def paper_metric(T_d, T_n) -> float:
    """Norm of eq. 38 between two homogeneous matrices (the paper's error metric)."""
    return float(np.linalg.norm(paper_error_vector(T_d, T_n)))
