"""The cell with pybullet_data's KUKA LBR iiwa (7 axes) and the IRB 4600's gripper: it builds, the
numpy chain is PyBullet's kinematics, the arm and gripper move, configuration errors are clear."""

import numpy as np
import pytest

from app.kinematics.mounted_urdf import kuka_iiwa_urdf
from app.sim import ArmConfig, BeltConfig, BinLayout, CameraConfig, CellConfig, RobotConfig, World
from app.sim.arm import top_down_pose
from app.sim.config import robot_profile
from app.sim.gripper import FINGERTIP_BEYOND_TCP_M

SMALL_CAMERA = CameraConfig(width_px=160, height_px=120, renderer="tiny")
IIWA = RobotConfig("kuka_iiwa")
# The layout of scenarios/iiwa-7dof.toml: the belt (top 0.7 m) 0.6 m in front of joint 1, bins behind the arm.
IIWA_CELL = CellConfig(robot=IIWA, camera=SMALL_CAMERA,
                       belt=BeltConfig(centre_xy_m=(0.6, 0.0), top_height_m=0.7, speed_mps=0.0),
                       bins=BinLayout(radius_m=0.65, angles_deg=(110.0, -110.0), size_m=(0.5, 0.5, 0.55)),
                       classes=("box", "cylinder"))


@pytest.fixture(scope="module")
def world():
    with World(IIWA_CELL, rng=np.random.default_rng(3)) as w:
        yield w


def test_the_iiwa_cell_builds_with_seven_axes_the_gripper_and_a_flange(world):
    assert world.chain.dof == 7 and world.arm.dof == 7
    assert world.chain.joint_names == tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 8))
    assert world.chain.tip_link == "tcp" and world.tool_chain.tip_link == "tool0"
    assert np.allclose(world.arm.q(), robot_profile("kuka_iiwa").home_q, atol=1e-9)
    assert world.gripper.travel_m == pytest.approx(0.06)
    # Joint moves use the data-sheet speeds (the source URDF says 10 rad/s for every axis).
    assert np.allclose(np.degrees(world.chain.velocity), [85, 85, 100, 75, 130, 135, 135])
    # Home: TCP above the belt's near side, pointing down.
    T = world.arm.tcp_pose()
    assert T[2, 2] == pytest.approx(-1.0, abs=1e-3)
    assert T[2, 3] > world.conveyor.pick_point[2] + 0.25
    assert abs(T[0, 3] - (0.6 - 0.25)) < 0.05
    # The bins are centred on the iiwa's joint 1, at the origin.
    for b, angle in zip(world.bins.values(), (110.0, -110.0)):
        assert np.allclose(b.centre_xy_m, 0.65 * np.array([np.cos(np.radians(angle)), np.sin(np.radians(angle))]))


def test_chain_forward_kinematics_is_pybullets_tcp_and_tool_pose(world):
    rng = np.random.default_rng(0)
    lo, hi = world.chain.sampling_limits()
    tcp, flange = world.arm.tcp_link, world.sim.link_index(world.robot, "tool0")
    saved = world.arm.q()
    try:
        for q in rng.uniform(lo, hi, size=(20, 7)):
            world.sim.set_joint_positions(world.robot, world.arm.joints, q)
            assert np.max(np.abs(world.chain.forward(q) - world.sim.link_pose(world.robot, tcp))) < 1e-6
            assert np.max(np.abs(world.tool_chain.forward(q) - world.sim.link_pose(world.robot, flange))) < 1e-6
    finally:
        world.sim.set_joint_positions(world.robot, world.arm.joints, saved)
        world.arm.command(world.arm.target, np.zeros(7))


def test_the_gripper_opens_and_closes(world):
    closed = world.gripper.close()
    assert closed.opening_m < 1e-3 and closed.holding is None
    opened = world.gripper.open()
    assert opened.opening_m == pytest.approx(0.06, abs=1e-3)


def test_the_iiwa_picks_a_box_off_the_belt(world):
    arm, gripper = world.arm, world.gripper
    assert arm.move_joints(world.config.arm.home_q).ok
    box = world.spawn("box", world.conveyor.pick_point[:2], size=(0.05, 0.05, 0.05), mass_kg=0.3)
    world.step(60)
    top = world.object_pose(box.body)[2, 3] + 0.025
    grasp = top_down_pose([*world.object_pose(box.body)[:2, 3], max(top - 0.01, world.conveyor.pick_point[2]
                                                                    + FINGERTIP_BEYOND_TCP_M + 0.012)], np.pi)
    above = grasp.copy()
    above[2, 3] += 0.15
    gripper.open()
    assert arm.move_to_pose(above).ok
    assert arm.move_linear(grasp, speed_mps=0.3).ok
    assert gripper.close().holding == box.body
    assert arm.move_linear(above, speed_mps=0.3).ok
    assert gripper.holding(box.body)
    assert world.object_pose(box.body)[2, 3] > top + 0.1
    gripper.open()
    world.remove(box.body)


def test_seven_axis_moves_settle_at_the_goal(world):
    goal = np.array(world.config.arm.home_q) + np.radians([40.0, 10.0, -20.0, 15.0, 30.0, -20.0, 60.0])
    move = world.arm.move_joints(goal)
    assert move.ok and move.q.shape == (7,)
    assert np.max(np.abs(world.arm.q() - goal)) < 1e-4
    assert world.arm.move_joints(world.config.arm.home_q).ok


def test_the_composed_urdf_lives_in_a_temporary_directory():
    with World(IIWA_CELL) as w:
        path = w.urdf_path
        assert path.is_file() and "graspdemo_robot_" in str(path.parent)
    assert not path.exists()
    text = kuka_iiwa_urdf()
    assert 'name="flange"' in text and 'name="finger_left_joint"' in text and 'name="tcp"' in text


@pytest.mark.parametrize(("build", "message"), [
    (lambda: RobotConfig("ur5"), r"RobotConfig\.model: got 'ur5'; expected one of irb4600, kuka_iiwa"),
    (lambda: CellConfig(robot=RobotConfig("franka_panda")), r"RobotConfig\.model: got 'franka_panda'"),
    (lambda: CellConfig(robot=IIWA, arm=ArmConfig(home_q=(0.0,) * 6)),
     r"CellConfig\.arm\.home_q: got \(0\.0, .*\); expected 7 joint angles \[rad\], one per axis of kuka_iiwa"),
    (lambda: CellConfig(arm=ArmConfig(home_q=(0.0,) * 7)), r"expected 6 joint angles \[rad\], one per axis of irb4600"),
    (lambda: ArmConfig(home_q=(0.0, float("nan"))), r"ArmConfig\.home_q: got \(0\.0, nan\); expected finite joint"),
])
def test_robot_errors_name_the_field_the_value_and_the_choices(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def test_the_default_cell_is_still_the_irb4600():
    cell = CellConfig()
    assert cell.robot.model == "irb4600"
    assert cell.arm.home_q == (-1.0077, 0.0428, -1.5394, -2.9577, 0.1764, 0.891)
