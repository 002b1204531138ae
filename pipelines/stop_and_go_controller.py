"""The stop-and-go cycle: the light barrier at the pick line stops the belt for each pick.

The barrier stops the belt (the drive's interlock); with the belt stopped: a frame, the most
downstream open track in the zone, a jerk-limited move above it (the moves to and from home are
Ruckig's too, pipelines/carry_motion.py: a quintic swing bounded in speed alone overshoots by up
to 30 cm, the fingers striking the belt beside the object), a linear descend, close, lift; the
grasp is checked by the finger opening after the lift and retried ``grasp.retries`` times from a
fresh frame; the belt restarts once the object is up; carry to the bin of the detected class
(pipelines/carry_motion.py), release, home. With the barrier blocked and no track ready, a
second frame is taken at SECOND_LOOK_SCORE (the detector's score threshold lowered for that
frame: an object lying flat that the detector is unsure of); with still nothing graspable there
the belt restarts with the barrier muted.
"""

from __future__ import annotations

import time

import numpy as np

from app.sim.gripper import FINGERTIP_BEYOND_TCP_M
from pipelines.metrics import Attempt
from pipelines.pick_controller import RELEASE_CLEAR_M, ZONE_AHEAD_M, LineController

BELT_CHUNK_STEPS = 6  # while the belt runs, time passes in chunks this long
MAX_TCP_LAG_M = 0.005  # TCP distance from the grasp pose after the descend (no settling waited for)
BARRIER_MUTE_M = 0.15  # belt travel the barrier ignores after a restart past an object given up on
SECOND_LOOK_SCORE = 0.25  # the detections' score threshold when the barrier is blocked and no track is ready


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
        self.tracks.forget_passed(travel, ZONE_AHEAD_M, belt.pick_point)
        candidates = self._candidates(travel)
        if not candidates and self.cell.barrier_blocked():
            # Something stands at the barrier that no track explains: a second look at the frame
            # with a lower score threshold (an object lying flat, seen at an angle the detector
            # is unsure of).
            self.observe(min_score=SECOND_LOOK_SCORE)
            candidates = self._candidates(travel)
        if not candidates:
            self.cell.belt_start(mute_m=BARRIER_MUTE_M if self.cell.barrier_blocked() else 0.0)
            return
        self._cycle(candidates[0])  # a belt stopped again meanwhile holds the next object: the next act's

    def _candidates(self, travel_m: float) -> list:
        """The ready tracks, most downstream first."""
        belt = self.cell.belt
        return sorted(self.tracks.ready_tracks(), key=lambda t: -belt.along(t.T_base_tcp(travel_m)[:3, 3]))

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
            T = track.T_base_tcp(travel)
            att.grasp_width_m = float(track.grasp.width_m)
            held, att.reason = self._grasp(T, track.grasp, track.planned, att, mark)
            if held:
                break
            self.log.phase = "retry" if attempt < g.retries else "give up"
            t = cell.time_s
            cell.gripper_open()
            self.motion.move_to_rest(cell.home_q)
            cell.arm.settle()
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
            self.tracks.doubt_neighbours(track)
            cell.belt_start()  # the zone is clear once the object is up
            self.released_grasp = track.grasp
            self._place(att, mark)
        self.finish(att, start_wall, phases)

    def _grasp(self, T: np.ndarray, grasp, planned, att: Attempt, mark) -> tuple[bool, str]:
        """Approach above, descend, close, lift the object perceived with its top-down grasp at
        ``T`` (and ``planned`` grasps, PickPlanner.plan); (holding, reason)."""
        g = self.scenario.grasp
        cell = self.cell
        arm = cell.arm
        self.log.phase = "approach"
        t = cell.time_s
        T, T_above, q_above = self.planner.plan(T, grasp, planned, att)
        if T is None:
            return False, "IK: no collision-free solution for the grasp (any jaw direction)"
        att.grasp_T_base_tcp = T.tolist()
        cell.gripper_preset(self.approach_opening(att, self.jaw_opening(grasp)))  # fingers move while the arm does
        self.motion.move_to_rest(q_above)
        t = mark("approach", t)
        self.log.phase = "descend"
        move = arm.move_linear(T, speed_mps=g.descend_speed_mps, settle=False)
        t = mark("descend", t)
        if not move.ok:
            return False, f"descend: {move.reason}"
        lag = float(np.linalg.norm(cell.chain.forward(arm.q())[:3, 3] - T[:3, 3]))
        if lag > MAX_TCP_LAG_M:
            return False, f"descend: the TCP is {1000 * lag:.1f} mm from the grasp pose (blocked)"
        self.log.phase = "close"
        cell.gripper_close(self.grip_force(att))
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

    def planned_carry(self, q_drop):
        """The carry from the lift at rest: jerk-limited (pipelines/carry_motion.py), else the
        quintic carry path."""
        q = self.cell.arm.target
        path = self.motion.carry(q, np.zeros_like(q), q_drop)
        return path if path is not None else self.planner.carry_path(q, q_drop)

    def _place(self, att: Attempt, mark) -> None:
        cell = self.cell
        arm = cell.arm
        self.log.phase = f"carry to bin {att.class_name}"
        t = cell.time_s
        drop, att.target_bin = self.drop_point(att.class_name, self.released_grasp)
        q_drop, reason = self.planner.carry_goal(drop)
        move = arm.follow(self.planned_carry(q_drop), settle=False) if q_drop is not None else None
        self._come_to_rest()
        t = mark("carry", t)
        self.log.phase = "release"
        att.result = "released" if self.holding() else "lost"
        cell.gripper_open(clear_m=RELEASE_CLEAR_M)
        att.released_s_sim = cell.time_s
        t = mark("release", t)
        self.log.phase = "retreat"
        self.motion.move_to_rest(cell.home_q)
        arm.settle()
        mark("retreat", t)
        if move is None or not move.ok:
            att.reason = f"carry: {reason if move is None else move.reason}"
