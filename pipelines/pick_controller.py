"""The cell's controller: from sensor readings to picks, in either belt mode.

It sees only the :class:`~pipelines.cell_interface.CellInterface`: camera frames through the
detector, the calibrated extrinsics, the belt encoder, the light barrier, the fingers' opening
and the arm's joints. Each frame's detections become perceived objects (masks and depth to
robot-frame clouds through the calibrated extrinsics, pipelines/perception.py) and then tracks
in the belt's frame (pipelines/tracks.py). What it attempts, and why it stops, it reports to the
recorder as :class:`~pipelines.metrics.Attempt` rows; whether an attempt held a real object is
for the scorer to say, not the controller.

Two belt modes (scenario ``belt.mode``):

- **stop-and-go** (:class:`StopAndGoController`): the light barrier at the pick line stops the
  belt (the drive's interlock); with the belt stopped: a frame, the most downstream open track
  in the zone, a joint move above it, a linear descend, close, lift; the grasp is checked by the
  finger opening after the lift and retried ``grasp.retries`` times from a fresh frame; the
  belt restarts once the object is up; carry to the bin of the detected class, release, home.
  With nothing graspable at the barrier the belt restarts with the barrier muted.
- **tracking** (pipelines/tracking_controller.py): the belt never stops; the arm intercepts
  each object and follows it while it closes.
"""

from __future__ import annotations

import time

import numpy as np

from app.sim.gripper import CLOSED_EMPTY_M, FINGERTIP_BEYOND_TCP_M
from pipelines.metrics import Attempt
from pipelines.pick_planner import PickPlanner
from pipelines.tracks import TrackBook

ZONE_BEHIND_M = 0.35  # perceived objects this far upstream of the pick line may still be picked
ZONE_AHEAD_M = 0.6  # ... and this far downstream (where the line's reachable window ends)
BELT_CHUNK_STEPS = 6  # while the belt runs, time passes in chunks this long
IN_VIEW_MARGIN_PX = 12  # a track this far inside the frame's edges should have been seen
MAX_TCP_LAG_M = 0.005  # TCP distance from the grasp pose after the descend (no settling waited for)
BARRIER_MUTE_M = 0.15  # belt travel the barrier ignores after a restart past an object given up on
REST_SPEED_RAD_S = 0.05  # joint speeds below this, and
REST_ERROR_RAD = 0.005  # joint errors below this: the arm is at rest over the bin
REST_MAX_STEPS = 360  # 1.5 s: a wrist axis lagging its path may need that long
DROP_GRID = 3  # release points per bin: a DROP_GRID x DROP_GRID grid over its floor
DROP_PITCH_M = 0.08  # their spacing [m] (inside a 0.46 m bin, a bouncing object stays clear of the walls)
DROP_LOWER_M = 0.0  # release this far below the bin's drop point


