"""Jerk-limited joint motions between the belt and the bins, shared by both belt modes.

A carry from the lift to a bin is two Ruckig moves (app.sim.online_trajectory): axis 1 alone
turns the held object off the belt at its lifted height, to ``q_clear`` (CARRY_BELT_MARGIN_M
beyond the belt's edge), arriving at the speed the rest of the carry needs; then every axis goes
on to rest at the drop. Both moves stay within the axes' speed, acceleration and jerk limits, so
the held object is not shaken out of the fingers (the quintic time scaling of
PickPlanner.carry_path bounds speed alone; its fallback role is kept).
"""

from __future__ import annotations

import numpy as np

from app.sim.online_trajectory import MotionPlanningError, state_to_state
from app.sim.trajectory import JointPath
from pipelines.pick_planner import CARRY_BELT_MARGIN_M

CARRY_DIP_M = 0.02  # a carry may lower the TCP this much below the lift while over the belt
# The carry passes the belt's edge at this share of the mean speed the rest of it needs: a
# faster pass lowers the object more before it is clear.
CLEAR_SPEED_SHARE = 1.5
HIGH_CHECK_STRIDE = 4  # a path's TCP height over the belt checked every this many samples
# A joint-space move between the bins and the belt is not straight in space: swinging from a low,
# far drop towards the belt, the forearm can sweep into the belt's frame and stay pinned there
# (seen: an arm blocked against the belt for the rest of an episode, every grasp then empty).
# Every move the tracking cycle plans is checked against the static scenery at this interval,
# with this margin.
SCENERY_CHECK_S = 0.05
SCENERY_MARGIN_M = 0.01
# How far off the belt axis 1 turns the TCP before a carry reaches down for the bin, tried in turn.
CLEAR_MARGINS_M = (CARRY_BELT_MARGIN_M, 2 * CARRY_BELT_MARGIN_M, 3 * CARRY_BELT_MARGIN_M)


