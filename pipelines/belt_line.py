"""The episode's task: the belt line (feeder, belt, light barrier, bins) and its scorer.

The task owns the world and its ground truth: which body an object is, its true class and pose,
which bin it lies in. It simulates the sensors from it (the light barrier, the belt encoder
through :class:`~pipelines.cell_interface.Encoder`) and builds the controller's
:class:`~pipelines.cell_interface.CellInterface`; the controller never holds the world.

Every ground-truth read of the task itself runs inside :meth:`BeltLine.truth`; with
``guard=True`` (the firewall test) the world's ground-truth accessors raise outside it, so a
controller that reached for them would fail the test (pipelines/ground_truth.py). The scorer's
reads are in pipelines/scorer.py.
"""

from __future__ import annotations

import numpy as np

from app.sim.resting import base_speeds, fuse_static
from app.sim.world import World
from pipelines import interrupts
from pipelines.ground_truth import GroundTruth
from pipelines.scenario_tables import FEEDS
from pipelines.scorer import Scorer

MISS_ALONG_M = 0.6  # past the pick line by this much [m] along the belt: out of reach, missed
ON_BELT_M = 0.12  # an object's base within this height above the belt top is "on the belt"
BELOW_BELT_M = 0.05  # ... and at most this far below it (resting on the belt, not fallen off)
FLOOR_BAND_M = 0.1  # an object whose centre is this low, outside every bin, lies on the floor
# "supply" feed: a due slot enters once the belt has moved this far since the last one entered
# (room at the belt's entry for the widest group; slots that waited arrive closer than spacing_m).
SUPPLY_GAP_M = 0.3
BARRIER_BEAM_M = 0.06  # the light barrier is blocked while an object's centre is this far past the pick line
# Objects at rest in a bin are fused to it (BeltLine.fuse): with 30 in two bins a physics step of
# the moving arm costs 1.7 ms while they are dynamic, 0.18 ms fused. Checked every
# REST_CHECK_STEPS; at rest = slower than these speeds
# at REST_CHECKS checks in a row (0.5 s). A fused object still stops what lands on it; it no
# longer moves itself.
REST_CHECK_STEPS = 24
REST_CHECKS = 5
REST_SPEED_MPS = 0.005
REST_SPIN_RAD_S = 0.05


class StepsInterrupted(Exception):
    """Raised by :meth:`BeltLine.step` while ``interruptible`` once a stop was requested
    (pipelines/interrupts.py): the controller's action in progress ends there."""


