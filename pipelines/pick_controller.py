"""The episode's controller: the pick cycle, from a camera frame to a released object.

It runs the belt and steps time through the task (pipelines/belt_line.py), perceives with the
detector and the *calibrated* extrinsics (never the simulator's camera pose), plans with
pipelines/pick_planner.py and drives the arm and gripper. Order, every loop bounded in
simulation steps:

1. **Belt**: the feeder puts the scenario's objects on the belt's upstream end, one every
   ``spacing_m`` of belt travel; with ``belt.stop_at_pick_zone`` the light barrier stops the belt
   when an object reaches the pick zone.
2. **Pick cycle** (belt stopped): camera frame -> detector -> ``perceive`` -> the most downstream
   object in the pick zone -> production IK for the pose above it, joint move, linear descend,
   close, lift; the grasp is checked by the gripper's contacts after the lift, a failed grasp is
   retried ``grasp.retries`` times from a fresh frame; the belt restarts once the object is up;
   carry to the bin of the *detected* class, release, back home.

Ground truth enters decisions in two places, both through the task's ``true_body``: which
detections were already handled (claimed objects are skipped), and which fresh detection a
retry goes for.
"""

from __future__ import annotations

import time

import numpy as np

from app.sim.gripper import FINGERTIP_BEYOND_TCP_M
from pipelines.belt_line import MISS_ALONG_M, BeltLine
from pipelines.metrics import PickRecord
from pipelines.pick_planner import PickPlanner
from pipelines.recorder import EpisodeRecorder

ZONE_BEHIND_M = 0.35  # perceived objects this far upstream of the pick line may still be picked
BELT_CHUNK_STEPS = 6  # while the belt runs, time passes in chunks this long (the barrier acts every step)
RELEASE_SETTLE_STEPS = 120  # after the last release, before the bins are read
MAX_TCP_LAG_M = 0.005  # TCP distance from the grasp pose after the descend (no settling waited for)


