"""Conveyor tracking: picks from a belt that never stops.

Each cycle, from wherever the arm is (at a bin after a release, or waiting at home):

1. **Observe** when the arm is out of the camera's view: a frame into the tracks (after each
   pick, and every FRAME_TRAVEL_M of belt travel while nothing else changes the view).
2. **Choose** the open track that leaves the reachable window first among those the arm can
   still catch there: its grasp is planned at the predicted intercept (the jaw directions and
   the home branch of pipelines/pick_planner.py).
3. **Intercept** (pipelines/belt_sync.py): a time-optimal, jerk-limited Ruckig move to the pose
   ``approach_height_m`` above the moving object, arriving at the belt's velocity.
4. **Follow**: the TCP descends in the belt's frame, dwells while the fingers close, lifts
   ``approach_height_m``, all moving with the belt; the grasp is checked by the finger opening.
5. **Keep up**: with the object up, if another object would leave the reachable window before
   the arm is back for it, the belt stops (and runs again after the next lift); a cell that
   keeps up with its arrivals never stops it (pipelines/belt_window.py). Where no track can be
   caught on the running belt but one could on a standing belt (its follow would end past its
   window's end: the return took longer than its running mean), the belt stops for it.
6. **Carry**: a Ruckig move from the moving lift to rest over the bin of the detected class
   (kept high while over the belt, else through a stop and the carry path of the stop-and-go
   cycle); release; no return home while there is a next object to intercept. Where the camera
   sees too little of the belt upstream of the arm's reach for one frame a cycle, the belt stops
   in time and a frame comes during the carry (both in pipelines/carry_watch.py).

Every move is checked against the static scenery before it runs (pipelines/carry_motion.py);
should the joint readings still fall far behind the command (the arm held), the arm is freed by a
move home from where it stands (``arm_freed`` in the metrics).
"""

from __future__ import annotations

import time

import numpy as np

from pipelines.belt_sync import BeltClock, BeltSync
from pipelines.belt_window import BeltWindow
from pipelines.carry_motion import CARRY_DIP_M
from pipelines.carry_watch import CarryWatch
from pipelines.pick_controller import ZONE_AHEAD_M, ZONE_BEHIND_M, LineController

RETURN_S = 2.2  # from a lift to the arm above the next object: carry, release, intercept (first guess)
LEARNING_RATE = 0.3  # the running means of the cell's own intercept and return times follow each pick
IDLE_STEPS = 48  # with nothing to pick, the controller looks again after this many physics steps (0.2 s)
FRAME_TRAVEL_M = 0.1  # nothing picked since the last frame: the next one after this much belt travel [m]
DWELL_S = 0.3  # the longest the TCP follows the object at grasp height while the fingers close
TRACK_FROM_M = 0.7  # detections this far upstream of the pick line start tracks
INTERCEPT_GUESS_S = 1.0  # first guess of the time to the intercept (the planner refines it; the mean learns it)
# The quickest intercept the cell makes (household episodes: 0.44 s at the least of
# 606, 0.48 s the 5th percentile): a track that would leave its window before a follow after this
# one could end is not planned.
INTERCEPT_MIN_S = 0.4
# A belt reading slower than this share of its speed stands (the encoder's noise aside): an object
# upstream of the zone is not waited for (its arrival time would be the noise's).
SLOW_BELT_SHARE = 0.1
# Joint readings this far from the command [rad] between moves: something holds the arm (its
# links caught on the scenery); it is freed by a move home from where it stands.
BLOCKED_RAD = 0.3
FREE_STEP_RAD = 0.4
# After a release the fingers narrow for the next object no sooner than this [s]: the object let
# go falls clear of the 12 cm pads (0.15 s of free fall from the TCP's height in the jaws).
RELEASE_DROP_S = 0.25
BLIND_RETRY_DETECTIONS = 2  # a track needs this many sightings to be retried where the camera cannot see it


