"""Pinhole camera math in pure numpy, in the OpenCV convention (x right, y down, z forward).

The OpenGL conventions PyBullet renders with (eye looking down -z with y up, a non-linear
depth buffer, column-major matrices) are converted here and nowhere else:

* ``view_matrix_gl(T_world_cam)`` and ``projection_matrix_gl(...)`` build what
  ``getCameraImage`` takes from an OpenCV pose and the intrinsics;
* ``depth_buffer_to_m`` turns the z-buffer d in [0, 1] into metric depth along the optical axis.

Pixel coordinates (u, v) are OpenCV's: the centre of the top-left pixel is (0, 0), so the
principal point of a centred projection is ((W - 1) / 2, (H - 1) / 2).
"""

from __future__ import annotations

import numpy as np

# OpenCV camera frame -> OpenGL eye frame (and back): flip y and z.
T_GL_CV = np.diag([1.0, -1.0, -1.0, 1.0])


def intrinsics(width: int, height: int, fovy_deg: float) -> np.ndarray:
    """(3, 3) K of a centred pinhole with vertical field of view ``fovy_deg``: fx = fy = (H/2)/tan(fovy/2)."""
    f = 0.5 * height / np.tan(0.5 * np.radians(fovy_deg))
    return np.array([[f, 0.0, 0.5 * (width - 1)], [0.0, f, 0.5 * (height - 1)], [0.0, 0.0, 1.0]])


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) T_world_cam of a camera at ``eye`` [m] looking at ``target`` [m], OpenCV axes.

    z points at the target, x is right in the image, y down; ``up`` must not be parallel to the
    viewing direction.
    """
    eye = np.asarray(eye, dtype=float)
    z = np.asarray(target, dtype=float) - eye
    if np.linalg.norm(z) < 1e-9:
        raise ValueError("look_at: eye and target coincide; expected distinct points")
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=float))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError(f"look_at: up {tuple(up)} is parallel to the viewing direction; choose another up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye
    return T


def view_matrix_gl(T_world_cam: np.ndarray) -> list[float]:
    """PyBullet's viewMatrix (16 floats, column-major OpenGL world -> eye) for an OpenCV camera pose."""
    T_cam_world = np.linalg.inv(np.asarray(T_world_cam, dtype=float))
    return (T_GL_CV @ T_cam_world).T.reshape(-1).tolist()


def projection_matrix_gl(width: int, height: int, fovy_deg: float, near_m: float, far_m: float) -> list[float]:
    """PyBullet's projectionMatrix (16 floats, column-major), as computeProjectionMatrixFOV builds it."""
    f = 1.0 / np.tan(0.5 * np.radians(fovy_deg))
    aspect = width / height
    P = np.array([
        [f / aspect, 0.0, 0.0, 0.0],
        [0.0, f, 0.0, 0.0],
        [0.0, 0.0, (far_m + near_m) / (near_m - far_m), 2.0 * far_m * near_m / (near_m - far_m)],
        [0.0, 0.0, -1.0, 0.0],
    ])
    return P.T.reshape(-1).tolist()


def depth_buffer_to_m(depth_buffer: np.ndarray, near_m: float, far_m: float) -> np.ndarray:
    """OpenGL z-buffer values d in [0, 1] -> depth z [m] along the optical axis (float32).

    z = far * near / (far - (far - near) * d); d = 1 (nothing drawn) gives z = far.
    """
    d = np.asarray(depth_buffer, dtype=np.float64)
    return (far_m * near_m / (far_m - (far_m - near_m) * d)).astype(np.float32)


def transform_points(T_a_b: np.ndarray, points_b) -> np.ndarray:
    """Apply a (4, 4) transform to (N, 3) points."""
    P = np.asarray(points_b, dtype=float).reshape(-1, 3)
    T = np.asarray(T_a_b, dtype=float)
    return P @ T[:3, :3].T + T[:3, 3]


def project(K: np.ndarray, points_cam) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) camera-frame points [m] -> (pixels (N, 2) [px], depth z (N,) [m])."""
    P = np.asarray(points_cam, dtype=float).reshape(-1, 3)
    z = P[:, 2]
    uv = (P[:, :2] / z[:, None]) * np.array([K[0, 0], K[1, 1]]) + np.array([K[0, 2], K[1, 2]])
    return uv, z


def back_project(K: np.ndarray, pixels, depth_m) -> np.ndarray:
    """Pixels (N, 2) [px] with depth z (N,) [m] along the optical axis -> (N, 3) camera-frame points [m]."""
    uv = np.asarray(pixels, dtype=float).reshape(-1, 2)
    z = np.asarray(depth_m, dtype=float).reshape(-1)
    x = (uv[:, 0] - K[0, 2]) / K[0, 0] * z
    y = (uv[:, 1] - K[1, 2]) / K[1, 1] * z
    return np.column_stack([x, y, z])


def depth_points(K: np.ndarray, depth_m: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Camera-frame points (M, 3) [m] of the pixels selected by ``mask`` (H, W) bool (all if None)."""
    depth_m = np.asarray(depth_m)
    if mask is None:
        mask = np.ones(depth_m.shape, dtype=bool)
    v, u = np.nonzero(mask)
    return back_project(K, np.column_stack([u, v]), depth_m[v, u])
