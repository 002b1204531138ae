"""Grasp sampling and scoring (app/antipodal.py) on synthetic clouds whose right grasps are known.

Each shape is sampled densely on its whole surface with exact outward normals, then reduced to
what a camera above and to one side sees (back faces culled, hidden points dropped by a depth
buffer) and thinned on a 5 mm voxel grid, as the cell's clouds are.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app import antipodal, jaw_boxes
from app.antipodal import GraspCandidate, plan_grasps

BELT_Z = 0.8
CENTRE_XY = np.array([1.0, 0.05])
EYE_OFFSET = np.array([0.6, 0.4, 1.2])  # camera above the object, off to one side
PIXEL_RAD = 0.002  # a depth-buffer cell (about 3 mm at 1.5 m)
VOXEL_M = 0.005
WIDTH_TOL_M = 0.005
AXIS_TOL = np.cos(np.radians(10.0))
SWEEP_M = 0.05


def _rot_z(yaw):
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _seen(points, normals, eye):
    """The points a pinhole camera at ``eye`` sees: front-facing and nearest in their pixel."""
    to_eye = eye - points
    front = np.einsum("nk,nk->n", normals, to_eye) > 0
    forward = points.mean(axis=0) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = points - eye
    depth = rel @ forward
    pix = np.floor(np.column_stack([rel @ right, rel @ up]) / depth[:, None] / PIXEL_RAD).astype(np.int64)
    key = (pix[:, 0] - pix[:, 0].min()) * 100_000 + (pix[:, 1] - pix[:, 1].min())
    nearest = np.full(key.max() + 1, np.inf)
    np.minimum.at(nearest, key, depth)  # hidden surfaces fill pixels too: back faces block the view
    visible = front & (depth <= nearest[key] + 0.002)
    return points[visible], normals[visible]


def _voxel(points, normals):
    keys = np.floor(points / VOXEL_M).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    first = np.sort(first)
    return points[first], normals[first]


def _view(points, normals, yaw, origin):
    R = _rot_z(yaw)
    pts, nrm = points @ R.T + origin, normals @ R.T
    return _voxel(*_seen(pts, nrm, origin + EYE_OFFSET))


def _box(rng, size, n=60_000):
    """Surface points and normals of a box of ``size`` (x, y, z) with its bottom face at z = 0."""
    half = np.asarray(size) / 2
    axis = rng.integers(0, 3, n)
    sign = rng.choice([-1.0, 1.0], n)
    u = rng.uniform(-1.0, 1.0, (n, 3)) * half
    u[np.arange(n), axis] = sign * half[axis]
    nrm = np.zeros((n, 3))
    nrm[np.arange(n), axis] = sign
    return u + [0.0, 0.0, half[2]], nrm


def _cylinder(rng, radius, length, n=60_000):
    """A cylinder lying along x on z = 0: its side and end caps."""
    t = rng.uniform(0, 2 * np.pi, n)
    x = rng.uniform(-length / 2, length / 2, n)
    side = np.column_stack([x, radius * np.cos(t), radius * (1 + np.sin(t))])
    side_n = np.column_stack([np.zeros(n), np.cos(t), np.sin(t)])
    r = radius * np.sqrt(rng.uniform(0, 1, n // 4))
    t2 = rng.uniform(0, 2 * np.pi, n // 4)
    sign = rng.choice([-1.0, 1.0], n // 4)
    caps = np.column_stack([sign * length / 2, r * np.cos(t2), radius + r * np.sin(t2)])
    caps_n = np.column_stack([sign, np.zeros(n // 4), np.zeros(n // 4)])
    return np.vstack([side, caps]), np.vstack([side_n, caps_n])


MUG = {"outer": 0.04, "inner": 0.034, "height": 0.09, "floor": 0.008, "loop": 0.022, "tube": 0.006}


def _mug(rng, n=80_000):
    """An upright hollow cylinder on z = 0 with a handle (a half torus) on its +x side.
    Returns body points, body normals, handle points, handle normals."""
    m = MUG
    t = rng.uniform(0, 2 * np.pi, n)
    z = rng.uniform(0, m["height"], n)
    radial = np.column_stack([np.cos(t), np.sin(t), np.zeros(n)])
    outer = radial * m["outer"] + np.column_stack([np.zeros((n, 2)), z])
    zi = rng.uniform(m["floor"], m["height"], n)
    inner = radial * m["inner"] + np.column_stack([np.zeros((n, 2)), zi])
    r_rim = rng.uniform(m["inner"], m["outer"], n // 4)
    t_rim = t[: n // 4]
    rim = np.column_stack([r_rim * np.cos(t_rim), r_rim * np.sin(t_rim), np.full(n // 4, m["height"])])
    r_fl = m["inner"] * np.sqrt(rng.uniform(0, 1, n // 4))
    floor = np.column_stack([r_fl * np.cos(t_rim), r_fl * np.sin(t_rim), np.full(n // 4, m["floor"])])
    up = np.tile([0.0, 0.0, 1.0], (n // 4, 1))
    body = np.vstack([outer, inner, rim, floor])
    body_n = np.vstack([radial, -radial, up, up])
    # The handle: a tube of radius `tube` along a half circle of radius `loop` in the x-z plane,
    # centred on the outer wall at mid height, bulging out along +x.
    phi = rng.uniform(-np.pi / 2, np.pi / 2, n // 2)
    psi = rng.uniform(0, 2 * np.pi, n // 2)
    centre = np.column_stack([m["outer"] - 0.004 + m["loop"] * np.cos(phi), np.zeros(n // 2),
                              m["height"] / 2 + m["loop"] * np.sin(phi)])
    radial_h = np.column_stack([np.cos(phi), np.zeros(n // 2), np.sin(phi)])
    tube_n = np.cos(psi)[:, None] * radial_h + np.sin(psi)[:, None] * np.array([0.0, 1.0, 0.0])
    handle = centre + m["tube"] * tube_n
    keep = np.linalg.norm(handle[:, :2], axis=1) > m["outer"]  # the part outside the body
    return body, body_n, handle[keep], tube_n[keep]


def _off_body(handle_base):
    """Handle points of the loop itself: the roots blend into the wall, and a pad clamping the body
    beside a root touches its first tube diameter (its corner reaches under the loop's start)."""
    return np.linalg.norm(handle_base[:, :2] - _origin()[:2], axis=1) > MUG["outer"] + 2 * MUG["tube"]


def _assert_on_the_wall(c):
    """Both contacts on the mug's wall, at its rim or across its body (a tilted line across the body
    meets the rim on one side and the wall lower down on the other): at a horizontal distance from
    the axis between the inner and the outer radius, give or take a voxel and a half."""
    for sign in (1.0, -1.0):
        contact = c.T_base_tcp[:3, 3] + sign * c.width_m / 2 * c.T_base_tcp[:3, 1]
        r = np.linalg.norm(contact[:2] - _origin()[:2])
        assert MUG["inner"] - 1.5 * VOXEL_M <= r <= MUG["outer"] + 1.5 * VOXEL_M, f"a contact {r:.4f} m from the axis"


def _origin():
    return np.array([CENTRE_XY[0], CENTRE_XY[1], BELT_Z])


def _best(points, normals, seed=0, **kw) -> GraspCandidate:
    found = plan_grasps(points, normals, np.random.default_rng(seed), support_z_m=BELT_Z, **kw)
    assert found, "no feasible grasp"
    return found[0]


def _in_jaws(candidate, points):
    """Which of ``points`` lie in the candidate's finger boxes (open by the pre-grasp margin, swept
    SWEEP_M back along the approach: the descent) and which between its pads."""
    q = (points - candidate.T_base_tcp[:3, 3]) @ candidate.T_base_tcp[:3, :3]
    tip = jaw_boxes.FINGERTIP_BEYOND_TCP_M
    open_half = min(candidate.width_m + antipodal.PREGRASP_MARGIN_M, jaw_boxes.MAX_WIDTH_M) / 2
    slab = (np.abs(q[:, 0]) <= jaw_boxes.FINGER_WIDTH_M / 2) & (q[:, 2] <= tip)
    fingers = (slab & (q[:, 2] >= tip - jaw_boxes.FINGER_DEPTH_M - SWEEP_M)
               & (np.abs(q[:, 1]) >= open_half) & (np.abs(q[:, 1]) <= open_half + jaw_boxes.FINGER_THICKNESS_M))
    between = slab & (q[:, 2] >= tip - jaw_boxes.FINGER_DEPTH_M) & (np.abs(q[:, 1]) < open_half)
    return fingers, between


def _check_frame(c: GraspCandidate):
    R = c.T_base_tcp[:3, :3]
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) == pytest.approx(1.0, abs=1e-9)
    assert c.tilt_deg <= antipodal.MAX_TILT_DEG + 1e-6
    assert c.terms["fingertip_height_m"] >= jaw_boxes.MIN_SUPPORT_CLEARANCE_M - 1e-9


