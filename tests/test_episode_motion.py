"""The episode's motion planning on the IRB 4600 cell: grasps for any jaw yaw stay on the home
branch, and the carry keeps the held object lifted while it is over the belt."""

import numpy as np
import pytest

from app.grasp import GraspPose
from app.sim.arm import top_down_pose
from app.sim.world import World
from pipelines.cell_interface import CellInterface
from pipelines.metrics import PickRecord
from pipelines.pick_planner import CARRY_BELT_MARGIN_M, PickPlanner
from pipelines.scenario import load_scenario


@pytest.fixture(scope="module")
def cell():
    scenario = load_scenario("default")
    with World(scenario.cell, rng=np.random.default_rng(0)) as world:
        yield PickPlanner(CellInterface(world, None, np.eye(4), None), scenario.grasp), world


def box_grasp(world, yaw_rad: float, width=0.05, length=0.06, height=0.06) -> GraspPose:
    pick = world.conveyor.pick_point
    top = float(pick[2]) + height
    T = top_down_pose([pick[0], pick[1], top - 0.012], yaw_rad)
    return GraspPose(T, np.array([pick[0], pick[1], top - height / 2]), top, width, length, 500)


def record() -> PickRecord:
    return PickRecord(index=0, body=0, true_class="box")


@pytest.mark.parametrize("yaw_deg", range(-180, 180, 30))
def test_a_box_at_any_yaw_is_grasped_across_its_short_side_on_the_home_branch(cell, yaw_deg):
    planner, world = cell
    grasp = box_grasp(world, np.radians(yaw_deg))
    T, T_above, q_above = planner.plan_grasp(grasp.T_base_tcp, grasp, record())
    assert T is not None
    jaw = T[:3, 1]  # the jaws close along tcp y: across the 50 mm side, not the 60 mm one
    assert abs(float(jaw @ grasp.T_base_tcp[:3, 1])) == pytest.approx(1.0, abs=1e-9)
    # The jaw turns with axis 6 (the gripper hangs on it): axes 4 and 5 stay near home's (a wrist
    # flip, the failure this guards against, moves them by 2-5 rad).
    home = np.array(world.config.arm.home_q)
    assert np.max(np.abs(q_above - home)[3:5]) < 1.0
    np.testing.assert_allclose(world.chain.forward(q_above)[:3, 3], T_above[:3, 3], atol=1e-6)


def test_a_long_object_keeps_its_jaws_across_the_narrow_side(cell):
    planner, world = cell
    grasp = box_grasp(world, 0.3, width=0.04, length=0.11)  # 0.11 + margin does not fit 0.12 open jaws
    T, _, _ = planner.plan_grasp(grasp.T_base_tcp, grasp, record())
    assert T is not None
    jaw = T[:3, 1]  # the jaws close along tcp y
    assert abs(float(jaw @ grasp.T_base_tcp[:3, 1])) == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("bin_index", [0, 1])
def test_the_carry_keeps_the_object_lifted_over_the_belt(cell, bin_index):
    planner, world = cell
    lifted, T_lift, q_drop = _lifted_over_the_belt(cell, bin_index)
    drop = list(world.bins.values())[bin_index].drop_point
    np.testing.assert_allclose(world.chain.forward(q_drop)[:3, 3], drop, atol=1e-6)
    path = planner.carry_path(lifted.q, q_drop)
    np.testing.assert_allclose(path.positions[-1], q_drop, atol=1e-12)
    for q in path.positions[::4]:
        p = world.chain.forward(q)[:3, 3]
        if world.conveyor.over(p, CARRY_BELT_MARGIN_M):
            assert p[2] >= T_lift[2, 3] - 0.01
    # Only axis 1 sets the pace: no axis beyond its speed limit.
    assert np.all(np.abs(path.velocities) <= world.arm.velocity_limits * (1 + 1e-9))


def _lifted(T):
    T = T.copy()
    T[2, 3] += 0.15
    return T


def _lifted_over_the_belt(cell, bin_index):
    """(IK result, T_lift, q_drop): a box grasped, the arm put at its lift, the drop over bin ``bin_index``."""
    planner, world = cell
    grasp = box_grasp(world, 0.2)
    T, _, q_above = planner.plan_grasp(grasp.T_base_tcp, grasp, record())
    lifted = world.arm.solver.solve(T_lift := _lifted(T), q_above)
    assert lifted.success
    world.arm.reset(lifted.q)
    q_drop, reason = planner.carry_goal(list(world.bins.values())[bin_index].drop_point)
    assert q_drop is not None, reason
    return lifted, T_lift, q_drop


