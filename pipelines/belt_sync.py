"""Motion synchronised with the belt: intercept a moving object, follow it, leave it.

The object's grasp pose moves with the belt: seen at encoder travel ``s0``, it is shifted by
``(s(t) - s0) · direction`` at time t, with the belt's travel extrapolated from one encoder
reading at its measured speed (a constant-speed drive). In the belt's frame the grasp is a
fixed TCP path (descend, dwell while the fingers close, lift); in the base frame each physics
step of it is one IK solve, seeded from the step before, and the joint velocities follow from
consecutive samples. The intercept is the Ruckig motion (app/sim/online_trajectory.py) from the
arm's current state to the first sample of that path *at its velocity*, timed so that the arm
arrives when the path starts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.ik import solve_batch
from app.sim.online_trajectory import MotionPlanningError, state_to_state
from app.sim.trajectory import JointPath

MAX_STEP_JUMP_RAD = 0.05  # between consecutive physics steps: more is an IK branch change
FIRST_STEP_JUMP_RAD = 0.5  # from the seed (the arm's commanded joints) to a path's first sample
MIN_APPROACH_COS = 0.5  # approaches up to 60 deg from straight down
INTERCEPT_ITERATIONS = 5  # arrival time <-> intercept point, until they agree within a step


def smoothstep5(u: np.ndarray) -> np.ndarray:
    """The quintic 0 -> 1 with zero slope and curvature at both ends."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


@dataclass(frozen=True)
class BeltClock:
    """The belt's travel as a function of time: ``travel_m`` at ``time_s``, moving at ``speed_mps``."""

    time_s: float
    travel_m: float
    speed_mps: float

    def travel_at(self, t_s) -> np.ndarray:
        return self.travel_m + self.speed_mps * (np.asarray(t_s, dtype=float) - self.time_s)