@pytest.mark.parametrize("yaw", [0.0, 0.4, 1.2])
def test_box_is_closed_across_two_parallel_faces(yaw):
    rng = np.random.default_rng(1)
    size = np.array([0.07, 0.045, 0.05])
    pts, nrm = _view(*_box(rng, size), yaw, _origin())
    best = _best(pts, nrm)
    _check_frame(best)
    local = _rot_z(yaw)
    along = np.abs(local.T @ best.T_base_tcp[:3, 1])  # closing axis in the box's axes
    axis = int(np.argmax(along))
    assert axis in (0, 1) and along[axis] >= AXIS_TOL
    assert best.width_m == pytest.approx(size[axis], abs=WIDTH_TOL_M)


def test_cylinder_on_its_side_is_closed_across_its_axis():
    rng = np.random.default_rng(2)
    radius, yaw = 0.03, 0.5
    pts, nrm = _view(*_cylinder(rng, radius, 0.14), yaw, _origin())
    best = _best(pts, nrm)
    _check_frame(best)
    axis = _rot_z(yaw)[:, 0]
    assert abs(best.T_base_tcp[:3, 1] @ axis) <= np.sin(np.radians(10.0))
    assert 2 * radius - 0.008 <= best.width_m <= 2 * radius + WIDTH_TOL_M


