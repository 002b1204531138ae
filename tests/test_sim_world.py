"""World lifetime, isolation and determinism; configuration errors; the pure trajectory layer."""

import numpy as np
import pytest
from feeding import feed

from app.sim import BeltConfig, CameraConfig, CellConfig, SpawnSchedule, World
from app.sim.trajectory import joint_move, line_poses, waypoint_path

STEPS = 400
SMALL_CAMERA = CameraConfig(width_px=160, height_px=120, renderer="tiny")


def _episode(world: World) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A short seeded episode: a stream of objects, an arm move, a frame."""
    feed(world, SpawnSchedule(count=3, spacing_m=0.05), STEPS // 2)
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = world.conveyor.pick_point + [0.0, 0.0, 0.4]
    world.arm.move_to_pose(T)
    world.step(STEPS // 2)
    poses = np.array([world.object_pose(b) for b in sorted(world.objects)])
    return poses, world.arm.q(), world.camera.render(world.steps).depth_m


def test_same_seed_twice_gives_the_same_episode():
    runs = []
    for _ in range(2):
        with World(CellConfig(camera=SMALL_CAMERA), rng=np.random.default_rng(11)) as world:
            runs.append(_episode(world))
    for a, b in zip(*runs):
        assert np.array_equal(a, b)


def test_two_worlds_in_one_process_do_not_interfere():
    with World(CellConfig(camera=SMALL_CAMERA), rng=np.random.default_rng(11)) as alone:
        reference = _episode(alone)
    busy = CellConfig(camera=SMALL_CAMERA, belt=BeltConfig(speed_mps=0.5))
    with World(CellConfig(camera=SMALL_CAMERA), rng=np.random.default_rng(11)) as a, \
            World(busy, rng=np.random.default_rng(99)) as b:
        assert a.sim.id != b.sim.id
        feed(b, SpawnSchedule(count=5, spacing_m=0.1), 200)  # b runs ahead with other objects
        result = _episode(a)
        b.arm.move_joints(np.zeros(6))
        assert len(b.objects) == 5 and len(a.objects) == 3
    for x, y in zip(reference, result):
        assert np.array_equal(x, y)


def test_world_closes_cleanly():
    world = World(CellConfig(camera=SMALL_CAMERA), rng=np.random.default_rng(0))
    sim = world.sim
    assert sim.connected
    world.close()
    assert not sim.connected
    world.close()  # closing twice is harmless
    with World(CellConfig(camera=SMALL_CAMERA)) as again:  # and a new one opens afterwards
        assert again.sim.connected
    assert not again.sim.connected


def test_unknown_object_class_fails_before_building():
    with pytest.raises(ValueError, match="unknown name 'anvil'"):
        World(CellConfig(classes=("box", "anvil")))


@pytest.mark.parametrize(("build", "message"), [
    (lambda: BeltConfig(speed_mps=-0.1), r"BeltConfig.speed_mps: got -0.1; expected a number in \[0.0, 1.0\]"),
    (lambda: BeltConfig(length_m=2.0, spawn_offset_m=3.0), r"BeltConfig.spawn_offset_m: got 3.0"),
    (lambda: CellConfig(time_step_s=0.1), r"CellConfig.time_step_s: got 0.1"),
    (lambda: CellConfig(classes=("box", "box")), r"expected distinct class names"),
    (lambda: SpawnSchedule(count=-1), r"SpawnSchedule.count: got -1"),
])
def test_config_errors_name_field_value_and_expectation(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def test_joint_move_profile_is_bounded_and_rests_at_both_ends():
    limits = np.radians([175, 175, 175, 250, 250, 360])
    q0, q1 = np.zeros(6), np.radians([90, -30, 45, 180, -90, 270])
    path = joint_move(q0, q1, limits, 1 / 240)
    assert np.allclose(path.positions[-1], q1)
    assert np.all(np.abs(path.velocities) <= limits * (1 + 1e-9))
    assert np.max(np.abs(path.velocities) / limits) > 0.99  # the slowest axis runs at its limit
    assert np.allclose(path.velocities[-1], 0.0) and np.max(np.abs(path.positions[0] - q0)) < 1e-3
    # Numerical derivative of the positions agrees with the sampled velocities.
    fd = np.diff(path.positions, axis=0) * 240
    assert np.max(np.abs(fd - 0.5 * (path.velocities[1:] + path.velocities[:-1]))) < 1e-2


def test_waypoint_path_and_line_poses():
    T0, T1 = np.eye(4), np.eye(4)
    T1[:3, 3] = [0.3, 0.0, -0.1]
    poses = line_poses(T0, T1, spacing_m=0.01, spacing_rad=0.05)
    assert len(poses) == 33 and np.allclose(poses[-1], T1)
    steps = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
    assert np.allclose(steps, steps[0]) and steps[0] <= 0.01
    W = np.linspace(0, 1, 11)[:, None] * np.ones((1, 6))
    path = waypoint_path(W, np.ones(6), 1 / 240, min_duration_s=3.0)
    assert path.duration_s >= 3.0 and np.allclose(path.positions[-1], W[-1])
    assert np.all(np.abs(path.velocities) <= 1.0 + 1e-9)


def test_a_bin_tells_its_inside_from_the_space_over_its_opening():
    from app.sim.scenery import Bin

    b = Bin(name="box", class_name="box", body=-1, centre_xy_m=(1.0, 2.0), inner_size_m=(0.4, 0.4),
            rim_height_m=0.3, floor_height_m=0.02)
    assert b.contains([1.1, 2.1, 0.1]) and not b.above_opening([1.1, 2.1, 0.1])
    assert b.above_opening([1.1, 2.1, 0.5]) and not b.contains([1.1, 2.1, 0.5])
    assert not b.above_opening([1.3, 2.1, 0.5]) and not b.contains([1.3, 2.1, 0.1])  # beyond the walls
