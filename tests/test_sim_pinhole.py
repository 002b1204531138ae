"""Camera math (pure numpy) and its agreement with PyBullet's own matrix builders."""

import numpy as np
import pytest

from app.sim import pinhole
from app.sim.icosphere import icosphere, mean_surface_radius, sphere_mesh
from app.sim.sphere_fit import fit_sphere_centre

ROUND_TRIP_PX = 1e-9
ROUND_TRIP_M = 1e-12
MATRIX_ATOL = 1e-6  # PyBullet returns float32 matrices


def test_intrinsics_follow_the_vertical_field_of_view():
    K = pinhole.intrinsics(640, 480, 60.0)
    assert K[0, 0] == pytest.approx(240.0 / np.tan(np.radians(30.0)))
    assert K[0, 0] == K[1, 1]
    assert (K[0, 2], K[1, 2]) == (319.5, 239.5)


def test_look_at_is_opencv_x_right_y_down_z_forward():
    T = pinhole.look_at([0.0, 0.0, 1.0], [5.0, 0.0, 1.0])  # looking along +x, z up
    R = T[:3, :3]
    assert np.allclose(R.T @ R, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)
    assert np.allclose(R[:, 2], [1, 0, 0])  # forward
    assert np.allclose(R[:, 0], [0, -1, 0])  # image right is the world's -y when facing +x
    assert np.allclose(R[:, 1], [0, 0, -1])  # image down is the world's down
    with pytest.raises(ValueError, match="parallel"):
        pinhole.look_at([0, 0, 1], [0, 0, 0], up=(0, 0, 1))


def test_view_and_projection_match_pybullet(sim):
    eye, target, up = [1.2, -0.7, 2.1], [0.3, 0.2, 0.5], [0.0, 0.0, 1.0]
    mine = pinhole.view_matrix_gl(pinhole.look_at(eye, target, up))
    theirs = sim.p.computeViewMatrix(eye, target, up, physicsClientId=sim.id)
    assert np.allclose(mine, theirs, atol=MATRIX_ATOL)
    proj = pinhole.projection_matrix_gl(640, 480, 55.0, 0.3, 6.0)
    ref = sim.p.computeProjectionMatrixFOV(55.0, 640 / 480, 0.3, 6.0, physicsClientId=sim.id)
    assert np.allclose(proj, ref, atol=MATRIX_ATOL)


def test_project_back_project_round_trip(rng):
    K = pinhole.intrinsics(640, 480, 60.0)
    points = rng.uniform([-1, -1, 0.5], [1, 1, 4], size=(100, 3))
    uv, z = pinhole.project(K, points)
    assert np.allclose(pinhole.back_project(K, uv, z), points, atol=ROUND_TRIP_M)
    again, _ = pinhole.project(K, pinhole.back_project(K, uv, z))
    assert np.allclose(again, uv, atol=ROUND_TRIP_PX)


def test_depth_buffer_to_metres_inverts_the_opengl_mapping():
    near, far = 0.3, 6.0
    z = np.array([0.3, 0.5, 1.0, 2.5, 6.0])
    d = (far / (far - near)) * (1.0 - near / z)  # the OpenGL depth of z
    assert np.allclose(pinhole.depth_buffer_to_m(d, near, far), z, rtol=1e-6)


def test_icosphere_is_closed_outward_and_scaled_to_its_mean_radius():
    V, F = icosphere(3)
    assert len(F) == 20 * 4 ** 3 and len(V) == 10 * 4 ** 3 + 2
    A, B, C = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    assert np.all(np.einsum("ij,ij->i", np.cross(B - A, C - A), A + B + C) > 0)
    V4, F4 = sphere_mesh(0.05, 4)
    assert mean_surface_radius(V4, F4) == pytest.approx(0.05, rel=1e-9)


def test_sphere_fit_on_a_one_sided_cap(rng):
    radius, centre = 0.05, np.array([0.1, -0.05, 1.4])
    directions = rng.normal(size=(4000, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    surface = centre + radius * directions
    toward_camera = (surface - centre) @ (-centre / np.linalg.norm(centre)) > 0.2 * radius
    cap = surface[toward_camera]  # what one camera at the origin sees
    fitted, residual = fit_sphere_centre(cap, radius)
    assert np.linalg.norm(fitted - centre) < 1e-9
    noisy = cap + rng.normal(scale=0.001, size=cap.shape)
    fitted, _ = fit_sphere_centre(noisy, radius)
    assert np.linalg.norm(fitted - centre) < 0.5e-3  # 1 mm noise on ~1,000 points