@pytest.mark.parametrize("yaw", [0.0, 1.0, 2.5])
def test_mug_is_clamped_by_body_or_rim_never_through_the_handle(yaw):
    rng = np.random.default_rng(3)
    body, body_n, handle, handle_n = _mug(rng)
    R = _rot_z(yaw)
    pts, nrm = _view(np.vstack([body, handle]), np.vstack([body_n, handle_n]), yaw, _origin())
    found = plan_grasps(pts, nrm, np.random.default_rng(0), support_z_m=BELT_Z)
    assert found
    handle_base = handle @ R.T + _origin()
    for c in found[:3]:
        _check_frame(c)
        assert not _in_jaws(c, handle_base)[0].any(), f"a finger of a {c.family} grasp goes through the handle"
    best = found[0]
    assert not (_in_jaws(best, handle_base)[1] & _off_body(handle_base)).any(), "the best grasp closes on the handle"
    _assert_on_the_wall(best)


def test_the_mug_handle_blocks_grasps_that_would_pass_through_it():
    rng = np.random.default_rng(4)
    body, body_n, handle, handle_n = _mug(rng)
    pts, nrm = _view(np.vstack([body, handle]), np.vstack([body_n, handle_n]), 0.0, _origin())
    every = plan_grasps(pts, nrm, np.random.default_rng(0), support_z_m=BELT_Z, keep_infeasible=True)
    handle_base = handle + _origin()
    through = [c for c in every if _in_jaws(c, handle_base)[0].sum() > 20]
    assert through, "no sampled candidate reaches the handle: the test shows nothing"
    assert not any(c.feasible for c in through if c.terms["object_collisions"] > jaw_boxes.OBJECT_COLLISION_POINTS)
    assert all(not c.feasible or c.terms["object_collisions"] <= jaw_boxes.OBJECT_COLLISION_POINTS for c in every)


def test_thin_plate_is_closed_across_its_narrow_side_with_the_tips_above_the_belt():
    rng = np.random.default_rng(5)
    size = np.array([0.16, 0.08, 0.01])  # 16 cm: too long to straddle; 8 cm fits
    yaw = 0.7
    pts, nrm = _view(*_box(rng, size, 80_000), yaw, _origin())
    best = _best(pts, nrm)
    _check_frame(best)
    assert abs(_rot_z(yaw)[:, 1] @ best.T_base_tcp[:3, 1]) >= AXIS_TOL
    assert best.width_m == pytest.approx(size[1], abs=WIDTH_TOL_M)
    assert best.terms["fingertip_height_m"] >= jaw_boxes.MIN_SUPPORT_CLEARANCE_M


