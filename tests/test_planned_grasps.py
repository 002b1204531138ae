"""Grasps planned on the cloud, executed: approach along the grasp's own axis, relative poses kept
by the tracks, the belt-synchronous path drawn back along the approach."""

from collections import namedtuple

import numpy as np
import pytest

from app.grasp import GraspPose
from app.spatial import rot_x
from pipelines.belt_sync import BeltClock, BeltSync
from pipelines.pick_planner import PickPlanner
from pipelines.tracks import TrackBook


def tilted(deg: float, position=(1.0, 0.2, 0.85)) -> np.ndarray:
    """A grasp pose whose approach (TCP z) is ``deg`` from straight down."""
    T = np.eye(4)
    T[:3, :3] = rot_x(np.pi) @ rot_x(np.radians(deg))
    T[:3, 3] = position
    return T


@pytest.mark.parametrize("deg", [0.0, 20.0, 45.0])
def test_the_approach_pose_lies_on_the_grasp_axis_at_the_asked_height(deg):
    Tg = tilted(deg)
    Ta = PickPlanner.above(Tg, 1.0)
    assert Ta[2, 3] == pytest.approx(1.0)
    offset = Ta[:3, 3] - Tg[:3, 3]
    assert np.allclose(np.cross(offset, Tg[:3, 2]), 0.0, atol=1e-12)  # along the approach axis
    assert offset @ Tg[:3, 2] < 0  # behind the grasp, not beyond it
    assert np.allclose(Ta[:3, :3], Tg[:3, :3])


@pytest.mark.parametrize("deg", [0.0, 30.0])
def test_the_belt_synchronous_pose_is_drawn_back_along_the_approach(deg):
    sync = BeltSync(chain=None, solver=None, direction=[0.0, 1.0, 0.0], dt_s=1 / 240, limits=None)
    clock = BeltClock(time_s=0.0, travel_m=0.0, speed_mps=0.2)
    T_belt = tilted(deg)
    at = sync.pose_at(T_belt, clock, 1.0)
    up = sync.pose_at(T_belt, clock, 1.0, height_m=0.1)
    assert at[1, 3] == pytest.approx(T_belt[1, 3] + 0.2)  # one second of belt travel
    assert up[2, 3] - at[2, 3] == pytest.approx(0.1)
    assert np.allclose(np.cross(up[:3, 3] - at[:3, 3], T_belt[:3, 2]), 0.0, atol=1e-12)
    if deg == 0.0:  # a top-down grasp goes straight up
        assert np.allclose(up[:2, 3], at[:2, 3])


def test_tracks_keep_the_latest_planned_grasps_relative_to_the_top_down_pose():
    Seen = namedtuple("Seen", "grasp class_name score planned")
    T = np.eye(4)
    T[:3, 3] = [1.0, 0.2, 0.85]
    grasp = GraspPose(T, T[:3, 3], 0.88, 0.05, 0.07, 100)
    book = TrackBook([0.0, 1.0, 0.0])
    rel = np.linalg.inv(T) @ tilted(20.0, (1.02, 0.2, 0.84))
    book.update([Seen(grasp, "other", 0.9, ((rel, 0.04, "antipodal", 0.03),))], travel_m=0.0)
    track = book.tracks[0]
    # Where the belt has carried the object 0.3 m, the planned pose moved with it.
    T_now = track.T_base_tcp(0.3) @ track.planned[0][0]
    assert np.allclose(T_now[:3, 3], [1.02, 0.5, 0.84]) and np.allclose(T_now[:3, :3], tilted(20.0)[:3, :3])


def test_a_follow_path_solved_in_one_batch_is_the_one_solved_sample_by_sample():
    """The batched solve of a follow path (the descend of a tilted grasp on the moving belt) gives
    the samples the solver finds one by one, each seeded by the last: the same branch, to 1e-8 rad."""
    from app.ik import ProductionSolver
    from app.kinematics import load_robot

    chain = load_robot("irb4600")
    sync = BeltSync(chain, ProductionSolver(chain, tolerance=1e-10), [0.0, 1.0, 0.0], 1 / 240, limits=None)
    clock = BeltClock(time_s=0.0, travel_m=0.0, speed_mps=0.2)
    T_belt = tilted(20.0, (1.0, -0.2, 0.85))
    seed = sync.solver.solve(sync.pose_at(T_belt, clock, 1 / 240, 0.1), np.radians([0, 20, 10, 0, 50, 0])).q
    heights = np.linspace(0.1, 0.0, 56)
    poses = np.array([sync.pose_at(T_belt, clock, (k + 1) / 240, heights[min(k, 55)]) for k in range(57)])
    batch, in_turn = sync._solve_all(poses, seed), sync._solve_in_turn(poses, seed)
    assert batch is not None and in_turn is not None
    np.testing.assert_allclose(batch, in_turn, atol=1e-8)
    path = sync.follow(T_belt, clock, 0.0, heights, seed)
    np.testing.assert_allclose(path.positions, batch[:56], atol=1e-12)


@pytest.mark.parametrize("planned, usual, expected", [
    (float("nan"), 0.05, 0.05),  # the top-down grasp: the controller's own opening
    (0.03, 0.05, 0.03),  # the planned grasp's neighbours leave 3 cm: no wider
    (0.06, 0.05, 0.05),  # room to spare: never wider than the usual opening
    (0.06 - 1e-9, 0.08, 0.06),  # the stroke (in float32) is the stroke
])
def test_the_jaws_go_in_at_the_narrower_of_the_usual_and_the_planned_opening(planned, usual, expected):
    from types import SimpleNamespace

    from pipelines.metrics import Attempt
    from pipelines.pick_controller import LineController

    controller = SimpleNamespace(cell=SimpleNamespace(gripper_travel_m=0.06))
    att = Attempt(index=0, track=0, class_name="other", score=1.0, jaw_opening_m=planned)
    assert LineController.approach_opening(controller, att, usual) == expected


@pytest.mark.parametrize("family, force_n, expected", [
    ("", 100.0, 100.0),  # the top-down grasp of a primitive: the scenario's force
    ("antipodal", 100.0, 150.0),  # planned on the cloud: firmer
    ("top_down", 180.0, 200.0),  # never beyond the fingers' effort limit
])
def test_a_grasp_planned_on_the_cloud_grips_harder(family, force_n, expected):
    from types import SimpleNamespace

    from pipelines.metrics import Attempt
    from pipelines.pick_controller import LineController

    controller = SimpleNamespace(scenario=SimpleNamespace(grasp=SimpleNamespace(force_n=force_n)))
    att = Attempt(index=0, track=0, class_name="other", score=1.0, grasp_family=family)
    assert LineController.grip_force(controller, att) == expected
