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


def _block(lo, hi, step=0.005):
    axes = [np.arange(a, b + 1e-9, step) for a, b in zip(lo, hi)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def test_nearest_distance_between_clouds():
    from pipelines.perception import nearest_distance

    a, b = _block((0, 0, 0), (0.01, 0.03, 0.05)), _block((0.017, 0, 0), (0.09, 0.08, 0.08))
    assert nearest_distance(a, b) == pytest.approx(0.007, abs=1e-9)
    assert nearest_distance(a, np.zeros((0, 3))) == float("inf")


def test_a_pinch_with_no_feasible_grasp_touching_another_object_is_hemmed_in(monkeypatch):
    """The flags the controller defers a part (a mug's handle detected beside its body) and a crowded
    object by; the planner stubbed out to find nothing (what it finds is test_planned_grasps.py's)."""
    import pipelines.grasp_planner as grasp_planner
    from app.grasp import top_down_grasp
    from pipelines.perception import HEMMED_M, HEMMED_PINCH_M, PerceivedObject, _with_planned

    def obj(points):
        centre = points.mean(axis=0)
        return PerceivedObject("other", 0.9, points, centre, centre, np.ones(3), top_down_grasp(points), 100)

    handle = obj(_block((0, 0, 0.8), (0.01, 0.03, 0.85)))
    body = obj(_block((0.01 + HEMMED_M / 2, -0.02, 0.8), (0.09, 0.06, 0.88)))
    far = obj(_block((0.3, 0, 0.8), (0.36, 0.06, 0.86)))
    monkeypatch.setattr(grasp_planner, "ranked_grasps", lambda *a, **k: [])
    assert _with_planned(handle, [handle, body, far], np.eye(4), 0.8, None).hemmed_in
    assert not _with_planned(handle, [handle, far], np.eye(4), 0.8, None).hemmed_in
    assert not _with_planned(handle, [handle], np.eye(4), 0.8, None).hemmed_in
    # A handle seen 2 cm thick (depth noise), the planner's minimum width (15 mm) passed: still a part.
    thick = obj(_block((-0.01, 0, 0.8), (0.01, 0.03, 0.85)))
    assert 0.015 < thick.grasp.width_m < HEMMED_PINCH_M
    assert _with_planned(thick, [thick, body, far], np.eye(4), 0.8, None).hemmed_in
    # An object of its own beside the body (the fallback grips it 6 cm wide) is tried as it is.
    block = obj(_block((-0.06 - HEMMED_M / 2, 0, 0.8), (-HEMMED_M / 2, 0.06, 0.85)))
    assert handle.grasp.width_m < HEMMED_PINCH_M < block.grasp.width_m
    beside = _with_planned(block, [block, handle, body], np.eye(4), 0.8, None)
    assert beside.crowded and not beside.hemmed_in  # it waits for its neighbour, as an object of its own
    assert not _with_planned(block, [block, far], np.eye(4), 0.8, None).crowded