def test_a_plate_wider_than_the_stroke_both_ways_gets_no_straddling_grasp():
    rng = np.random.default_rng(6)
    pts, nrm = _view(*_box(rng, (0.18, 0.15, 0.01), 80_000), 0.3, _origin())
    for c in plan_grasps(pts, nrm, np.random.default_rng(0), support_z_m=BELT_Z):
        _check_frame(c)
        assert c.width_m <= jaw_boxes.MAX_WIDTH_M
        assert c.terms["object_collisions"] <= jaw_boxes.OBJECT_COLLISION_POINTS


def test_scene_points_in_the_jaws_make_a_grasp_infeasible():
    rng = np.random.default_rng(7)
    size = np.array([0.06, 0.04, 0.05])
    pts, nrm = _view(*_box(rng, size), 0.0, _origin())
    alone = _best(pts, nrm)
    # A neighbour's wall right where the best grasp's finger goes.
    finger = alone.T_base_tcp[:3, 3] + (alone.width_m / 2 + 0.012) * alone.T_base_tcp[:3, 1]
    wall = finger + rng.uniform(-0.01, 0.01, (200, 3))
    with_wall = plan_grasps(pts, nrm, np.random.default_rng(0), scene_points_base=wall, support_z_m=BELT_Z,
                            keep_infeasible=True)
    same = min(with_wall, key=lambda c: np.abs(c.T_base_tcp - alone.T_base_tcp).max())
    assert np.abs(same.T_base_tcp - alone.T_base_tcp).max() < 1e-9
    assert not same.feasible and same.terms["scene_collisions"] > 0
    best = next(c for c in with_wall if c.feasible)
    assert best.terms["scene_collisions"] == 0 and best.terms["scene_clearance"] > 0.0
    assert np.abs(best.T_base_tcp - alone.T_base_tcp).max() > 1e-3


def test_the_jaws_open_wider_only_as_far_as_a_neighbour_leaves_room():
    rng = np.random.default_rng(7)
    size = np.array([0.06, 0.04, 0.05])
    pts, nrm = _view(*_box(rng, size), 0.0, _origin())
    alone = _best(pts, nrm)
    checked = (alone.width_m + antipodal.PREGRASP_MARGIN_M) / 2
    widest = min(checked + max(jaw_boxes.OPENING_STEPS_M), jaw_boxes.MAX_WIDTH_M / 2)
    assert alone.opening_m == pytest.approx(widest, abs=1e-6)
    # A neighbour's wall on one finger's side, 25 mm beyond where that finger's outer face is at
    # the checked opening, as tall as the box: that finger's pad may move out by less than 25 mm.
    y_axis, centre = alone.T_base_tcp[:3, 1], alone.T_base_tcp[:3, 3]
    gap = 0.025
    offsets = rng.uniform(-0.02, 0.02, (300, 2))
    wall = (centre + (checked + jaw_boxes.FINGER_THICKNESS_M + gap) * y_axis
            + offsets[:, :1] * alone.T_base_tcp[:3, 0])
    wall[:, 2] = BELT_Z + rng.uniform(0.0, size[2], 300)
    near = plan_grasps(pts, nrm, np.random.default_rng(0), scene_points_base=wall, support_z_m=BELT_Z,
                       keep_infeasible=True)
    same = min(near, key=lambda c: np.abs(c.T_base_tcp - alone.T_base_tcp).max())
    assert np.abs(same.T_base_tcp - alone.T_base_tcp).max() < 1e-9 and same.feasible
    assert checked + 0.015 - 1e-9 <= same.opening_m < checked + gap
    assert all(c.opening_m >= min(c.width_m + antipodal.PREGRASP_MARGIN_M, jaw_boxes.MAX_WIDTH_M) / 2 - 1e-6
               for c in near)


