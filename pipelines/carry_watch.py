"""The tracking cycle's carry, and frames during it for a camera that sees too little of the belt.

The carry (:meth:`CarryWatch._carry`): a Ruckig move from the moving lift to rest over the bin of
the detected class (pipelines/carry_motion.py), or, where that sweeps into the scenery, a stop and
the stop-and-go cycle's carry path; where the bin's place cannot be reached from the lift, a stop,
back over the pick line, and the carry from there. Then the release.

The tracking cycle takes a frame after each release. An object that comes into view just after
a frame is first seen at the next; it is lost when the belt carries it past the end of the
reachable window before the arm can have followed it. Where the belt could travel further than
the camera sees upstream of the window's end (``view_start_m`` to the nearest window end) from
one frame to the end of the follow after the next, the belt may run only as far as leaves every
object that came into view since the last frame catchable: it stops there, and the next frame
comes as soon as the arm and the object it holds have left the belt's outline in the image
(pipelines/arm_view.py), during the carry, where the cycle decides the belt again.

A mixin of :class:`~pipelines.tracking_controller.TrackingController`: it uses the controller's
cell, planner, motion checks, view, tracks' frame (``observe``), belt decision
(``_hold_the_line``, pipelines/belt_window.py), running mean intercept time and the two measures
``_follow_s`` and ``_nearest_window_end``.
"""

from __future__ import annotations

import numpy as np

from app.sim.online_trajectory import MotionPlanningError, state_to_state
from app.sim.trajectory import JointPath
from pipelines.arm_view import belt_outline_px, first_clear_of_belt, view_start_m
from pipelines.pick_controller import IN_VIEW_MARGIN_PX, RELEASE_CLEAR_M, ZONE_AHEAD_M


class CarryWatch:
    def _take_frame(self) -> None:
        self.frame_time_s = self.cell.time_s
        self.frame_travel_m, self.view_changed = self.observe(), False

    def _follow_watching(self, path: JointPath) -> None:
        """Follow the carry ``path`` with the belt stopped where it must be (module docstring)
        and a frame as soon as the arm has left the belt in the image."""
        cell = self.cell
        left_m = self._belt_left_m(path.duration_s) if self.view is not None and cell.belt_running else None
        if left_m is None:
            cell.arm.follow(path, settle=False)
            return
        K = self.view[0]
        outline = belt_outline_px(cell.belt, K, cell.T_cam_base, self.track_from_m, ZONE_AHEAD_M)
        clear = first_clear_of_belt(cell.chain, path.positions, K, cell.T_cam_base, outline)
        frame_at = path.steps if clear is None else clear  # no frame before the release: at its end
        stop_at = min(frame_at, max(0, int(left_m / cell.belt.speed_mps / cell.time_step_s)))
        self._follow_part(path, 0, stop_at)
        if stop_at < frame_at:
            cell.belt_stop()  # an object that came into view since the last frame stays catchable
        self._follow_part(path, stop_at, frame_at)
        if clear is None:
            return
        phase = self.log.phase
        self._take_frame()
        self.log.phase = phase
        self.log.carry_frames += 1
        self._hold_the_line((path.steps - clear) * cell.time_step_s + self.intercept_s)
        self._follow_part(path, clear, path.steps)

    def _follow_part(self, path: JointPath, start: int, stop: int) -> None:
        if stop > start:
            self.cell.arm.follow(JointPath(path.positions[start:stop], path.velocities[start:stop],
                                           path.time_step_s), settle=False)

    def _belt_left_m(self, carry_s: float) -> float | None:
        """How far [m] the belt may still run before the next frame, for an object that came into
        view just after the last one to be caught after it; None when it may run on (the belt's
        set speed over the time since the last frame, the carry ``carry_s``, the intercept and a
        follow covers less than the camera sees upstream of the window: no encoder read)."""
        cell = self.cell
        if self.view_start_m is None:
            K, size = self.view
            self.view_start_m = view_start_m(cell.belt, K, size, cell.T_cam_base, self.track_from_m,
                                             IN_VIEW_MARGIN_PX)
        span = self._nearest_window_end() - self.view_start_m
        if not np.isfinite(span):
            return None  # no window the camera sees upstream of
        v = cell.belt.speed_mps
        ahead = v * (self.intercept_s + self._follow_s())  # after the next frame
        if v * (cell.time_s - self.frame_time_s + carry_s) + ahead <= span:
            return None
        travel, _ = cell.encoder.read()
        return span - ahead - (travel - self.frame_travel_m)

    # -- the carry itself ---------------------------------------------------------------------------
    def _carry(self, att, phases) -> None:
        cell = self.cell
        t = cell.time_s
        self.log.phase = f"carry to bin {att.class_name}"
        drop, att.target_bin = self.drop_point(att.class_name, self.released_grasp)
        q_drop, reason = self.planner.carry_goal(drop)
        if q_drop is None:  # not from here: stop, back over the pick line at this height, and again from there
            self._stop()
            q_back = self._over_pick_line()
            if q_back is not None:
                self.motion.move_to_rest(q_back)
                q_drop, reason = self.planner.carry_goal(drop)
        if q_drop is None:
            att.result, att.reason = "lost", f"carry: {reason}"
            cell.gripper_open()
            return
        path = self.motion.carry(*self._state(), q_drop)
        if path is None:  # stop, then the quintic carry path (axis 1 first, then down)
            self._stop()
            path = self.planner.carry_path(cell.arm.target, q_drop)
        self._follow_watching(path)
        self._come_to_rest()
        phases["carry"], t = cell.time_s - t, cell.time_s
        self.log.phase = "release"
        att.result = "released" if self.holding() else "lost"
        self.release_opening_m = min(cell.gripper_travel_m, self.jaw_opening(self.released_grasp))
        cell.gripper_open(self.release_opening_m, clear_m=RELEASE_CLEAR_M)
        att.released_s_sim = self.released_at_s = cell.time_s
        phases["release"] = cell.time_s - t
        self.arm_in_view = False

    def planned_carry(self, q_drop):
        return self.motion.carry(*self._state(), q_drop)

    def _stop(self) -> None:
        """Bring the moving arm to rest, about where a full stop ends."""
        cell = self.cell
        q, qd = self._state()
        if not np.any(qd):
            return
        q_stop = q + 0.5 * qd * cell.arm.config.acceleration_time_s
        try:
            cell.arm.follow(state_to_state(q, qd, q_stop, np.zeros_like(q), self.limits, cell.time_step_s),
                            settle=False)
        except MotionPlanningError:
            cell.arm.settle()

    def _over_pick_line(self):
        """Joints with the TCP moved back over the pick line at its height and orientation (where
        the stop-and-go cycle lifts), by IK from the current target; None when unreachable."""
        cell = self.cell
        T = cell.chain.forward(cell.arm.target)
        T[:3, 3] -= cell.belt.along(T[:3, 3]) * cell.belt.direction
        result = cell.arm.solver.solve(T, cell.arm.target)
        return result.q if result.success else None