class BeltSync:
    """Belt-synchronous joint paths for one cell: ``chain`` and ``solver`` (the arm's model),
    ``direction`` (3,) of the belt, ``dt_s`` the physics step, ``limits`` the Ruckig axis limits."""

    def __init__(self, chain, solver, direction, dt_s: float, limits):
        self.chain = chain
        self.solver = solver
        self.direction = np.asarray(direction, dtype=float)
        self.dt_s = float(dt_s)
        self.limits = limits

    def pose_at(self, T_belt_tcp: np.ndarray, clock: BeltClock, t_s: float, height_m: float = 0.0) -> np.ndarray:
        """The grasp pose (4, 4) in the base frame at time ``t_s``, drawn back along its approach
        axis (the TCP's z) until it is ``height_m`` higher (straight up for a top-down grasp)."""
        T = T_belt_tcp.copy()
        T[:3, 3] += float(clock.travel_at(t_s)) * self.direction
        if height_m:
            T[:3, 3] -= height_m / max(-T[2, 2], MIN_APPROACH_COS) * T[:3, 2]
        return T

    def follow(self, T_belt_tcp, clock: BeltClock, t0_s: float, heights_m: np.ndarray, q_seed) -> JointPath | None:
        """Joint samples at t0 + dt, t0 + 2 dt, ... with the TCP ``heights_m[k]`` above the moving
        grasp pose; velocities from consecutive samples (the last: the belt's motion). None when
        an IK solve fails or jumps (the path leaves the arm's branch)."""
        n = len(heights_m)
        poses = np.array([self.pose_at(T_belt_tcp, clock, t0_s + (k + 1) * self.dt_s, heights_m[min(k, n - 1)])
                          for k in range(n + 1)])
        q_seed = np.asarray(q_seed, dtype=float)
        Q = self._solve_all(poses, q_seed)
        if Q is None:
            Q = self._solve_in_turn(poses, q_seed)
        if Q is None:
            return None
        V = np.diff(Q, axis=0) / self.dt_s
        return JointPath(Q[:n], V, self.dt_s)

    @staticmethod
    def _smooth(Q: np.ndarray, q_seed: np.ndarray) -> bool:
        """Whether joint samples Q stay on the seed's branch: no jump between consecutive samples."""
        steps = np.max(np.abs(np.diff(np.vstack([q_seed, Q]), axis=0)), axis=1)
        return bool(steps[0] <= FIRST_STEP_JUMP_RAD and np.all(steps[1:] <= MAX_STEP_JUMP_RAD))

    def _solve_all(self, poses: np.ndarray, q_seed: np.ndarray) -> np.ndarray | None:
        """Every sample in one batched solve from the seed (the production kernel, no restarts);
        None when one fails or the samples jump (then they are solved in turn)."""
        s = self.solver
        result = solve_batch(self.chain, poses, np.tile(q_seed, (len(poses), 1)), tolerance=s.tolerance,
                             max_iterations=s.max_iterations, attempt_iterations=s.attempt_iterations,
                             damping=s.damping, restarts=0)
        if not np.all(result.success) or not self._smooth(result.q, q_seed):
            return None
        return result.q

    def _solve_in_turn(self, poses: np.ndarray, q_seed: np.ndarray) -> np.ndarray | None:
        """Each sample seeded by the one before (the solver's restarts allowed); None on a failure or jump."""
        Q = np.empty((len(poses), self.chain.dof))
        q = q_seed
        for k, T in enumerate(poses):
            result = self.solver.solve(T, q)
            if not result.success:
                return None
            Q[k] = q = result.q
        return Q if self._smooth(Q, q_seed) else None

    def state_at(self, T_belt_tcp, clock: BeltClock, t_s: float, height_m: float, q_seed):
        """(q, qd) of the arm holding the TCP ``height_m`` above the moving grasp pose at ``t_s``,
        qd moving with the belt (from a sample one step later); None when IK fails."""
        a = self.solver.solve(self.pose_at(T_belt_tcp, clock, t_s, height_m), q_seed)
        if not a.success:
            return None
        b = self.solver.solve(self.pose_at(T_belt_tcp, clock, t_s + self.dt_s, height_m), a.q)
        if not b.success or np.max(np.abs(b.q - a.q)) > MAX_STEP_JUMP_RAD:
            return None
        return a.q, (b.q - a.q) / self.dt_s

    def intercept(self, q0, qd0, now_s: float, T_belt_tcp, clock: BeltClock, height_m: float, q_seed,
                  earliest_s: float, via=None) -> tuple[JointPath, float, np.ndarray] | None:
        """The Ruckig move from (q0, qd0) now to the arm above the moving grasp pose, arriving at
        the earliest time >= ``earliest_s`` it can; (path, arrival time, q at arrival) or None.
        ``via(q1)``: an optional waypoint on the way to q1, ``(q_via, qd_via)`` or None (the move
        then goes through it, e.g. beside the belt at the approach height)."""
        try:
            return self._intercept(q0, qd0, now_s, T_belt_tcp, clock, height_m, q_seed, earliest_s, via)
        except MotionPlanningError:
            return None

    def _intercept(self, q0, qd0, now_s, T_belt_tcp, clock, height_m, q_seed, earliest_s, via):
        t_arrive = max(earliest_s, now_s + self.dt_s)
        for _ in range(INTERCEPT_ITERATIONS):
            state = self.state_at(T_belt_tcp, clock, t_arrive, height_m, q_seed)
            if state is None or np.any(np.abs(state[1]) > self.limits[0]):
                return None
            q1, qd1 = state
            waypoint = via(q1) if via is not None else None
            first = None if waypoint is None else state_to_state(q0, qd0, *waypoint, self.limits, self.dt_s)
            start = (q0, qd0) if waypoint is None else waypoint
            last = state_to_state(*start, q1, qd1, self.limits, self.dt_s)
            fastest = now_s + last.duration_s + (0.0 if first is None else first.duration_s)
            if fastest <= t_arrive + 0.5 * self.dt_s:
                break
            t_arrive = fastest
        else:
            return None
        steps = int(round((t_arrive - now_s) / self.dt_s)) - (0 if first is None else first.steps)
        if steps > last.steps:  # early: stretch the last move to arrive exactly on time
            last = state_to_state(*start, q1, qd1, self.limits, self.dt_s, min_duration_s=steps * self.dt_s)
        path = last if first is None else first.then(last)
        return path, now_s + path.duration_s, q1