def test_same_generator_state_gives_the_same_candidates():
    rng = np.random.default_rng(8)
    pts, nrm = _view(*_cylinder(rng, 0.03, 0.12), 0.2, _origin())
    a = plan_grasps(pts, nrm, np.random.default_rng(11), support_z_m=BELT_Z, keep_infeasible=True)
    b = plan_grasps(pts, nrm, np.random.default_rng(11), support_z_m=BELT_Z, keep_infeasible=True)
    assert len(a) == len(b) > 10
    for x, y in zip(a, b):
        assert np.array_equal(x.T_base_tcp, y.T_base_tcp) and x.score == y.score and x.terms == y.terms
    c = plan_grasps(pts, nrm, np.random.default_rng(12), support_z_m=BELT_Z, keep_infeasible=True)
    assert any(not np.array_equal(x.T_base_tcp, y.T_base_tcp) for x, y in zip(a, c))


def test_candidates_are_ranked_and_carry_their_terms():
    rng = np.random.default_rng(9)
    pts, nrm = _view(*_box(rng, (0.05, 0.05, 0.05)), 0.0, _origin())
    found = plan_grasps(pts, nrm, np.random.default_rng(0), support_z_m=BELT_Z)
    scores = [c.score for c in found]
    assert scores == sorted(scores, reverse=True)
    assert {c.family for c in found} <= {"antipodal", "top_down"} and "top_down" in {c.family for c in found}
    for c in found:
        parts = sum(antipodal.WEIGHTS[k] * c.terms[k] for k in antipodal.WEIGHTS)
        assert c.score == pytest.approx(parts, abs=1e-12)
        assert antipodal.MIN_WIDTH_M <= c.width_m <= jaw_boxes.MAX_WIDTH_M


def test_a_tighter_tilt_limit_is_respected():
    rng = np.random.default_rng(10)
    pts, nrm = _view(*_cylinder(rng, 0.03, 0.12), 0.0, _origin())
    for c in plan_grasps(pts, nrm, np.random.default_rng(0), support_z_m=BELT_Z, max_tilt_deg=10.0):
        assert c.tilt_deg <= 10.0 + 1e-6


def _cloud():
    rng = np.random.default_rng(0)
    return _view(*_box(rng, (0.05, 0.04, 0.05), 20_000), 0.0, _origin())


@pytest.mark.parametrize("change, message", [
    ({"points_base": np.zeros((5, 3))}, "points_base: expected at least 10 points, got 5"),
    ({"points_base": np.zeros((20, 2))}, r"points_base: expected shape \(N, 3\), got \(20, 2\)"),
    ({"normals_base": "short"}, r"normals_base: expected shape \(\d+, 3\) \(one per point\)"),
    ({"normals_base": "scaled"}, "normals_base: expected unit vectors, got a norm of 2"),
    ({"points_base": "nan"}, "points_base: expected finite values, got 1 rows"),
    ({"scene_points_base": np.zeros((4, 4))}, r"scene_points_base: expected shape \(N, 3\), got \(4, 4\)"),
    ({"friction_coef": 0.0}, r"friction_coef: got 0.0; expected a number > 0"),
    ({"max_width_m": 0.2}, r"max_width_m: got 0.2; expected in \(0, 0.12\]"),
    ({"min_width_m": 0.2}, r"min_width_m: got 0.2; expected 0 <= min_width_m < max_width_m"),
    ({"max_tilt_deg": 95.0}, r"max_tilt_deg: got 95.0; expected in \[0, 90\)"),
    ({"support_z_m": float("nan")}, "support_z_m: got nan; expected a finite height"),
    ({"rng": 3}, "rng: got int; expected a numpy.random.Generator"),
    ({"seeds": 0}, "seeds: got 0; expected an integer >= 1"),
    ({"max_candidates": 2.5}, "max_candidates: got 2.5; expected an integer >= 1"),
])
def test_bad_inputs_are_refused_with_the_argument_named(change, message):
    pts, nrm = _cloud()
    kw = {"points_base": pts, "normals_base": nrm, "rng": np.random.default_rng(0), "support_z_m": BELT_Z}
    kw.update(change)
    if isinstance(kw["normals_base"], str):
        kw["normals_base"] = nrm[:-1] if kw["normals_base"] == "short" else 2 * nrm
    if isinstance(kw["points_base"], str):
        bad = pts.copy()
        bad[3, 1] = np.nan
        kw["points_base"] = bad
    with pytest.raises(ValueError, match=message):
        plan_grasps(**kw)