class PickController:
    """Runs the line until every object is handled or ``time_limit_s`` (simulated) has passed.
    ``detector``: ``detect(frame) -> list[Detection]``; ``T_base_cam``: the calibrated camera
    pose (4, 4); ``log``: the recorder it reports to."""

    def __init__(self, scenario, line: BeltLine, detector, T_base_cam: np.ndarray, log: EpisodeRecorder):
        self.scenario = scenario
        self.line = line
        self.detector = detector
        self.T_base_cam = T_base_cam
        self.log = log
        self.planner = PickPlanner(line, scenario.grasp)

    def run(self) -> dict:
        s, world = self.scenario, self.line
        limit = world.steps + int(round(s.time_limit_s / world.config.time_step_s))
        self.log.phase = "belt running"
        world.start_belt()
        while world.steps < limit:
            self._record_passed()
            if world.fed_all and not world.on_belt():
                break
            if not world.belt_running or (not s.belt.stop_at_pick_zone and self._in_zone()):
                self._cycle()
                if not world.belt_running:
                    world.start_belt()
                self.log.phase = "belt running"
            else:
                world.step(BELT_CHUNK_STEPS)
        self._record_passed()
        world.step(RELEASE_SETTLE_STEPS)
        for body in world.on_belt():  # still on the belt at the time limit
            self.log.picks.append(world.record(len(self.log.picks), body, outcome="missed", reason="time limit"))
        world.score_bins(self.log.picks)
        return self.log.write(world, final=True)

    def _in_zone(self) -> bool:
        return any(self.line.along(b)[0] >= 0.0 for b in self.line.on_belt())

    def _record_passed(self) -> None:
        world, picks = self.line, self.log.picks
        recorded = {p.body for p in picks}
        for body in world.passed:
            if body not in recorded:
                picks.append(world.record(len(picks), body, outcome="missed", reason="passed the pick zone"))
                recorded.add(body)
        world.passed.clear()

    def _perceive(self):
        from pipelines.perception import perceive

        world = self.line
        self.log.phase = "perceive"
        frame = world.camera.render(world.steps)
        detections = self.detector.detect(frame)
        perceived = perceive(detections, frame.depth_m, frame.K, self.T_base_cam, far_m=world.camera.config.far_m)
        self.log.overlay = list(detections)
        zone = []
        for obj in perceived:
            rel = obj.grasp.T_base_tcp[:3, 3] - world.conveyor.pick_point
            along = float(rel @ world.conveyor.direction)
            across = float(rel @ world.conveyor.lateral)
            if -ZONE_BEHIND_M <= along <= MISS_ALONG_M and abs(across) <= world.conveyor.config.width_m / 2:
                zone.append((along, obj))
        zone.sort(key=lambda t: -t[0])  # most downstream first
        return [obj for _, obj in zone]

    def _cycle(self) -> None:
        world, g = self.line, self.scenario.grasp
        start_step, start_wall = world.steps, time.perf_counter()
        phases: dict[str, float] = {}

        def mark(name: str, since: int) -> int:
            phases[name] = phases.get(name, 0.0) + (world.steps - since) * world.config.time_step_s
            return world.steps

        trigger = world.barrier_body
        candidates = [(world.true_body(o.grasp.T_base_tcp[:2, 3]), o) for o in self._perceive()]
        # What was given up on stays visible; the next object is the most downstream of the rest.
        candidates = [(b, o) for b, o in candidates if b not in world.claimed]
        body, obj = candidates[0] if candidates else (None, None)
        if body is None:
            stuck = trigger if trigger is not None else next(iter(world.on_belt()), None)
            if stuck is not None:
                world.claimed.add(stuck)
                self.log.add(world, world.record(len(self.log.picks), stuck, outcome="not_detected",
                                                 reason="no detection in the zone", start_s_sim=world.time_s))
            self.log.overlay = []
            return
        world.claimed.add(body)
        rec = world.record(len(self.log.picks), body, class_name=obj.class_name, score=obj.score,
                           start_s_sim=world.time_s)
        held = None
        for attempt in range(1 + g.retries):
            rec.attempts = attempt + 1
            T = self.planner.grasp_pose(obj)
            rec.grasp_width_m = float(obj.grasp.width_m)
            rec.grasp_error_m = world.grasp_error_m(body, T)
            held, reason = self._grasp(T, obj.grasp, rec, mark)
            if held is not None:
                break
            rec.reason = reason
            self.log.phase = "retry" if attempt < g.retries else "give up"
            t = world.steps
            world.gripper.open()
            world.arm.move_joints(world.config.arm.home_q)
            mark("retry", t)
            if attempt < g.retries:
                fresh = [o for o in self._perceive() if world.true_body(o.grasp.T_base_tcp[:2, 3]) == body] \
                    if body in world.objects else []
                if not fresh:
                    break
                obj = fresh[0]
        if held is None:
            rec.outcome = "unreachable" if rec.reason.startswith(("IK", "approach", "descend")) else "grasp_failed"
        else:
            rec.reason = "" if held == body else f"held body {held}, not the target {body}"
            world.start_belt()  # the zone is clear once the object is up
            self._place(rec, held, mark)
        self.log.overlay = []
        rec.cycle_s_sim = (world.steps - start_step) * world.config.time_step_s
        rec.cycle_s_wall = time.perf_counter() - start_wall
        rec.phases_s_sim = phases
        self.log.add(world, rec, announce=True)

    def _grasp(self, T: np.ndarray, grasp, rec: PickRecord, mark) -> tuple[int | None, str]:
        """Approach above, descend, close, lift; (held body or None, reason)."""
        g = self.scenario.grasp
        top_z_m = grasp.top_z_m
        world = self.line
        arm, gripper = world.arm, world.gripper
        self.log.phase = "approach"
        t = world.steps
        T, T_above, q_above = self.planner.plan_grasp(T, grasp, rec)
        if T is None:
            return None, "IK: no collision-free solution for the grasp (any jaw direction)"
        rec.grasp_T_base_tcp = T.tolist()
        gripper.open()
        move = arm.move_joints(q_above, settle=False)
        t = mark("approach", t)
        if not move.ok:
            return None, f"approach: {move.reason}"
        self.log.phase = "descend"
        move = arm.move_linear(T, speed_mps=g.descend_speed_mps, settle=False)
        t = mark("descend", t)
        if not move.ok:
            return None, f"descend: {move.reason}"
        lag = float(np.linalg.norm(arm.tcp_pose()[:3, 3] - T[:3, 3]))
        if lag > MAX_TCP_LAG_M:
            return None, f"descend: the TCP is {1000 * lag:.1f} mm from the grasp pose (blocked)"
        self.log.phase = "close"
        gripper.close(g.force_n)
        t = mark("close", t)
        self.log.phase = "lift"
        T_lift = T.copy()
        T_lift[2, 3] = max(T[2, 3] + g.lift_height_m, top_z_m + FINGERTIP_BEYOND_TCP_M + g.approach_height_m)
        move = arm.move_linear(T_lift, speed_mps=g.descend_speed_mps, settle=False)
        mark("lift", t)
        held = gripper.held_body()
        if held is None:
            return None, "grasp check: nothing between the fingers after the lift"
        if not move.ok:
            return None, f"lift: {move.reason}"
        return held, ""

    def _place(self, rec: PickRecord, held: int, mark) -> None:
        world = self.line
        arm, gripper = world.arm, world.gripper
        self.log.phase = f"carry to bin {rec.class_name}"
        t = world.steps
        target = world.bins.get(rec.class_name)
        if target is None:  # a detector class without a bin: the first bin collects it
            target = next(iter(world.bins.values()))
        q_drop, reason = self.planner.carry_goal(target.drop_point)
        world.carrying = held
        try:
            move = arm.follow(self.planner.carry_path(arm.target, q_drop), settle=False) if q_drop is not None else None
        finally:
            world.carrying = None
        t = mark("carry", t)
        self.log.phase = "release"
        gripper.open()
        t = mark("release", t)
        self.log.phase = "retreat"
        arm.move_joints(world.config.arm.home_q)
        mark("retreat", t)
        world.score_placement(rec, held)
        if move is None or not move.ok:
            rec.reason = f"carry: {reason if move is None else move.reason}"
