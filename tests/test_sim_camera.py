"""The RGB-D camera in DIRECT mode: its K and true pose explain what it renders, its depth is metric."""

import numpy as np
import pytest

from app.sim import CameraConfig, CellConfig, World, pinhole
from app.sim.camera import select_renderer
from app.sim.client import BulletClient

SURFACE_TOLERANCE_M = 1e-3  # back-projected box pixels lie this close to the box's surface
PLANE_DEPTH_TOLERANCE_M = 0.5e-3
NOISE_SIGMA_RTOL = 0.1


def _egl_available() -> bool:
    with BulletClient() as sim:
        return select_renderer(sim, "auto") == "egl"


RENDERERS = ["tiny", pytest.param("egl", marks=pytest.mark.skipif(not _egl_available(), reason="no EGL plugin"))]


def _bare_cell(camera: CameraConfig) -> CellConfig:
    return CellConfig(belt=None, bins=None, camera=camera)


@pytest.mark.parametrize("renderer", RENDERERS)
def test_projection_and_back_projection_with_the_true_pose(renderer):
    box_xy, size = np.array([2.0, -2.0]), np.array([0.2, 0.3, 0.15])
    camera = CameraConfig(eye_m=(3.0, -1.2, 1.4), target_m=(2.0, -2.0, 0.05), width_px=320, height_px=240,
                          renderer=renderer)
    with World(_bare_cell(camera), rng=np.random.default_rng(0)) as world:
        box = world.spawn("box", box_xy, yaw_rad=0.3, bottom_z=0.0, size=size, rgb=(0.8, 0.2, 0.2))
        world.step(30)
        frame = world.camera.render(world.steps)
        assert frame.renderer == renderer and frame.rgb.dtype == np.uint8 and frame.depth_m.dtype == np.float32
        T_base_box = world.object_pose(box.body)
    mask = frame.segmentation == box.body
    assert mask.sum() > 500
    # Back-project: every box pixel lands on the box's surface.
    points_cam = pinhole.depth_points(frame.K, frame.depth_m, mask)
    points_box = pinhole.transform_points(np.linalg.inv(T_base_box) @ frame.T_base_cam, points_cam)
    outside = np.max(np.abs(points_box) - size / 2, axis=1)  # 0 on the surface, < 0 inside
    assert np.max(np.abs(outside)) < SURFACE_TOLERANCE_M
    # Project: the top face's corners, pulled 2 px towards its centre, fall on box pixels.
    half = size / 2
    corners_box = np.array([[sx * half[0], sy * half[1], half[2]] for sx in (-1, 1) for sy in (-1, 1)])
    corners_cam = pinhole.transform_points(frame.T_cam_base @ T_base_box, corners_box)
    uv, _ = pinhole.project(frame.K, corners_cam)
    centre_uv, _ = pinhole.project(frame.K, pinhole.transform_points(frame.T_cam_base @ T_base_box, [0, 0, half[2]]))
    inward = uv + 2.0 * (centre_uv - uv) / np.linalg.norm(centre_uv - uv, axis=1, keepdims=True)
    for u, v in np.rint(inward).astype(int):
        assert mask[v, u]


@pytest.mark.parametrize("renderer", RENDERERS)
def test_depth_of_a_plane_at_a_known_distance(renderer):
    height = 1.2
    camera = CameraConfig(eye_m=(-2.5, 2.5, height), target_m=(-2.5, 2.5, 0.0), up=(1.0, 0.0, 0.0),
                          width_px=160, height_px=120, renderer=renderer)
    with World(_bare_cell(camera), rng=np.random.default_rng(0)) as world:
        frame = world.camera.render()
        floor = frame.segmentation == world.floor
    assert floor.mean() > 0.99
    assert np.max(np.abs(frame.depth_m[floor] - height)) < PLANE_DEPTH_TOLERANCE_M


def test_depth_noise_grows_with_distance_squared():
    height, sigma_1m = 1.5, 0.001
    camera = CameraConfig(eye_m=(-2.5, 2.5, height), target_m=(-2.5, 2.5, 0.0), up=(1.0, 0.0, 0.0),
                          width_px=160, height_px=120, renderer="tiny", depth_noise_m_at_1m=sigma_1m)
    with World(_bare_cell(camera), rng=np.random.default_rng(0)) as world:
        clean = world.camera.render(noise=False)
        noisy = world.camera.render()
        assert world.camera.fps > 0
    diff = (noisy.depth_m - clean.depth_m)[clean.segmentation == world.floor]
    assert np.std(diff) == pytest.approx(sigma_1m * height ** 2, rel=NOISE_SIGMA_RTOL)
    assert abs(np.mean(diff)) < 0.1 * sigma_1m


def test_camera_config_errors_name_the_field():
    with pytest.raises(ValueError, match=r"CameraConfig.far_m: got 0.1; expected a number > near_m"):
        CameraConfig(far_m=0.1)
    with pytest.raises(ValueError, match=r"CameraConfig.renderer: got 'vulkan'; expected one of auto, egl, tiny"):
        CameraConfig(renderer="vulkan")