# -- the same shapes with normals estimated by Open3D (pipelines/grasp_planner.py) ----------------

def _planned(points, **kw):
    from pipelines.grasp_planner import plan_grasp

    plan = plan_grasp(points, _origin() + EYE_OFFSET, np.random.default_rng(0), support_z_m=BELT_Z, **kw)
    assert plan.candidate is not None, plan.reason
    _check_frame(plan.candidate)
    return plan


def test_estimated_normals_face_the_camera_and_match_the_exact_ones():
    from pipelines.grasp_planner import estimate_normals

    rng = np.random.default_rng(20)
    pts, nrm = _view(*_box(rng, (0.07, 0.045, 0.05)), 0.4, _origin())
    eye = _origin() + EYE_OFFSET
    got_pts, got = estimate_normals(pts, eye, voxel_m=None)
    assert np.allclose(np.linalg.norm(got, axis=1), 1.0)
    assert np.all(np.einsum("nk,nk->n", got, eye - got_pts) > 0)
    # Away from the edges (where a plane fit over 15 mm blends two faces) they are the faces' normals.
    agree = np.einsum("nk,nk->n", got, nrm) > np.cos(np.radians(10.0))
    assert agree.mean() > 0.6


@pytest.mark.parametrize("yaw", [0.0, 0.4])
def test_box_with_estimated_normals(yaw):
    rng = np.random.default_rng(21)
    size = np.array([0.07, 0.045, 0.05])
    pts, _ = _view(*_box(rng, size), yaw, _origin())
    best = _planned(pts).candidate
    along = np.abs(_rot_z(yaw).T @ best.T_base_tcp[:3, 1])
    axis = int(np.argmax(along))
    assert axis in (0, 1) and along[axis] >= AXIS_TOL
    assert best.width_m == pytest.approx(size[axis], abs=WIDTH_TOL_M)


def test_cylinder_with_estimated_normals():
    rng = np.random.default_rng(22)
    radius, yaw = 0.03, 0.5
    pts, _ = _view(*_cylinder(rng, radius, 0.14), yaw, _origin())
    best = _planned(pts).candidate
    assert abs(best.T_base_tcp[:3, 1] @ _rot_z(yaw)[:, 0]) <= np.sin(np.radians(10.0))
    assert 2 * radius - 0.008 <= best.width_m <= 2 * radius + WIDTH_TOL_M


@pytest.mark.parametrize("yaw", [0.0, 1.0, 2.5])
def test_mug_with_estimated_normals(yaw):
    rng = np.random.default_rng(23)
    body, body_n, handle, handle_n = _mug(rng)
    pts, _ = _view(np.vstack([body, handle]), np.vstack([body_n, handle_n]), yaw, _origin())
    best = _planned(pts).candidate
    handle_base = handle @ _rot_z(yaw).T + _origin()
    fingers, between = _in_jaws(best, handle_base)
    assert not fingers.any()
    assert not (between & _off_body(handle_base)).any()
    _assert_on_the_wall(best)


def test_plate_with_estimated_normals():
    rng = np.random.default_rng(24)
    size, yaw = np.array([0.16, 0.08, 0.01]), 0.7
    pts, _ = _view(*_box(rng, size, 80_000), yaw, _origin())
    best = _planned(pts).candidate
    assert abs(_rot_z(yaw)[:, 1] @ best.T_base_tcp[:3, 1]) >= AXIS_TOL
    assert best.width_m == pytest.approx(size[1], abs=WIDTH_TOL_M)


def test_the_reachable_filter_picks_the_best_reachable_candidate():
    from pipelines.grasp_planner import plan_grasp

    rng = np.random.default_rng(25)
    pts, _ = _view(*_box(rng, (0.06, 0.04, 0.05)), 0.0, _origin())
    eye = _origin() + EYE_OFFSET
    first = _planned(pts)
    assert first.tried == 1 and first.feasible > 2
    seen = []

    def not_the_first(T):
        seen.append(T)
        return len(seen) > 1

    second = plan_grasp(pts, eye, np.random.default_rng(0), reachable=not_the_first, support_z_m=BELT_Z)
    assert second.tried == 2 and np.array_equal(seen[0], first.candidate.T_base_tcp)
    assert second.candidate.score <= first.candidate.score
    none = plan_grasp(pts, eye, np.random.default_rng(0), reachable=lambda T: False, support_z_m=BELT_Z)
    assert none.candidate is None and none.tried == none.feasible
    assert none.reason == f"none of the {none.feasible} feasible grasps is reachable"


