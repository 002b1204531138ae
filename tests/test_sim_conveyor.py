"""The belt carries objects at its set speed, and only objects."""

import numpy as np
import pytest
from feeding import feed

from app.sim import BeltConfig, CellConfig, SpawnSchedule, World

SPEED_RTOL = 0.02  # the conveyor is specified to carry at its set speed within 2 %
MEASURE_STEPS = 480  # 2 s at 240 Hz, after the objects have settled on the belt
SETTLE_STEPS = 60


@pytest.mark.parametrize("speed_mps", [0.1, 0.5])
def test_belt_carries_objects_at_the_set_speed(speed_mps):
    cell = CellConfig(belt=BeltConfig(speed_mps=speed_mps), bins=None)
    with World(cell, rng=np.random.default_rng(1)) as world:
        belt = world.conveyor
        objects = [world.spawn(name, belt.point(-1.6, across)[:2], yaw_rad=0.4)
                   for name, across in (("box", -0.15), ("cylinder", 0.0), ("sphere", 0.15))]
        world.step(SETTLE_STEPS)
        start = {o.body: world.object_pose(o.body)[:3, 3] for o in objects}
        world.step(MEASURE_STEPS)
        duration = MEASURE_STEPS * cell.time_step_s
        for o in objects:
            travel = world.object_pose(o.body)[:3, 3] - start[o.body]
            along = travel @ belt.direction
            assert along / duration == pytest.approx(speed_mps, rel=SPEED_RTOL), o.class_name
            assert abs(travel @ belt.lateral) < 1e-3  # no drift across the belt


def test_planned_spawns_go_upstream_at_the_planned_spacing():
    cell = CellConfig(belt=BeltConfig(speed_mps=0.4), bins=None)
    with World(cell, rng=np.random.default_rng(2)) as world:
        events = feed(world, SpawnSchedule(count=3, spacing_m=0.5, lateral_jitter_m=0.0), 601)
        assert [e.step for e in events] == [0, 300, 600]  # 0.5 m / 0.4 m/s = 1.25 s = 300 steps
        bodies = sorted(world.objects)
        assert len(bodies) == 3 and {world.objects[b].class_name for b in bodies} <= set(cell.classes)
        y = [world.object_pose(b)[1, 3] for b in bodies]
        assert np.diff(y) == pytest.approx([-0.5, -0.5], abs=0.02)  # older objects are further along


def test_the_belt_never_moves_the_robot():
    """A link resting on the belt must not be 'carried' (the robot's fixed base would slide)."""
    cell = CellConfig(belt=BeltConfig(speed_mps=0.5), bins=None)
    with World(cell, rng=np.random.default_rng(3)) as world:
        T_pick = np.eye(4)
        T_pick[:3, :3] = np.diag([1.0, -1.0, -1.0])
        T_pick[:3, 3] = world.conveyor.pick_point + [0.0, 0.0, 0.02]  # fingertips into the belt
        world.arm.move_to_pose(T_pick)
        touching = {c[2] for c in world.sim.p.getContactPoints(bodyA=world.robot, physicsClientId=world.sim.id)}
        assert world.conveyor.body in touching
        world.step(240)
        assert np.allclose(world.sim.link_pose(world.robot, -1), np.eye(4), atol=1e-9)


def test_over_is_the_belt_footprint_grown_by_the_margin():
    with World(CellConfig(bins=None), rng=np.random.default_rng(0)) as world:
        belt = world.conveyor
        half = belt.config.width_m / 2
        assert belt.over(belt.pick_point) and belt.over(belt.point(0.0, 0.99 * half, 0.5))
        assert not belt.over(belt.point(0.0, 1.01 * half))
        assert belt.over(belt.point(0.0, half + 0.09), margin_m=0.1)
        assert not belt.over(belt.point(belt.config.length_m / 2 + 0.01))