class LineController:
    """What both modes share: perception into tracks, the record of each attempt, the carry.
    ``track_from_m``: how far upstream of the pick line detections start tracks."""

    track_from_m = ZONE_BEHIND_M

    def __init__(self, scenario, cell, log):
        self.scenario = scenario
        self.cell = cell
        self.log = log
        self.planner = PickPlanner(cell, scenario.grasp)
        self.tracks = TrackBook(cell.belt.direction)
        self.placed_in: dict[str, int] = {}  # the controller's count of releases per bin

    # -- perception ---------------------------------------------------------------------------
    def observe(self) -> float:
        """A frame into the tracks; returns the frame's encoder travel reading [m]."""
        from pipelines.perception import perceive

        self.log.phase = "perceive"
        seen = self.cell.detect()
        perceived = perceive(seen.detections, seen.depth_m, seen.K, self.cell.T_base_cam, far_m=seen.far_m)
        self.log.overlay = list(seen.detections)
        belt = self.cell.belt
        in_zone = [o for o in perceived
                   if -self.track_from_m <= belt.along(o.grasp.T_base_tcp[:3, 3]) <= ZONE_AHEAD_M
                   and abs(belt.across(o.grasp.T_base_tcp[:3, 3])) <= belt.width_m / 2]
        self.tracks.update(in_zone, seen.travel_m, lambda T: self._in_view(T, seen))
        return seen.travel_m

    def _in_view(self, T_base_tcp: np.ndarray, seen, margin_px: int = IN_VIEW_MARGIN_PX) -> bool:
        """Whether a grasp point lies in the pick zone and inside the frame (by the calibration and
        K), ``margin_px`` from its edges."""
        from app.sim import pinhole

        point = T_base_tcp[:3, 3]
        belt = self.cell.belt
        if not (-self.track_from_m <= belt.along(point) <= ZONE_AHEAD_M):
            return False
        uv, z = pinhole.project(seen.K, pinhole.transform_points(self.cell.T_cam_base, point[None]))
        H, W = seen.depth_m.shape
        u, v = uv[0]
        return bool(z[0] > 0 and margin_px <= u < W - margin_px and margin_px <= v < H - margin_px)

    # -- records ------------------------------------------------------------------------------
    def new_attempt(self, track) -> Attempt:
        self.log.phase = "plan"
        return Attempt(index=len(self.log.attempts), track=track.id, class_name=track.class_name,
                       score=track.score, start_s_sim=self.cell.time_s)

    def finish(self, att: Attempt, start_wall: float, phases: dict) -> None:
        att.cycle_s_sim = self.cell.time_s - att.start_s_sim
        att.cycle_s_wall = time.perf_counter() - start_wall
        att.phases_s_sim = phases
        self.log.overlay = []
        self.log.attempt(att)

    def holding(self) -> bool:
        """The finger opening after a close: fully closed means nothing is between them."""
        return self.cell.finger_opening_m() >= CLOSED_EMPTY_M

    def _come_to_rest(self) -> None:
        """Hold the last target until the measured joints have caught up with it (a release from
        a moving arm throws the object), at most REST_MAX_STEPS."""
        arm = self.cell.arm
        for _ in range(REST_MAX_STEPS):
            if np.max(np.abs(arm.qd())) < REST_SPEED_RAD_S and np.max(np.abs(arm.q() - arm.target)) < REST_ERROR_RAD:
                return
            self.cell.wait(1)

    def drop_point(self, class_name: str) -> np.ndarray:
        """Where to release an object of the detected class (a class without a bin: the first bin):
        over the next cell of a DROP_GRID x DROP_GRID grid on the bin's floor, so that the objects
        the controller has placed there (its own count) spread out instead of piling up."""
        points = self.cell.drop_points
        name = class_name if class_name in points else next(iter(points))
        k = self.placed_in.get(name, 0)
        self.placed_in[name] = k + 1
        i, j = divmod(k % (DROP_GRID * DROP_GRID), DROP_GRID)
        offset = (np.array([i, j], dtype=float) - (DROP_GRID - 1) / 2) * DROP_PITCH_M
        return points[name] + np.array([offset[0], offset[1], -DROP_LOWER_M])