class TrackingController(CarryWatch, BeltWindow, LineController):
    """The tracking cycle (module docstring). Tracks start wherever the camera sees the belt
    (TRACK_FROM_M upstream), so a fast belt's objects are known before they reach the arm."""

    track_from_m = TRACK_FROM_M

    def __init__(self, scenario, cell, log):
        super().__init__(scenario, cell, log)
        self.sync = BeltSync(cell.chain, cell.arm.solver, cell.belt.direction, cell.time_step_s, self.limits)
        self.arm_in_view = False
        self.at_home = True
        self.intercept_s = INTERCEPT_GUESS_S  # running means of this cell's own motions [s]
        self.return_s = RETURN_S
        self.view_changed = True  # the arm has been in the camera's view since the last frame
        self.frame_travel_m = -np.inf  # the encoder reading of the last frame
        self.frame_time_s = 0.0  # the time of the last frame [s]
        self.view_start_m = None  # where the camera first sees the belt's centre line [m along], once known
        self.released_at_s, self.release_opening_m = -np.inf, 0.0  # the last release: when, to what opening

    # -- the loop -----------------------------------------------------------------------------
    def act(self) -> None:
        cell = self.cell
        self.free_if_blocked()
        if not self.arm_in_view and (self.view_changed
                                     or cell.encoder.read()[0] - self.frame_travel_m >= FRAME_TRAVEL_M):
            self._take_frame()
        self.tracks.forget_passed(cell.encoder.read()[0], ZONE_AHEAD_M, cell.belt.pick_point)
        self._hold_the_line(self.intercept_s)
        plan = self._choose()
        if plan is not None and cell.belt_running and self._endangered(plan[5] - cell.time_s, passed_over=plan[0]):
            cell.belt_stop()  # one passed over would leave its window before this pick's lift: stop, plan again
            plan = self._choose()
        if plan is None and cell.belt_running:
            plan = self._choose(belt_stopped=True)  # as planned now on the belt stopped at once
            if plan is not None:
                cell.belt_stop()  # one the running belt would carry out of reach before a follow could end
        if plan is None and not cell.belt_running:
            cell.belt_start()  # nothing left to catch up with
        if plan is None:
            if not self.at_home:
                self._go_home()
            cell.wait(IDLE_STEPS)
            return
        self._pick(*plan)

    def _state(self) -> tuple[np.ndarray, np.ndarray]:
        """The commanded joint state (what the next motion starts from)."""
        arm = self.cell.arm
        return arm.target.copy(), arm.target_velocity.copy()

    def free_if_blocked(self) -> bool:
        """When the arm's joint readings lie more than BLOCKED_RAD from its command, take the
        readings as the command, back out along the axis move (one of axes 1-3, FREE_STEP_RAD
        either way) that leaves the most clearance from the scenery, and go home from there;
        whether it did."""
        arm = self.cell.arm
        q = arm.q()
        if np.max(np.abs(q - arm.target)) <= BLOCKED_RAD:
            return False
        self.log.arm_freed += 1
        arm.command(q, np.zeros_like(q))
        ways = [q + sign * FREE_STEP_RAD * np.eye(len(q))[axis] for axis in range(3) for sign in (-1.0, 1.0)]
        clearance = [self.cell.arm_clearance(w) for w in ways]
        if max(clearance) > 0.0:
            self.motion.move_to_rest(ways[int(np.argmax(clearance))])
        self._go_home()
        return True

    def _go_home(self) -> None:
        """To the home pose, out of the camera's view."""
        self.motion.move_to_rest(self.cell.home_q)
        self.at_home, self.arm_in_view = True, False

    # -- choosing and planning ------------------------------------------------------------------
    def _choose(self, belt_stopped: bool = False):
        """(track, attempt, clock, T_belt_grasp, intercept path, arrival) for the first track the arm
        can catch in time, most downstream first; None when there is none. ``belt_stopped``: as if
        the belt stood from now on (whether stopping it would let the arm catch one)."""
        cell, g = self.cell, self.scenario.grasp
        now = cell.time_s
        travel, speed = cell.encoder.read()
        clock = BeltClock(now, travel, speed if cell.belt_running and not belt_stopped else 0.0)
        belt = cell.belt
        q0, qd0 = self._state()
        follow_s = self._follow_s()
        candidates = sorted(self.tracks.open_tracks(), key=lambda t: -belt.along(t.T_base_tcp(travel)[:3, 3]))
        for track in candidates:
            if track.attempts > g.retries:
                track.state = "given_up"
                continue
            if track.detections < track.retry_after and not self._retry_blind(track, travel):
                continue  # wait for the next frame's sighting
            if self.tracks.deferred(track):
                continue  # a neighbour first
            limit = self._window_end(track, travel)
            if belt.along(track.T_base_tcp(float(clock.travel_at(now + INTERCEPT_MIN_S + follow_s)))[:3, 3]) > limit:
                continue  # gone before a follow could end
            t_guess = now + INTERCEPT_GUESS_S
            att = self.new_attempt(track)
            travel_guess = float(clock.travel_at(t_guess))
            T_seen = track.T_base_tcp(travel_guess)
            planned = tuple(p for p in track.planned
                            if not track.repeats_failure(self.tracks.to_belt(T_seen @ p[0], travel_guess)))
            Tg, _, q_above = self.planner.plan(T_seen, track.grasp, planned, att)
            if Tg is None:
                continue
            T_belt = self.tracks.to_belt(Tg, travel_guess)
            along_now = belt.along(self.sync.pose_at(T_belt, clock, now)[:3, 3])
            if along_now >= -ZONE_BEHIND_M:
                earliest = now
            elif clock.speed_mps > SLOW_BELT_SHARE * belt.speed_mps:
                earliest = now + (-ZONE_BEHIND_M - along_now) / clock.speed_mps
            else:
                continue  # upstream of the zone on a belt that stands: it comes no nearer
            height = self._approach_height(track.grasp, Tg)
            plan = self.sync.intercept(q0, qd0, now, T_belt, clock, height, q_above, earliest,
                                       via=lambda q1, q0=q0: self.motion.beside_belt(q0, q1))
            if plan is not None and self.motion.collides(plan[0]):
                # Through the target's arm shape instead (pipelines/carry_motion.py).
                plan = self.sync.intercept(q0, qd0, now, T_belt, clock, height, q_above, earliest,
                                           via=lambda q1, q0=q0: self.motion.reshaped(q0, q1))
                if plan is not None and self.motion.collides(plan[0]):
                    plan = None
            if plan is None:
                continue
            path, t_arrive, q1 = plan
            if not self.motion.stays_high(path, cell.chain.forward(q1)[2, 3] - CARRY_DIP_M):
                continue
            end = self.sync.pose_at(T_belt, clock, t_arrive + follow_s)
            if belt.along(end[:3, 3]) > limit:
                continue
            return track, att, clock, T_belt, path, t_arrive
        return None

    def _retry_blind(self, track, travel_m: float) -> bool:
        """Whether a track waiting for a sighting is tried by its last one: an object seen in
        BLIND_RETRY_DETECTIONS frames or more, now where the camera cannot see it (downstream of
        the frame), so no sighting can come, whose grasp closed on nothing or which stood beside an
        object just picked (a neighbour the pick may have moved, or that object seen elsewhere: the
        finger check tells). A part (``hemmed_in``: a mug's handle seen apart) leaves with its whole
        and is not tried."""
        if track.detections < BLIND_RETRY_DETECTIONS or self.in_view(track.T_base_tcp(travel_m)):
            return False
        return bool(track.failed) or not track.hemmed_in

    # -- one pick -------------------------------------------------------------------------------
    def _pick(self, track, att, clock, T_belt, approach, t_arrive) -> None:
        cell, g = self.cell, self.scenario.grasp
        start_wall = time.perf_counter()
        phases: dict[str, float] = {}
        track.attempts += 1
        h = self._approach_height(track.grasp, self.sync.pose_at(T_belt, clock, t_arrive))
        t = cell.time_s
        self.log.phase = "intercept"
        self._intercept_presetting(approach, self.approach_opening(att, self.jaw_opening(track.grasp)))
        self.at_home, self.arm_in_view, self.view_changed = False, True, True
        phases["intercept"], t = cell.time_s - t, cell.time_s
        descend = self.sync.follow(T_belt, clock, cell.time_s, self._profile(h, 0.0, self._descend_s()),
                                   cell.arm.target)
        dwell = None if descend is None else self.sync.follow(
            T_belt, clock, cell.time_s + descend.duration_s, np.zeros(int(round(DWELL_S / cell.time_step_s))),
            descend.positions[-1])
        if dwell is None:
            att.reason = "follow: no IK along the belt for the descend"
            self._abandon(att, start_wall, phases)
            return
        att.grasp_T_base_tcp = self.sync.pose_at(T_belt, clock, cell.time_s + descend.duration_s).tolist()
        self.log.phase = "descend"
        cell.servo(descend)
        cell.wait(descend.steps)
        phases["descend"], t = cell.time_s - t, cell.time_s
        self.log.phase = "close"
        cell.servo(dwell)
        cell.gripper_close(self.grip_force(att))
        att.closed = True
        phases["close"], t = cell.time_s - t, cell.time_s
        self.log.phase = "lift"
        lift = self.sync.follow(T_belt, clock, cell.time_s, self._profile(0.0, h, self._lift_s()), cell.arm.target)
        if lift is None:
            att.reason = "follow: no IK along the belt for the lift"
            self._abandon(att, start_wall, phases)
            return
        cell.servo(lift)
        cell.wait(lift.steps)
        phases["lift"], t = cell.time_s - t, cell.time_s
        if not self.holding():
            att.result, att.reason = "empty", "grasp check: the fingers closed on nothing"
            track.state = "given_up" if track.attempts > g.retries else "open"
            track.failed.append(T_belt)
            track.retry_after = track.detections + 1  # not where it was seen: wait for a new sighting
            self._abandon(att, start_wall, phases, release=False)
            if track.state == "open":
                # The object is still about where the fingers closed (a grasp that slips out leaves
                # it there): the belt stops so that it stays in the camera's view and in reach, and
                # the arm leaves the view at once, so the next frame can show it for the retry.
                cell.belt_stop()
                self._go_home()
            return
        track.state = "done"
        self.tracks.doubt_neighbours(track)
        self.released_grasp = track.grasp
        self._hold_the_line(self.return_s)
        self._carry(att, phases)
        self._learn(phases)
        self.finish(att, start_wall, phases)

    def _intercept_presetting(self, path, opening_m: float) -> None:
        """Follow the intercept ``path`` with the fingers sent to ``opening_m`` on the way, but no
        narrower than the last release's opening until RELEASE_DROP_S after it: the object let go
        there falls clear of the pads first (fingers narrowed at once, as the arm left the bin,
        caught a cylinder again and carried it back to the belt)."""
        cell = self.cell
        wait_s = self.released_at_s + RELEASE_DROP_S - cell.time_s
        k = 0 if opening_m >= self.release_opening_m or wait_s <= 0 else int(np.ceil(wait_s / cell.time_step_s))
        k = min(k, path.steps)
        self._follow_part(path, 0, k)
        cell.gripper_preset(opening_m)
        self._follow_part(path, k, path.steps)

    def _learn(self, phases: dict) -> None:
        """Update the running means of the intercept and of lift-to-next-object."""
        a = LEARNING_RATE
        self.intercept_s += a * (phases.get("intercept", self.intercept_s) - self.intercept_s)
        back = phases.get("carry", 0.0) + phases.get("release", 0.0) + self.intercept_s
        self.return_s += a * (back - self.return_s)

    def _abandon(self, att, start_wall, phases, release: bool = True) -> None:
        """End an attempt with the arm moving on (no return home: the next plan starts from here)."""
        if release:
            self.cell.gripper_open()
        self.finish(att, start_wall, phases)

