"""Perception pipeline on analytic depth images (a box on a plane under a downward camera)."""

import numpy as np
import pytest

from app.sim.pinhole import intrinsics, look_at
from detectors.detection import Detection
from pipelines.masks import distinct_detections
from pipelines.perception import perceive

W, H = 320, 240
GRASP_TOL_M = 2e-3


def _scene(centre_xy=(0.02, -0.01), size=(0.10, 0.06, 0.08), noise_m=0.0, seed=0):
    """Depth [m] and the box's mask, camera 1 m above the plane z = 0 looking straight down."""
    K = intrinsics(W, H, 50.0)
    T_base_cam = look_at((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0))
    v, u = np.mgrid[0:H, 0:W]
    rays_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u, float)], axis=-1)
    rays_base = rays_cam @ T_base_cam[:3, :3].T  # direction per unit camera depth
    eye = T_base_cam[:3, 3]
    sx, sy, sz = size
    t_top = (sz - eye[2]) / rays_base[..., 2]  # camera depth where the ray meets z = sz
    hit = eye + rays_base * t_top[..., None]
    on_box = (np.abs(hit[..., 0] - centre_xy[0]) <= sx / 2) & (np.abs(hit[..., 1] - centre_xy[1]) <= sy / 2)
    t_floor = -eye[2] / rays_base[..., 2]
    depth = np.where(on_box, t_top, t_floor).astype(np.float32)
    if noise_m:
        depth += np.random.default_rng(seed).normal(0.0, noise_m, depth.shape).astype(np.float32)
    return depth, on_box, K, T_base_cam


def _detection(mask):
    v, u = np.nonzero(mask)
    return Detection("box", 1, 0.9, np.array([u.min(), v.min(), u.max() + 1, v.max() + 1], float), mask)


@pytest.mark.parametrize("noise_m", [0.0, 0.001])
def test_box_grasp_point_and_height(noise_m, tmp_path):
    depth, mask, K, T_base_cam = _scene(noise_m=noise_m)
    [obj] = perceive([_detection(mask)], depth, K, T_base_cam, ply_dir=tmp_path)
    assert np.linalg.norm(obj.grasp.T_base_tcp[:2, 3] - [0.02, -0.01]) < GRASP_TOL_M
    assert obj.grasp.top_z_m == pytest.approx(0.08, abs=3 * noise_m + 1e-3)
    # jaws across the 6 cm side (base y)
    assert abs(obj.grasp.T_base_tcp[1, 1]) == pytest.approx(1.0, abs=1e-2)
    assert obj.grasp.width_m == pytest.approx(0.06, abs=6e-3)
    assert list(tmp_path.glob("*.ply"))


def test_empty_and_tiny_masks_give_no_objects():
    depth, mask, K, T = _scene()
    tiny = np.zeros_like(mask)
    tiny[100:102, 100:102] = True
    assert perceive([], depth, K, T) == []
    assert perceive([_detection(tiny)], depth, K, T) == []


def test_mask_of_wrong_shape_is_rejected():
    depth, mask, K, T = _scene()
    with pytest.raises(ValueError, match="mask shape"):
        perceive([_detection(np.pad(mask, ((0, 1), (0, 0))))], depth, K, T)


def _rect(r0, r1, c0, c1):
    mask = np.zeros((H, W), bool)
    mask[r0:r1, c0:c1] = True
    return mask


def test_a_part_seen_beside_its_whole_is_dropped():
    whole, part, apart = _detection(_rect(50, 90, 50, 130)), _detection(_rect(55, 85, 60, 90)), \
        _detection(_rect(150, 190, 200, 260))
    assert distinct_detections([part, whole, apart]) == [whole, apart]


def test_a_mask_over_two_detected_objects_is_dropped():
    left, right = _detection(_rect(50, 90, 50, 88)), _detection(_rect(52, 88, 92, 130))
    both = _detection(_rect(48, 92, 48, 132))
    assert distinct_detections([both, left, right]) == [left, right]


def test_an_object_in_two_pieces_becomes_one_detection():
    a, b = _detection(_rect(50, 90, 50, 100)), _detection(_rect(50, 90, 80, 130))  # 40 % of each in the other
    [one] = distinct_detections([a, b])
    assert one.mask.sum() == 40 * 80 and one.class_name == "box"
    c = _detection(_rect(50, 90, 90, 140))  # 20 % of it in a: two objects side by side
    assert distinct_detections([a, c]) == [a, c]
    assert distinct_detections([]) == []
