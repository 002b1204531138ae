"""Time-parametrised paths in pure numpy: joint moves within axis speed limits, Cartesian lines.

Every path is sampled at the simulator's fixed time step, so its length in steps is known before
it runs (no loop waits on a condition without a bound).

The time scaling is the quintic s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5: zero speed and
acceleration at both ends, peak ds/dt = 15 / (8 T). A move of duration T along a path whose
joint i travels dq_i/ds therefore peaks at 15/8 |dq_i/ds| / T, which fixes the shortest T that
keeps every axis within its limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

QUINTIC_PEAK = 15.0 / 8.0  # max of ds/dtau for the quintic time scaling
MIN_DURATION_S = 0.05


def quintic(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """s(tau) and ds/dtau for tau in [0, 1]."""
    t = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    return t ** 3 * (10.0 - 15.0 * t + 6.0 * t * t), 30.0 * t * t * (1.0 - t) ** 2


@dataclass(frozen=True)
class JointPath:
    """Joint targets sampled every ``time_step_s``: positions and velocities (steps, n) [rad], [rad/s]."""

    positions: np.ndarray
    velocities: np.ndarray
    time_step_s: float

    @property
    def steps(self) -> int:
        return int(self.positions.shape[0])

    @property
    def duration_s(self) -> float:
        return self.steps * self.time_step_s

    def then(self, other: JointPath) -> JointPath:
        """This path followed by ``other`` (same time step)."""
        return JointPath(np.vstack([self.positions, other.positions]),
                         np.vstack([self.velocities, other.velocities]), self.time_step_s)


def joint_move_duration(q_start, q_goal, velocity_limits, speed_fraction: float = 1.0) -> float:
    """Shortest quintic duration [s] from q_start to q_goal with every axis within its speed limit."""
    dq = np.abs(np.asarray(q_goal, dtype=float) - np.asarray(q_start, dtype=float))
    limits = speed_fraction * np.asarray(velocity_limits, dtype=float)
    return max(MIN_DURATION_S, float(np.max(QUINTIC_PEAK * dq / limits)))


def joint_move(q_start, q_goal, velocity_limits, time_step_s: float, speed_fraction: float = 1.0) -> JointPath:
    """A straight joint-space move, quintic in time, as fast as the slowest axis allows."""
    q0 = np.asarray(q_start, dtype=float)
    q1 = np.asarray(q_goal, dtype=float)
    duration = joint_move_duration(q0, q1, velocity_limits, speed_fraction)
    steps = int(np.ceil(duration / time_step_s))
    tau = np.arange(1, steps + 1) / steps
    s, ds = quintic(tau)
    T = steps * time_step_s
    return JointPath(q0 + s[:, None] * (q1 - q0), (ds / T)[:, None] * (q1 - q0), time_step_s)


def waypoint_path(waypoints: np.ndarray, velocity_limits, time_step_s: float, min_duration_s: float = 0.0,
                  speed_fraction: float = 1.0) -> JointPath:
    """Follow joint waypoints (M + 1, n), evenly spaced in the path parameter, with one quintic
    time scaling over the whole path: at least ``min_duration_s`` (e.g. the Cartesian speed
    limit) and long enough for every axis' speed limit on every segment."""
    W = np.asarray(waypoints, dtype=float)
    segments = W.shape[0] - 1
    if segments < 1:
        raise ValueError(f"waypoint_path: got {W.shape[0]} waypoints; expected at least 2")
    dq_ds = np.diff(W, axis=0) * segments  # (M, n): joint rates per unit path parameter
    limits = speed_fraction * np.asarray(velocity_limits, dtype=float)
    duration = max(MIN_DURATION_S, min_duration_s, float(np.max(QUINTIC_PEAK * np.abs(dq_ds) / limits)))
    steps = int(np.ceil(duration / time_step_s))
    T = steps * time_step_s
    s, ds = quintic(np.arange(1, steps + 1) / steps)
    index = np.minimum((s * segments).astype(int), segments - 1)
    frac = s * segments - index
    positions = W[index] + frac[:, None] * (W[index + 1] - W[index])
    velocities = dq_ds[index] * (ds / T)[:, None]
    return JointPath(positions, velocities, time_step_s)


def slerp_rotation(R_start: np.ndarray, R_goal: np.ndarray, s: float) -> np.ndarray:
    """Rotation a fraction s of the way from R_start to R_goal along the geodesic."""
    from scipy.spatial.transform import Rotation

    rel = Rotation.from_matrix(R_start.T @ R_goal).as_rotvec()
    return R_start @ Rotation.from_rotvec(s * rel).as_matrix()


def line_poses(T_start: np.ndarray, T_goal: np.ndarray, spacing_m: float, spacing_rad: float) -> np.ndarray:
    """Poses (M + 1, 4, 4) on the straight line from T_start to T_goal (orientation by slerp),
    no farther apart than ``spacing_m`` in position and ``spacing_rad`` in angle."""
    from app.spatial import angle_between

    distance = float(np.linalg.norm(T_goal[:3, 3] - T_start[:3, 3]))
    angle = angle_between(T_start[:3, :3], T_goal[:3, :3])
    segments = max(1, int(np.ceil(distance / spacing_m)), int(np.ceil(angle / spacing_rad)))
    poses = np.empty((segments + 1, 4, 4))
    for k in range(segments + 1):
        s = k / segments
        poses[k] = np.eye(4)
        poses[k][:3, :3] = slerp_rotation(T_start[:3, :3], T_goal[:3, :3], s)
        poses[k][:3, 3] = (1 - s) * T_start[:3, 3] + s * T_goal[:3, 3]
    return poses