class StopAndGoController(LineController):
    """The stop-and-go cycle (module docstring)."""

    def act(self) -> None:
        """One decision: wait while the belt runs, else handle the zone."""
        if self.cell.belt_running:
            self.cell.wait(BELT_CHUNK_STEPS)
            return
        self.observe()
        belt = self.cell.belt
        travel, _ = self.cell.encoder.read()
        candidates = sorted(self.tracks.open_tracks(), key=lambda t: -belt.along(t.T_base_tcp(travel)[:3, 3]))
        if not candidates:
            self.cell.belt_start(mute_m=BARRIER_MUTE_M if self.cell.barrier_blocked() else 0.0)
            return
        self._cycle(candidates[0])  # a belt stopped again meanwhile holds the next object: the next act's

    def _cycle(self, track) -> None:
        g = self.scenario.grasp
        cell = self.cell
        start_wall = time.perf_counter()
        phases: dict[str, float] = {}

        def mark(name: str, since: float) -> float:
            phases[name] = phases.get(name, 0.0) + cell.time_s - since
            return cell.time_s

        att = self.new_attempt(track)
        held = False
        for attempt in range(1 + g.retries):
            track.attempts += 1
            travel, _ = cell.encoder.read()
            T = self.planner.grasp_pose_from(track.T_base_tcp(travel), track.grasp)
            att.grasp_width_m = float(track.grasp.width_m)
            held, att.reason = self._grasp(T, track.grasp, att, mark)
            if held:
                break
            self.log.phase = "retry" if attempt < g.retries else "give up"
            t = cell.time_s
            cell.gripper_open()
            cell.arm.move_joints(cell.home_q)
            mark("retry", t)
            if attempt < g.retries:
                before = track.detections
                self.observe()
                if track.detections == before:  # not seen again where it was
                    break
        if not held:
            att.result = "unreachable" if att.reason.startswith(("IK", "approach", "descend")) else "empty"
            track.state = "given_up"
        else:
            track.state = "done"
            self.tracks.close_duplicates(track)
            cell.belt_start()  # the zone is clear once the object is up
            self._place(att, mark)
        self.finish(att, start_wall, phases)

    def _grasp(self, T: np.ndarray, grasp, att: Attempt, mark) -> tuple[bool, str]:
        """Approach above, descend, close, lift; (holding, reason)."""
        g = self.scenario.grasp
        cell = self.cell
        arm = cell.arm
        self.log.phase = "approach"
        t = cell.time_s
        T, T_above, q_above = self.planner.plan_grasp(T, grasp, att)
        if T is None:
            return False, "IK: no collision-free solution for the grasp (any jaw direction)"
        att.grasp_T_base_tcp = T.tolist()
        cell.gripper_open()
        move = arm.move_joints(q_above, settle=False)
        t = mark("approach", t)
        if not move.ok:
            return False, f"approach: {move.reason}"
        self.log.phase = "descend"
        move = arm.move_linear(T, speed_mps=g.descend_speed_mps, settle=False)
        t = mark("descend", t)
        if not move.ok:
            return False, f"descend: {move.reason}"
        lag = float(np.linalg.norm(cell.chain.forward(arm.q())[:3, 3] - T[:3, 3]))
        if lag > MAX_TCP_LAG_M:
            return False, f"descend: the TCP is {1000 * lag:.1f} mm from the grasp pose (blocked)"
        self.log.phase = "close"
        cell.gripper_close(g.force_n)
        att.closed = True
        t = mark("close", t)
        self.log.phase = "lift"
        T_lift = T.copy()
        T_lift[2, 3] = max(T[2, 3] + g.lift_height_m, grasp.top_z_m + FINGERTIP_BEYOND_TCP_M + g.approach_height_m)
        move = arm.move_linear(T_lift, speed_mps=g.descend_speed_mps, settle=False)
        mark("lift", t)
        if not self.holding():
            return False, "grasp check: the fingers closed on nothing"
        if not move.ok:
            return False, f"lift: {move.reason}"
        return True, ""

    def _place(self, att: Attempt, mark) -> None:
        cell = self.cell
        arm = cell.arm
        self.log.phase = f"carry to bin {att.class_name}"
        t = cell.time_s
        q_drop, reason = self.planner.carry_goal(self.drop_point(att.class_name))
        move = arm.follow(self.planner.carry_path(arm.target, q_drop), settle=False) if q_drop is not None else None
        self._come_to_rest()
        t = mark("carry", t)
        self.log.phase = "release"
        att.result = "released" if self.holding() else "lost"
        cell.gripper_open()
        att.released_s_sim = cell.time_s
        t = mark("release", t)
        self.log.phase = "retreat"
        arm.move_joints(cell.home_q)
        mark("retreat", t)
        if move is None or not move.ok:
            att.reason = f"carry: {reason if move is None else move.reason}"
