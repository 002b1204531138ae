"""The episode's task: the belt line (feeder, belt, light barrier, bins) and its scorer.

The task owns the world and its ground truth: which body an object is, its true class and pose,
which bin it lies in. The controller (pipelines/pick_controller.py) asks it to run the belt and
to step time; everything it reads of the ground truth goes through the methods marked
*ground truth* below, so the places where a decision depends on it are few and named.
"""

from __future__ import annotations

import numpy as np

from app.sim.world import World
from pipelines.metrics import PickRecord

MISS_ALONG_M = 0.6  # past the pick zone by this much [m] along the belt: out of reach, missed
ON_BELT_M = 0.12  # an object's base within this height above the belt top is "on the belt"
BELOW_BELT_M = 0.05  # ... and at most this far below it (resting on the belt, not fallen off)
SAME_OBJECT_M = 0.1  # a perceived grasp point within this of a body's centre (floor plan) is that body


class BeltLine(World):
    """The cell plus what a conveyor line adds: a feeder that places the next object every
    ``spacing_m`` of belt travel, a light barrier at the pick zone that stops the belt, and an
    observer called after every physics step (the video). The arm and gripper step through
    :meth:`step`, so the barrier also acts while they move."""

    def __init__(self, config, rng: np.random.Generator, events, spacing_m: float, stop_at_zone: bool,
                 on_step=None):
        self._feed = list(events)
        self._fed = 0
        self.spacing_m = spacing_m
        self.stop_at_zone = stop_at_zone
        self.on_step = on_step
        self.travel_m = 0.0
        self.claimed: set[int] = set()  # objects a pick cycle owns or gave up on: the barrier ignores them
        self.carrying: int | None = None  # the body in the gripper on its way to a bin: never "missed"
        self.passed: list[int] = []  # objects that went past the pick zone, in order
        self.barrier_body: int | None = None
        self.spawned: list = []
        super().__init__(config, rng)
        self.run_speed_mps = config.belt.speed_mps

    @property
    def belt_running(self) -> bool:
        return self.conveyor.speed_mps > 0

    @property
    def fed_all(self) -> bool:
        return self._fed == len(self._feed)

    def start_belt(self) -> None:
        self.barrier_body = None
        self.conveyor.speed_mps = self.run_speed_mps

    def stop_belt(self) -> None:
        self.conveyor.speed_mps = 0.0

    def along(self, body: int) -> tuple[float, float]:
        """(distance downstream of the pick line, height above the belt top) [m] of a body; the
        height is NaN when the body is not above the belt's footprint."""
        position = self.object_pose(body)[:3, 3]
        rel = position - self.conveyor.pick_point
        along = float(rel @ self.conveyor.direction)
        return along, float(rel[2]) if self.conveyor.over(position) else float("nan")

    @staticmethod
    def _resting(up: float) -> bool:
        return -BELOW_BELT_M <= up <= ON_BELT_M

    def on_belt(self) -> list[int]:
        """Unclaimed objects resting on the belt, in body order."""
        return [b for b in sorted(self.objects) if b not in self.claimed and self._resting(self.along(b)[1])]

    def step(self, count: int = 1) -> None:
        for _ in range(int(count)):
            if self.belt_running:
                self._feed_and_watch()
            super().step(1)
            if self.on_step is not None:
                self.on_step(self)

    def _feed_and_watch(self) -> None:
        if self._fed < len(self._feed) and self.travel_m >= self._fed * self.spacing_m:
            e = self._feed[self._fed]
            xy = self.conveyor.spawn_point[:2] + e.across_m * self.conveyor.lateral[:2]
            self.spawned.append(self.spawn(e.class_name, xy, e.yaw_rad, size=e.size, mass_kg=e.mass_kg, rgb=e.rgb))
            self._fed += 1
        self.travel_m += self.conveyor.speed_mps * self.config.time_step_s
        for body in sorted(self.objects):
            if body == self.carrying:  # its arc to the bin may pass low over the belt's downstream end
                continue
            along, up = self.along(body)
            if along > MISS_ALONG_M and self._resting(up):
                self.passed.append(body)
                self.remove(body)
            elif (self.stop_at_zone and body not in self.claimed and along >= 0.0 and self._resting(up)
                  and self.barrier_body is None):
                self.barrier_body = body
                self.stop_belt()

    # -- ground truth: the scorer's, and the few decisions named in pipelines/pick_controller.py --
    def true_body(self, grasp_xy) -> int | None:
        """*Ground truth*: the simulated object nearest (floor plan) to a perceived grasp point
        (2,) [m], within SAME_OBJECT_M."""
        best, best_d = None, SAME_OBJECT_M
        for body in sorted(self.objects):
            d = float(np.linalg.norm(self.object_pose(body)[:2, 3] - np.asarray(grasp_xy)[:2]))
            if d < best_d:
                best, best_d = body, d
        return best

    def record(self, index: int, body: int, **fields) -> PickRecord:
        """*Ground truth*: a pick row for ``body`` with its true class."""
        obj = self.objects.get(body)
        cls = obj.class_name if obj is not None else next((o.class_name for o in self.spawned if o.body == body), "")
        return PickRecord(index=index, body=body, true_class=cls, **fields)

    def grasp_error_m(self, body: int, T_base_tcp: np.ndarray) -> float:
        """*Ground truth*: horizontal distance [m] of a grasp from the body's centre."""
        return float(np.linalg.norm(self.object_pose(body)[:2, 3] - T_base_tcp[:2, 3]))

    def score_placement(self, rec: PickRecord, body: int) -> None:
        """*Ground truth*: where ``body`` (the one released for ``rec``) lies now: outcome "placed"
        (in a bin) or "dropped", the bin's name, and whether it is the bin of its true class."""
        position = self.object_pose(body)[:3, 3] if body in self.objects else np.full(3, np.nan)
        inside = [name for name, b in self.bins.items() if b.contains(position)]
        rec.placed_bin = inside[0] if inside else ""
        rec.outcome = "placed" if inside else "dropped"
        rec.correct = bool(inside) and inside[0] == rec.true_class

    def score_bins(self, picks: list[PickRecord]) -> None:
        """Read the bins at the end: an object counts where it finally lies."""
        for p in picks:
            if p.outcome in ("placed", "dropped") and p.body in self.objects:
                self.score_placement(p, p.body)