@pytest.mark.parametrize("bin_index", [0, 1])
def test_the_jerk_limited_carry_stays_within_speed_and_acceleration_and_keeps_the_object_lifted(cell, bin_index):
    from app.sim.online_trajectory import axis_limits
    from pipelines.carry_motion import CARRY_DIP_M, CarryMotion

    planner, world = cell
    lifted, T_lift, q_drop = _lifted_over_the_belt(cell, bin_index)
    c = world.arm.config
    limits = axis_limits(world.arm.velocity_limits, c.acceleration_time_s, c.jerk_time_s, c.speed_fraction)
    path = CarryMotion(planner.cell, limits).carry(lifted.q, np.zeros_like(lifted.q), q_drop)
    assert path is not None
    np.testing.assert_allclose(path.positions[-1], q_drop, atol=1e-6)
    assert np.all(np.abs(path.velocities) <= limits[0] * (1 + 1e-6))
    dt = world.config.time_step_s
    acceleration = np.diff(path.velocities, axis=0) / dt
    assert np.all(np.abs(acceleration) <= limits[1] * 1.01)  # within the acceleration limits, to sampling
    for q in path.positions[::4]:
        p = world.chain.forward(q)[:3, 3]
        if world.conveyor.over(p, CARRY_BELT_MARGIN_M):
            assert p[2] >= T_lift[2, 3] - CARRY_DIP_M - 1e-9
    # The quintic carry path reaches the same drop with a speed bound alone: its accelerations are larger.
    quintic = planner.carry_path(lifted.q, q_drop)
    assert np.max(np.abs(np.diff(quintic.velocities, axis=0) / dt)) > np.max(np.abs(acceleration))


def test_a_move_that_sweeps_the_forearm_into_the_belt_is_found_and_the_reshaped_one_is_clear(cell):
    """From a low, far drop to an intercept above the belt, the straight joint-space move swings
    the forearm into the belt's frame (an arm was pinned there for the rest of an episode); the
    check finds it, the move through the target's arm shape clears it, and the arm is left as
    it was."""
    from app.sim.online_trajectory import axis_limits, state_to_state
    from app.sim.trajectory import JointPath
    from pipelines.carry_motion import CarryMotion

    planner, world = cell
    c = world.arm.config
    limits = axis_limits(world.arm.velocity_limits, c.acceleration_time_s, c.jerk_time_s, c.speed_fraction)
    motion = CarryMotion(planner.cell, limits)
    q_drop = np.array([-1.83, 1.5, 0.66, 1.02, 1.16, -3.03])  # low over a bin behind the arm
    q_above = np.array([0.3, 0.62, -0.98, 2.47, 0.14, -0.54])  # above the belt at the pick zone
    q_pinned = np.array([-1.21, 1.33, -0.67, 1.77, 0.96, -0.01])  # where that arm was held by the belt
    assert world.arm_clearance(q_drop) > 0.03 and world.arm_clearance(q_above) > 0.03
    assert world.arm_clearance(q_pinned) < 0.0
    world.arm.reset(q_drop)
    dt = world.config.time_step_s
    direct = state_to_state(q_drop, np.zeros(6), q_above, np.zeros(6), limits, dt)
    assert motion.collides(direct)
    q_via, qd_via = motion.reshaped(q_drop, q_above)
    first = state_to_state(q_drop, np.zeros(6), q_via, qd_via, limits, dt)
    second = state_to_state(q_via, qd_via, q_above, np.zeros(6), limits, dt)
    around = JointPath(np.vstack([first.positions, second.positions]),
                       np.vstack([first.velocities, second.velocities]), dt)
    assert not motion.collides(around)
    np.testing.assert_array_equal(world.arm.q(), q_drop)  # the checks moved the arm only to look
    assert world.first_collision(np.vstack([q_drop, q_above, q_pinned, q_drop]), 0.01) == 2
    np.testing.assert_array_equal(world.arm.q(), q_drop)


def test_a_carry_whose_elbow_would_graze_the_belt_turns_further_off_it_first(cell):
    """A lift at the pick zone to a bin behind the arm: turned just off the belt, the reach down
    for the bin brings the elbow over the belt's edge; the carry turns further first and stays
    clear, still ending at rest at the drop."""
    from app.sim.online_trajectory import axis_limits
    from pipelines.carry_motion import CARRY_BELT_MARGIN_M, CarryMotion

    planner, world = cell
    c = world.arm.config
    limits = axis_limits(world.arm.velocity_limits, c.acceleration_time_s, c.jerk_time_s, c.speed_fraction)
    motion = CarryMotion(planner.cell, limits)
    q_lift = np.array([0.3, 0.68, -0.92, 2.2, 0.92, -0.42])
    q_drop = np.array([-1.9, 1.22, -0.68, 2.42, 1.3, -0.96])
    assert world.conveyor.over(world.chain.forward(q_lift)[:3, 3])
    near = motion._carry(q_lift, np.zeros(6), motion.off_belt(q_lift, q_drop[0] - q_lift[0], CARRY_BELT_MARGIN_M),
                         q_drop)
    assert near is not None and motion.collides(near)
    path = motion.carry(q_lift, np.zeros(6), q_drop)
    assert path is not None and not motion.collides(path)
    np.testing.assert_allclose(path.positions[-1], q_drop, atol=1e-6)
