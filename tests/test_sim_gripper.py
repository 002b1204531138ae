"""Arm and gripper: axis speed limits, straight Cartesian lines, and a 1 kg box held through a
full-speed transfer."""

import numpy as np
import pytest

from app.sim import BeltConfig, CellConfig, World
from app.sim.arm import top_down_pose
from app.sim.gripper import FINGERTIP_BEYOND_TCP_M

SPEED_LIMIT_SLACK = 1.05  # measured joint speed may overshoot the planned profile this much
LINE_DEVIATION_M = 2e-3  # TCP distance from the commanded straight line during a linear move
SLIP_M = 5e-3  # box motion relative to the TCP during the full-speed transfer
BOX_SIZE_M = (0.06, 0.06, 0.06)
BOX_MASS_KG = 1.0
FINGERTIP_CLEARANCE_M = 0.015  # the fingertips stop this far above the belt


def tcp_down(point) -> np.ndarray:
    return top_down_pose(point)


@pytest.fixture(scope="module")
def world():
    with World(CellConfig(belt=BeltConfig(speed_mps=0.0)), rng=np.random.default_rng(7)) as w:
        yield w


def test_joint_moves_respect_the_axis_speed_limits(world):
    arm = world.arm
    q_goal = np.array(world.config.arm.home_q) + np.radians([120.0, 20.0, -25.0, 90.0, 60.0, -150.0])
    peak = np.zeros(6)
    path_steps = []

    def watch():
        world.step()
        peak[:] = np.maximum(peak, np.abs(arm.qd()))
        path_steps.append(1)

    arm._step = watch
    try:
        result = arm.move_joints(q_goal)
    finally:
        arm._step = world.step
    assert result.ok, result.reason
    assert np.all(peak <= SPEED_LIMIT_SLACK * arm.velocity_limits)
    assert np.max(peak / arm.velocity_limits) > 0.9  # the slowest axis' limit is actually used
    assert np.max(np.abs(arm.q() - q_goal)) < world.config.arm.settle_tolerance_rad
    assert arm.move_joints(world.config.arm.home_q).ok
    with pytest.raises(ValueError, match=r"q_goal\[3\] \(joint4\): got 3.5000 rad; expected within"):
        arm.move_joints([0.0, 0.0, 0.0, 3.5, 0.0, 0.0])


def test_linear_move_keeps_the_tcp_on_the_line(world):
    arm = world.arm
    start = tcp_down(world.conveyor.pick_point + [0.0, -0.2, 0.4])
    goal = tcp_down(world.conveyor.pick_point + [0.0, 0.2, 0.1])
    assert arm.move_to_pose(start).ok
    deviation = []
    a, b = start[:3, 3], goal[:3, 3]

    def watch():
        world.step()
        p = arm.tcp_pose()[:3, 3]
        s = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
        deviation.append(np.linalg.norm(p - (a + s * (b - a))))

    arm._step = watch
    try:
        result = arm.move_linear(goal, speed_mps=0.5)
    finally:
        arm._step = world.step
    assert result.ok, result.reason
    assert result.position_error_m < 1e-4 and result.angle_error_rad < 1e-4
    assert max(deviation) < LINE_DEVIATION_M


def _box_under_the_gripper(world):
    """A 1 kg box settled at the pick point, the open gripper 0.3 m above its grasp height."""
    belt_top = world.conveyor.pick_point
    box = world.spawn("box", belt_top[:2], size=BOX_SIZE_M, mass_kg=BOX_MASS_KG, rgb=(0.9, 0.2, 0.2))
    world.step(60)
    centre = world.object_pose(box.body)[:3, 3]
    grasp_height = belt_top[2] + FINGERTIP_CLEARANCE_M + FINGERTIP_BEYOND_TCP_M
    assert world.arm.move_to_pose(tcp_down([*centre[:2], grasp_height + 0.3])).ok
    return box, centre, grasp_height


def test_gripper_holds_a_1kg_box_through_a_fast_transfer(world):
    arm, gripper = world.arm, world.gripper
    box, centre, grasp_height = _box_under_the_gripper(world)
    assert gripper.open().opening_m == pytest.approx(gripper.travel_m, abs=1e-3)
    assert arm.move_linear(tcp_down([*centre[:2], grasp_height])).ok
    closed = gripper.close()
    assert closed.holding == box.body
    assert closed.opening_m == pytest.approx(BOX_SIZE_M[1] / 2, abs=2e-3)
    assert min(gripper.finger_contacts(box.body)) > 0.5 * world.config.gripper.force_n
    assert arm.move_linear(tcp_down([*centre[:2], grasp_height + 0.35]), speed_mps=0.5).ok
    T_tcp_box = np.linalg.inv(arm.tcp_pose()) @ world.object_pose(box.body)

    drop = world.bins["box"].drop_point
    q_drop = arm.solver.solve(tcp_down(drop), arm.target).q
    transfer = arm.move_joints(q_drop, speed_fraction=1.0)  # every axis up to its datasheet speed
    assert transfer.ok, transfer.reason
    assert gripper.holding(box.body)
    T_after = np.linalg.inv(arm.tcp_pose()) @ world.object_pose(box.body)
    assert np.linalg.norm(T_after[:3, 3] - T_tcp_box[:3, 3]) < SLIP_M
    assert world.object_pose(box.body)[2, 3] > world.bins["box"].rim_height_m  # still up in the air

    released = gripper.open()
    assert released.holding is None
    world.step(240)
    assert world.bins["box"].contains(world.object_pose(box.body)[:3, 3])
    world.remove(box.body)


def test_closing_on_nothing_holds_nothing(world):
    assert world.arm.move_joints(world.config.arm.home_q).ok
    result = world.gripper.close()
    assert result.holding is None and result.opening_m < 1e-3
    world.gripper.open()


def test_release_refreshes_the_pad_contacts_and_leaves_them_colliding(world):
    arm, gripper = world.arm, world.gripper
    box, centre, grasp_height = _box_under_the_gripper(world)
    gripper.open()
    assert arm.move_linear(tcp_down([*centre[:2], grasp_height])).ok
    assert gripper.close().holding == box.body
    released = gripper.open()  # on the belt: the box stays where it is
    assert released.holding is None and released.opening_m == pytest.approx(gripper.travel_m, abs=1e-3)
    assert gripper.close().holding == box.body  # the pads collide with it again
    gripper.open()
    world.remove(box.body)


def test_a_release_returns_once_the_fingers_are_clear_and_they_open_on(world):
    gripper = world.gripper
    assert world.arm.move_joints(world.config.arm.home_q).ok
    box, centre, grasp_height = _box_under_the_gripper(world)
    gripper.open()
    assert world.arm.move_linear(tcp_down([*centre[:2], grasp_height])).ok
    held = gripper.close().opening_m
    released = gripper.open(clear_m=0.005)
    assert not released.settled and released.steps < 20
    assert released.opening_m == pytest.approx(held + 0.005, abs=2e-3)
    world.step(120)
    assert gripper.opening() == pytest.approx(gripper.travel_m, abs=1e-3)
    world.remove(box.body)