def test_planner_refuses_a_bad_camera_position():
    from pipelines.grasp_planner import plan_grasp

    pts, _ = _cloud()
    with pytest.raises(ValueError, match="camera_position_base: expected 3 finite numbers"):
        plan_grasp(pts, [1.0, 2.0], np.random.default_rng(0))


@settings(max_examples=12, deadline=None)
@given(sx=st.floats(0.02, 0.15), sy=st.floats(0.02, 0.15), sz=st.floats(0.005, 0.1), yaw=st.floats(-np.pi, np.pi),
       tilt=st.floats(0.0, 60.0), seed=st.integers(0, 2**16))
def test_every_feasible_candidate_keeps_the_limits(sx, sy, sz, yaw, tilt, seed):
    rng = np.random.default_rng(seed)
    pts, nrm = _view(*_box(rng, (sx, sy, sz), 20_000), yaw, _origin())
    if len(pts) < 10:
        return
    for c in plan_grasps(pts, nrm, rng, support_z_m=BELT_Z, max_tilt_deg=tilt):
        R = c.T_base_tcp[:3, :3]
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) == pytest.approx(1.0, abs=1e-9)
        assert c.tilt_deg <= tilt + 1e-6
        assert antipodal.MIN_WIDTH_M <= c.width_m <= jaw_boxes.MAX_WIDTH_M
        assert c.terms["fingertip_height_m"] >= jaw_boxes.MIN_SUPPORT_CLEARANCE_M - 1e-9
        assert c.terms["object_collisions"] <= jaw_boxes.OBJECT_COLLISION_POINTS
        assert np.isfinite(c.score) and 0.0 <= c.score <= 1.0


def test_no_feasible_grasp_comes_with_the_reasons():
    from pipelines.grasp_planner import plan_grasp

    rng = np.random.default_rng(26)
    pts, _ = _view(*_box(rng, (0.06, 0.04, 0.05)), 0.0, _origin())
    around = _origin() + np.column_stack([rng.uniform(-0.15, 0.15, 4000), rng.uniform(-0.15, 0.15, 4000),
                                          rng.uniform(0.0, 0.2, 4000)])
    wall = around[np.abs(around[:, :2] - _origin()[:2]).max(axis=1) > 0.04]  # a cage just clear of the box
    plan = plan_grasp(pts, _origin() + EYE_OFFSET, np.random.default_rng(0), scene_points_base=wall,
                      support_z_m=BELT_Z)
    assert plan.candidate is None and plan.feasible == 0
    assert plan.reason.startswith("no feasible grasp among ") and "collide with the scene" in plan.reason


def test_no_grasp_reaches_deeper_than_the_wrist_allows():
    # A tall box: a grasp low on its sides would push the wrist (which reaches WRIST_REACH_M
    # behind the TCP, WRIST_RADIUS_M around the tool axis) into its top.
    rng = np.random.default_rng(21)
    pts, nrm = _view(*_box(rng, (0.05, 0.06, 0.12)), 0.3, _origin())
    found = plan_grasps(pts, nrm, np.random.default_rng(0), support_z_m=BELT_Z)
    assert found
    limit = jaw_boxes.WRIST_REACH_M + jaw_boxes.PAD_MARGIN_M
    for c in found:
        local = (pts - c.T_base_tcp[:3, 3]) @ c.T_base_tcp[:3, :3]  # points in the TCP frame (z: approach)
        near_axis = np.abs(local[:, :2]).max(axis=1) <= jaw_boxes.WRIST_RADIUS_M
        behind = near_axis & (local[:, 2] < -limit)
        assert behind.sum() <= jaw_boxes.OBJECT_COLLISION_POINTS, (c.family, c.tilt_deg)