class CarryMotion:
    """Motions of ``cell``'s arm within ``limits`` (app.sim.online_trajectory.axis_limits)."""

    def __init__(self, cell, limits):
        self.cell = cell
        self.limits = limits

    def carry(self, q, qd, q_drop) -> JointPath | None:
        """From (q, qd) (the lift, moving or at rest) to rest at ``q_drop`` (module docstring).
        Where the second move would bring the arm into the scenery (the elbow over the belt's
        edge as the arm reaches down for a bin behind it), axis 1 first turns the TCP further off
        the belt (CLEAR_MARGINS_M), then the whole way at the lift's arm shape (measured, default
        cell, 60 carries: 56 clear at the first margin, 2 further off, 2 turned the whole way).
        Where every such carry touches the scenery, the first of them (the elbow grazing the
        belt's edge, which the physics pushes past; the stop-and-go carry path the controller
        falls back to on None shook held cylinders out). None when a move would lower the object
        over the belt by more than CARRY_DIP_M, or when no such pair of moves exists."""
        first = None
        for margin in (*CLEAR_MARGINS_M, None):
            if margin is None:  # axis 1 turned the whole way at the lift's shape
                q_clear = np.array(q, dtype=float)
                q_clear[0] = q_drop[0]
            else:
                q_clear = self.off_belt(q, q_drop[0] - q[0], margin)
            path = None if q_clear is None else self._carry(q, qd, q_clear, q_drop)
            if path is not None and not self.collides(path):
                return path
            first = path if first is None else first
        return first

    def to_rest(self, q, qd, q_goal) -> JointPath | None:
        """From (q, qd) to rest at ``q_goal``: one jerk-limited move, or, where that sweeps into
        the scenery, two (the goal's arm shape taken on first, then axis 1 alone); None when
        Ruckig finds no motion."""
        dt = self.cell.time_step_s
        zero = np.zeros_like(q)
        try:
            path = state_to_state(q, qd, q_goal, zero, self.limits, dt)
            if self.collides(path):
                q_via = self.reshaped(q, q_goal)[0]
                path = state_to_state(q, qd, q_via, zero, self.limits, dt).then(
                    state_to_state(q_via, zero, q_goal, zero, self.limits, dt))
        except MotionPlanningError:
            return None
        return path

    def move_to_rest(self, q_goal) -> None:
        """The arm from its commanded state to rest at ``q_goal`` (:meth:`to_rest`), else by its
        own joint move; not waited on to settle."""
        arm = self.cell.arm
        path = self.to_rest(arm.target.copy(), arm.target_velocity.copy(), q_goal)
        if path is None:
            arm.move_joints(q_goal, settle=False)
        else:
            arm.follow(path, settle=False)

    def _carry(self, q, qd, q_clear, q_drop) -> JointPath | None:
        chain, dt = self.cell.chain, self.cell.time_step_s
        try:
            rest = state_to_state(q_clear, np.zeros_like(q), q_drop, np.zeros_like(q), self.limits, dt)
            qd_clear = self.pass_speed(q_clear, q_drop, rest.duration_s)
            first = state_to_state(q, qd, q_clear, qd_clear, self.limits, dt)
            second = state_to_state(q_clear, qd_clear, q_drop, np.zeros_like(q), self.limits, dt)
        except MotionPlanningError:
            return None
        min_z = chain.forward(q)[2, 3] - CARRY_DIP_M
        if not (self.stays_high(first, min_z) and self.stays_high(second, min_z)):
            return None
        return first.then(second)

    def collides(self, path) -> bool:
        """Whether ``path`` brings the arm within SCENERY_MARGIN_M of the static scenery (sampled
        every SCENERY_CHECK_S, and its end)."""
        stride = max(1, int(round(SCENERY_CHECK_S / self.cell.time_step_s)))
        samples = path.positions[stride::stride]
        if len(path.positions):
            samples = np.vstack([samples, path.positions[-1:]])
        return self.cell.path_collides(samples, SCENERY_MARGIN_M)

    @staticmethod
    def reshaped(q_from, q_to):
        """A waypoint at rest for a move that must not sweep low: ``q_to``'s arm shape (axes 2-6)
        taken on first where the arm is, then axis 1 alone turns to ``q_to``."""
        q = np.array(q_to, dtype=float)
        q[0] = q_from[0]
        return q, np.zeros_like(q)

    def beside_belt(self, q_from, q_to):
        """A waypoint for moves onto the belt from off it: ``q_to`` with axis 1 turned back towards
        ``q_from`` until the TCP is CARRY_BELT_MARGIN_M off the belt, at ``q_to``'s height, passed
        at the speed the rest needs; None when ``q_from`` already has the TCP over the belt."""
        q_clear = self.off_belt(q_to, q_from[0] - q_to[0])
        if q_clear is None or self.cell.belt.over(self.cell.chain.forward(q_from)[:3, 3], CARRY_BELT_MARGIN_M):
            return None
        try:
            rest = state_to_state(q_clear, np.zeros_like(q_to), q_to, np.zeros_like(q_to), self.limits,
                                  self.cell.time_step_s)
        except MotionPlanningError:
            return None
        return q_clear, self.pass_speed(q_clear, q_to, rest.duration_s)

    def off_belt(self, q, turn: float, margin_m: float = CARRY_BELT_MARGIN_M):
        """``q`` with axis 1 turned by the smallest part of ``turn`` that takes the TCP ``margin_m``
        off the belt."""
        for s in np.linspace(0.0, 1.0, 97):
            trial = np.array(q, dtype=float)
            trial[0] += s * turn
            if not self.cell.belt.over(self.cell.chain.forward(trial)[:3, 3], margin_m):
                return trial
        return None

    def pass_speed(self, q_a, q_b, duration_s: float) -> np.ndarray:
        return np.clip(CLEAR_SPEED_SHARE * (q_b - q_a) / max(duration_s, self.cell.time_step_s),
                       -0.9 * self.limits[0], 0.9 * self.limits[0])

    def stays_high(self, path, min_z_m: float) -> bool:
        """Whether the TCP stays above ``min_z_m`` wherever the path takes it over the belt."""
        for q in path.positions[::HIGH_CHECK_STRIDE]:
            p = self.cell.chain.forward(q)[:3, 3]
            if self.cell.belt.over(p, CARRY_BELT_MARGIN_M) and p[2] < min_z_m:
                return False
        return True
