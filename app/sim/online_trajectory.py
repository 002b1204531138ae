"""Time-optimal, jerk-limited joint motion between two states (position *and* velocity), by Ruckig.

What a pick from a moving belt needs: the arm leaves the bin at rest and must arrive above the
object already moving at the belt's velocity (joint velocity J⁺ · v_belt), and it leaves the
belt with the object at that velocity. Ruckig (Berscheid & Kröger 2021) computes the
time-optimal motion under per-axis velocity, acceleration and jerk limits, every axis
synchronised to arrive together; :func:`state_to_state` samples it at the physics time step as
a :class:`~app.sim.trajectory.JointPath`.
"""

from __future__ import annotations

import numpy as np

from app.sim.trajectory import JointPath


class MotionPlanningError(RuntimeError):
    """Ruckig found no motion for the given states and limits (a result for the caller to handle)."""


def axis_limits(velocity_rad_s, acceleration_time_s: float, jerk_time_s: float,
                speed_fraction: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(velocity, acceleration, jerk) limits per axis: ``speed_fraction`` of the rated speed, an
    acceleration that reaches it from rest in ``acceleration_time_s`` [s], and a jerk that
    builds that acceleration in ``jerk_time_s`` [s]."""
    v = np.asarray(velocity_rad_s, dtype=float) * float(speed_fraction)
    a = v / float(acceleration_time_s)
    return v, a, a / float(jerk_time_s)


def state_to_state(q0, qd0, q1, qd1, limits: tuple[np.ndarray, np.ndarray, np.ndarray], dt_s: float,
                   min_duration_s: float = 0.0) -> JointPath:
    """The time-optimal path from (q0, qd0) at zero acceleration to (q1, qd1) at zero
    acceleration (n,) [rad], [rad/s], sampled every ``dt_s``; its last sample is exactly (q1, qd1).
    The start velocity is clipped to the limits (a measured overshoot of rounding size);
    MotionPlanningError when the target velocity exceeds them or Ruckig finds no motion."""
    from ruckig import InputParameter, Result, Ruckig, Trajectory

    q0, qd0, q1, qd1 = (np.asarray(v, dtype=float) for v in (q0, qd0, q1, qd1))
    vmax, amax, jmax = limits
    n = q0.size
    if np.any(np.abs(qd1) > vmax):
        raise MotionPlanningError(f"state_to_state: a target velocity beyond the axis limits ({np.abs(qd1).max():.3f} "
                                  f"rad/s, limits from {vmax.min():.3f} rad/s)")
    qd0 = np.clip(qd0, -vmax, vmax)
    inp = InputParameter(n)
    inp.current_position, inp.current_velocity, inp.current_acceleration = list(q0), list(qd0), [0.0] * n
    inp.target_position, inp.target_velocity, inp.target_acceleration = list(q1), list(qd1), [0.0] * n
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = list(vmax), list(amax), list(jmax)
    if min_duration_s > 0:
        inp.minimum_duration = float(min_duration_s)
    trajectory = Trajectory(n)
    try:
        result = Ruckig(n).calculate(inp, trajectory)
    except (RuntimeError, ValueError) as exc:  # the binding raises on codes it has no name for
        raise MotionPlanningError(f"state_to_state: Ruckig could not plan the motion ({exc})") from None
    if result not in (Result.Working, Result.Finished):
        raise MotionPlanningError(f"state_to_state: Ruckig could not plan the motion ({result})")
    steps = max(1, int(np.ceil(trajectory.duration / dt_s)))
    positions, velocities = np.empty((steps, n)), np.empty((steps, n))
    for k in range(steps):
        p, v, _ = trajectory.at_time(min((k + 1) * dt_s, trajectory.duration))
        positions[k], velocities[k] = p, v
    positions[-1], velocities[-1] = q1, qd1
    return JointPath(positions, velocities, dt_s)


def duration_s(q0, qd0, q1, qd1, limits, dt_s: float) -> float:
    """How long :func:`state_to_state` takes [s] (whole steps)."""
    return state_to_state(q0, qd0, q1, qd1, limits, dt_s).steps * dt_s
