"""A time-scheduled feed for component tests: planned events spawned at their steps."""

from app.sim import SpawnSchedule, World
from app.sim.objects import plan_spawns


def feed(world: World, schedule: SpawnSchedule, steps: int) -> list:
    """Step ``steps`` times, spawning each planned event (steps from now) at the belt's spawn point."""
    events = plan_spawns(schedule, world.config.classes, world.conveyor.speed_mps, world.config.time_step_s,
                         world.rng)
    start, pending = world.steps, list(events)
    for _ in range(steps):
        while pending and pending[0].step <= world.steps - start:
            e = pending.pop(0)
            xy = world.conveyor.spawn_point[:2] + e.across_m * world.conveyor.lateral[:2]
            world.spawn(e.class_name, xy, e.yaw_rad, size=e.size, mass_kg=e.mass_kg, rgb=e.rgb)
        world.step()
    return events