class BeltLine(GroundTruth, Scorer, World):
    """The cell plus what a conveyor line adds: a feeder, a light barrier at the pick line (in
    "stop-and-go" mode the belt drive's interlock stops the belt when it is blocked), a servo that
    plays a joint path while anything else steps the world, and an observer called after every
    physics step (the video).

    The feeder places the planned events of app.sim.objects.plan_spawns (``slot`` and ``along_m``
    say when and where; built-in classes and the cell's models alike, each with its drawn model,
    scale or size, and mass), a slot's objects (one, or a group side by side) together. With
    ``feed="travel"`` a slot enters every ``spacing_m`` of belt travel: a stopped belt holds the
    feed back. With ``feed="supply"`` the slots come as an upstream line delivers them, one every
    ``spacing_m`` over the belt's speed in time, wait at the entry while the belt stands, and
    enter SUPPLY_GAP_M of travel apart when it runs (``feed_late_s``: how late each slot entered)."""

    def __init__(self, config, rng: np.random.Generator, events, spacing_m: float, mode: str,
                 on_step=None, guard: bool = False, feed: str = "travel"):
        if feed not in FEEDS:
            raise ValueError(f"feed: got {feed!r}; expected one of {', '.join(FEEDS)}")
        self._feed = list(events)
        self._fed = 0
        self.spacing_m = spacing_m
        self.feed = feed
        self._supply_t0: float | None = None  # "supply": when the belt first ran (slot 0 due)
        self._entry_travel_m = -np.inf  # the belt's travel at the last slot's entry
        self.feed_late_s: dict[int, float] = {}  # slot -> how long after it was due it entered [s]
        self.mode = mode
        self.on_step = on_step
        self.belt_travel_m = 0.0
        self._mute_until_m = 0.0
        self.barrier_blocked = False
        self.belt_stops = 0
        # Objects that went past the reachable window, in order: left in the world (unwatched)
        # until the scorer has recorded them (remove_passed), so that no new object takes their id first.
        self.passed: list[int] = []
        self.fell: list[int] = []  # objects that fell to the floor outside the bins, in order
        self._on_floor: set[int] = set()
        self._binned: set[int] = set()  # objects seen inside a bin: the watch no longer follows them
        self._settling: dict[int, int] = {}  # binned, not yet fused -> checks in a row it was at rest
        self.fused = 0  # objects fused to their bin so far
        self.serials: dict[int, int] = {}
        self.by_serial: list = []  # what each spawn made, in spawn order (serial -> object)
        self.spawned: list = []
        self.entered_view_s: dict[int, float] = {}  # body -> when it first came into the camera's view
        self.grasped: int | None = None  # the body between the fingers at the last close (scorer)
        self.released: int | None = None  # the body between the fingers at the last release (scorer)
        self.aimed: int | None = None  # the body nearest to where the fingers last closed (scorer)
        self.aim_error_m = float("nan")  # ... and its centre's horizontal distance from the TCP [m]
        self.fed_s: dict[int, float] = {}  # serial -> when the feeder placed it [s]
        self.bin_ready: dict[str, bool] = {}  # bin name -> in place and accepting (False while changed)
        self._changes_due: dict[str, float] = {}  # bin name -> when its empty replacement is in place [s]
        self.bin_changes: list[dict] = []  # every completed change: bin, requested_s, done_s, objects
        self.emptied: dict[int, str] = {}  # serial -> the bin it was carried away in (scorer)
        self._servo = None
        self._servo_k = 0
        self._truth_depth = 0
        self.interruptible = False
        self.guard = False
        super().__init__(config, rng)
        self.run_speed_mps = config.belt.speed_mps
        self.bin_ready = {name: True for name in self.bins}
        self.view_upstream_m = self._view_upstream_m()
        self.guard = guard
        if guard:
            self.guard_truth()

    # -- the belt -----------------------------------------------------------------------------
    @property
    def belt_speed_mps(self) -> float:
        return self.conveyor.speed_mps

    @property
    def fed_all(self) -> bool:
        return self._fed == len(self._feed)

    def start_belt(self, mute_m: float = 0.0) -> None:
        self._mute_until_m = self.belt_travel_m + float(mute_m)
        self.conveyor.speed_mps = self.run_speed_mps

    def stop_belt(self) -> None:
        if self.conveyor.speed_mps > 0:
            self.belt_stops += 1
        self.conveyor.speed_mps = 0.0

    def along(self, body: int) -> tuple[float, float]:
        """(distance downstream of the pick line, height above the belt top) [m] of a body; the
        height is NaN when the body is not above the belt's footprint."""
        return self._along_of(self.object_pose(body)[:3, 3])

    def _along_of(self, position) -> tuple[float, float]:
        c = self.conveyor
        pick, d = c.pick_point, c.direction
        along = (position[0] - pick[0]) * d[0] + (position[1] - pick[1]) * d[1]
        return float(along), float(position[2] - pick[2]) if c.over(position) else float("nan")

    @staticmethod
    def _resting(up: float) -> bool:
        return -BELOW_BELT_M <= up <= ON_BELT_M

    def on_belt(self) -> list[int]:
        """Objects resting on the belt, in body order."""
        with self.truth():
            return [b for b in sorted(self.objects) if self._resting(self.along(b)[1])]

    @property
    def done(self) -> bool:
        """The episode's end (the task's to say): every object fed and none left on the belt."""
        return self.fed_all and not self.on_belt()

    def spawn(self, *args, **kwargs):
        with self.truth():
            obj = super().spawn(*args, **kwargs)
        self.serials[obj.body] = len(self.by_serial)  # ids of removed bodies are reused
        self.fed_s[len(self.by_serial)] = self.time_s
        self.by_serial.append(obj)
        return obj

    def serial(self, body: int) -> int:
        """The spawn order of the object that has id ``body`` now (ids of removed bodies recur)."""
        return self.serials.get(body, -1 - body)

    def remove_passed(self) -> None:
        """Take the passed objects (recorded by now) out of the world."""
        for body in self.passed:
            self.remove(body)
        self.passed.clear()

    def remove(self, body: int) -> None:
        with self.truth():
            super().remove(body)
        self._binned.discard(body)  # the id may come back for a new object
        self._settling.pop(body, None)

    # -- bin changes ------------------------------------------------------------------------
    def request_bin_change(self, name: str) -> None:
        """The controller counts bin ``name`` full: it stops accepting now, and an empty bin stands
        in its place ``changeover_s`` later (a request for a bin already being changed is ignored)."""
        if name not in self.bins:
            raise ValueError(f"bin change: got bin {name!r}; expected one of {', '.join(self.bins)}")
        if self.bin_ready[name]:
            self.bin_ready[name] = False
            self._changes_due[name] = self.time_s + self.config.bins.changeover_s

    def _service_bins(self) -> None:
        """Complete the changes that are due: the full bin's objects are scored where they lie and
        carried away with it (removed); the empty bin is ready."""
        for name, due in list(self._changes_due.items()):
            if self.time_s < due:
                continue
            inside = [body for body in sorted(self.objects) if self.bins[name].contains(self.object_pose(body)[:3, 3])]
            for body in inside:
                self.emptied[self.serial(body)] = name
                self.remove(body)
            self.bin_changes.append({"bin": name, "requested_s": due - self.config.bins.changeover_s,
                                     "done_s": self.time_s, "objects": len(inside)})
            del self._changes_due[name]
            self.bin_ready[name] = True

    def servo_path(self, path) -> None:
        self._servo, self._servo_k = path, 0

    @property
    def servo_remaining(self) -> int:
        return 0 if self._servo is None else self._servo.steps - self._servo_k

    def step(self, count: int = 1) -> None:
        for _ in range(int(count)):
            if self.interruptible and interrupts.requested():
                raise StepsInterrupted
            if self._servo is not None:
                if self._servo_k < self._servo.steps:
                    self.arm.command(self._servo.positions[self._servo_k], self._servo.velocities[self._servo_k])
                    self._servo_k += 1
                else:
                    self.arm.command(self._servo.positions[-1], np.zeros(self.arm.dof))
                    self._servo = None
            with self.truth():
                self._feed_and_watch()
                if self._changes_due:
                    self._service_bins()
                super().step(1)  # the physics: the world's own business
            if self.on_step is not None:
                self.on_step(self)

    def _fuse_resting(self) -> None:
        """Fuse the binned objects that have been at rest for REST_CHECKS checks to their bin."""
        held = self.gripper.held_body()
        for body in list(self._settling):
            linear, angular = base_speeds(self.sim, body)
            if body == held or linear > REST_SPEED_MPS or angular > REST_SPIN_RAD_S:
                self._settling[body] = 0
                continue
            self._settling[body] += 1
            if self._settling[body] >= REST_CHECKS:
                self.fuse(body)
                del self._settling[body]

    def fuse(self, body: int) -> None:
        """Make a resting object part of its bin (app/sim/resting.py): it stays where it lies."""
        fuse_static(self.sim, body)
        self.fused += 1

    def _feed_and_watch(self) -> None:
        if self._settling and self.steps % REST_CHECK_STEPS == 0:
            self._fuse_resting()
        if self.belt_speed_mps > 0:
            # A slot's events (a group) are placed together, when the feed rule says (class docstring).
            while self._fed < len(self._feed) and self._slot_enters(self._feed[self._fed].slot):
                e = self._feed[self._fed]
                xy = (self.conveyor.spawn_point[:2] + e.across_m * self.conveyor.lateral[:2]
                      + e.along_m * self.conveyor.direction[:2])
                self.spawned.append(self.spawn(e.class_name, xy, e.yaw_rad, size=e.size, mass_kg=e.mass_kg,
                                               rgb=e.rgb, model=e.model))
                self._fed += 1
            self.belt_travel_m += self.belt_speed_mps * self.config.time_step_s
        blocked = False
        for body in sorted(self.objects):
            if body in self._binned or body in self.passed:
                continue
            position = self.object_position(body)  # one query per body and step
            if any(b.contains(position) for b in self.bins.values()):
                self._binned.add(body)  # in a bin: the scorer reads it there; it may sleep once at rest
                self._settling[body] = 0
                self.allow_sleep(body)
                continue
            along, up = self._along_of(position)
            if position[2] < FLOOR_BAND_M:  # on the floor (not in a bin: see above)
                if body not in self._on_floor:
                    self._on_floor.add(body)  # kept (a removed body's id would be reused)
                    self.fell.append(body)
                continue
            if not self._resting(up):
                continue
            if body not in self.entered_view_s and along >= -self.view_upstream_m:
                self.entered_view_s[body] = self.time_s
            # A held object's arc to the bin may pass low over the belt's downstream end: not missed.
            if along > MISS_ALONG_M and body != self.gripper.held_body():
                self.passed.append(body)
            elif 0.0 <= along <= BARRIER_BEAM_M:
                blocked = True
        self.barrier_blocked = blocked
        if (self.mode == "stop-and-go" and blocked and self.belt_speed_mps > 0
                and self.belt_travel_m >= self._mute_until_m):
            self.stop_belt()  # the drive's interlock with the barrier

    def _slot_enters(self, slot: int) -> bool:
        """Whether feed slot ``slot`` enters the running belt now: "travel" once the belt has
        travelled ``slot`` spacings; "supply" once it is due (a slot every spacing over the belt's
        speed since the belt first ran) and the belt has moved SUPPLY_GAP_M (at most a spacing)
        since the last slot entered."""
        if self.feed == "travel":
            return self.belt_travel_m >= slot * self.spacing_m
        if slot in self.feed_late_s:
            return True  # the rest of a group whose first object entered
        if self._supply_t0 is None:
            self._supply_t0 = self.time_s
        due_s = self._supply_t0 + slot * self.spacing_m / self.run_speed_mps
        gap = min(SUPPLY_GAP_M, self.spacing_m)
        if self.time_s < due_s - 1e-9 or self.belt_travel_m - self._entry_travel_m < gap - 1e-9:
            return False
        self.feed_late_s[slot] = self.time_s - due_s
        self._entry_travel_m = self.belt_travel_m
        return True

    def _view_upstream_m(self) -> float:
        """How far upstream of the pick line [m] the true camera sees the belt's centre line."""
        from app.sim import pinhole

        c = self.camera
        T_cam_base = np.linalg.inv(c.T_base_cam)
        reach = 0.0
        for s in np.arange(0.0, self.conveyor.config.length_m / 2, 0.01):
            uv, z = pinhole.project(c.K, pinhole.transform_points(T_cam_base, self.conveyor.point(-s)[None]))
            W, H = c.config.width_px, c.config.height_px
            if z[0] <= 0 or not (0 <= uv[0, 0] <= W - 1 and 0 <= uv[0, 1] <= H - 1):
                break
            reach = float(s)
        return reach

