"""Top-down grasp geometry on analytic point sets."""

import numpy as np
import pytest

from app.grasp import top_down_grasp

EXACT = 1e-9


def _box_surface(rng, centre, size, yaw, visible_side=True, n=4000):
    """Points on a box's top face, plus one side face (what a camera off to one side sees)."""
    sx, sy, sz = size
    top = np.column_stack([rng.uniform(-sx / 2, sx / 2, n), rng.uniform(-sy / 2, sy / 2, n), np.full(n, sz / 2)])
    parts = [top]
    if visible_side:
        side = np.column_stack([np.full(n, -sx / 2), rng.uniform(-sy / 2, sy / 2, n), rng.uniform(-sz / 2, sz / 2, n)])
        parts.append(side)
    pts = np.vstack(parts)
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return pts @ R.T + centre


def test_grasp_is_at_the_top_face_centre_despite_a_visible_side(rng):
    centre = np.array([1.0, -0.5, 0.8])
    pts = _box_surface(rng, centre, (0.12, 0.05, 0.06), yaw=0.4)
    g = top_down_grasp(pts, grip_depth_m=0.02)
    assert np.linalg.norm(g.T_base_tcp[:2, 3] - centre[:2]) < 2e-3  # the all-points centroid is ~2 cm off
    assert np.linalg.norm(g.centroid_base[:2] - centre[:2]) > 1e-2
    assert g.T_base_tcp[2, 3] == pytest.approx(centre[2] + 0.03 - 0.02, abs=1e-6)
    # jaws close across the 5 cm side: the TCP y axis is the box's local y axis (up to sign)
    local_y = np.array([-np.sin(0.4), np.cos(0.4), 0.0])
    assert abs(abs(g.T_base_tcp[:3, 1] @ local_y) - 1.0) < 1e-3
    assert g.width_m == pytest.approx(0.05, abs=3e-3) and g.length_m == pytest.approx(0.12, abs=3e-3)


def test_grasp_frame_is_a_rotation_pointing_down(rng):
    g = top_down_grasp(_box_surface(rng, np.zeros(3), (0.1, 0.1, 0.1), yaw=1.0))
    R = g.T_base_tcp[:3, :3]
    assert np.abs(R.T @ R - np.eye(3)).max() < EXACT and np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=EXACT)


def test_low_objects_keep_the_fingertips_above_the_belt(rng):
    pts = _box_surface(rng, np.array([0, 0, 0.01]), (0.05, 0.05, 0.02), yaw=0.0)
    g = top_down_grasp(pts, grip_depth_m=0.05, min_clearance_m=0.005)
    assert g.T_base_tcp[2, 3] == pytest.approx(pts[:, 2].min() + 0.005, abs=1e-9)


@pytest.mark.parametrize("bad, message", [(np.zeros((5, 3)), "at least"), (np.zeros((10, 2)), "shape")])
def test_bad_points_are_rejected(bad, message):
    with pytest.raises(ValueError, match=message):
        top_down_grasp(bad)


def test_belt_points_around_the_object_change_neither_axes_nor_extents(rng):
    """A learned mask spills a few pixels onto the belt around the object: those points lie at the
    support's height and must not widen the extents or turn the jaws."""
    centre = np.array([1.0, 0.0, 0.83])  # a 6 cm tall box standing on a belt at z = 0.80
    yaw = -0.4
    pts = _box_surface(rng, centre, (0.064, 0.051, 0.06), yaw=yaw)
    angle = rng.uniform(-np.pi, np.pi, 3000)
    radius = rng.uniform(0.045, 0.06, 3000)  # a ring 1-2.5 cm beyond the box's corners, elongated
    ring = np.column_stack([centre[0] + 1.4 * radius * np.cos(angle), centre[1] + radius * np.sin(angle),
                            np.full(3000, 0.80)])
    g = top_down_grasp(np.vstack([pts, ring]))
    assert g.width_m == pytest.approx(0.051, abs=3e-3) and g.length_m == pytest.approx(0.064, abs=3e-3)
    local_y = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    assert abs(abs(g.T_base_tcp[:3, 1] @ local_y) - 1.0) < 1e-3
    assert g.T_base_tcp[2, 3] >= 0.80 + 0.005  # the fingertip clamp still sees the belt


@pytest.mark.parametrize("side", [False, True])
@pytest.mark.parametrize("yaw", [0.2, 0.6, 0.785, 1.3])
def test_jaws_close_across_a_square_footprint_not_its_diagonal(rng, yaw, side):
    """A square top (a lego brick seen from above) has no principal axes: the jaws still close
    across a side, at the side's width, never across a corner-to-corner span."""
    pts = _box_surface(rng, np.array([1.0, 0.2, 0.83]), (0.092, 0.092, 0.066), yaw=yaw, visible_side=side)
    g = top_down_grasp(pts)
    assert g.width_m == pytest.approx(0.092, abs=4e-3)
    edge = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    assert min(abs(g.T_base_tcp[:3, 1] @ edge), abs(np.cross(g.T_base_tcp[:3, 1], edge)[2])) < np.sin(np.radians(4))
