"""The arm under position control: joint moves within the axis speed limits, straight Cartesian
lines through IK waypoints, and bounded settling.

Every motion is a :class:`~app.sim.trajectory.JointPath` sampled at the physics time step: each
step sets the n motors' position and velocity targets (force-limited by the URDF's efforts)
and advances the world one step. Nothing waits on wall time; settling waits at most
``ArmConfig.max_settle_steps``. Failures (IK, a joint jump between waypoints, no settling) are
results, not exceptions.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from app.ik import ProductionSolver
from app.kinematics import Chain
from app.sim.client import BulletClient
from app.sim.config import ArmConfig
from app.sim.trajectory import JointPath, joint_move, line_poses, waypoint_path
from app.spatial import angle_between

LIMIT_SLACK_RAD = 1e-9  # solvers clamp to the limits; allow their rounding


def top_down_pose(point_m, yaw_rad: float = 0.0) -> np.ndarray:
    """T_base_tcp with the TCP at ``point_m`` (3,) [m] and the approach axis (tcp z) pointing down;
    ``yaw_rad`` turns the jaw direction (tcp y) about the vertical, 0 = jaws along the base's -y."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    T = np.eye(4)
    T[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = np.asarray(point_m, dtype=float)
    return T


@dataclass(frozen=True)
class MoveResult:
    """How a move ended. ok: reached and settled; reason: why not ('' when ok); steps: physics
    steps used (path and settling); q: measured joints at the end (n,) [rad]; position_error_m /
    angle_error_rad: measured TCP against the goal (NaN for joint moves given only q)."""

    ok: bool
    reason: str
    steps: int
    q: np.ndarray
    position_error_m: float = float("nan")
    angle_error_rad: float = float("nan")


class Arm:
    """The n axes of the cell's arm (6 for the IRB 4600, 7 for the iiwa), in chain order.

    chain: the base -> tcp kinematic chain (numpy FK and the production solver's model; its
    joint names pick the motors);
    step: advances the whole world one physics step (belt, spawns, sphere tool included).
    """

    def __init__(self, sim: BulletClient, body: int, chain: Chain, config: ArmConfig,
                 step: Callable[[], None], rng: np.random.Generator):
        self.sim = sim
        self.body = body
        self.chain = chain
        self.config = config
        self._step = step
        index = sim.joint_indices(body)
        self.joints = [index[name] for name in chain.joint_names]
        self.tcp_link = sim.link_index(body, chain.tip_link)
        self.velocity_limits = np.array(chain.velocity, dtype=float)
        info = [sim.p.getJointInfo(body, j, physicsClientId=sim.id) for j in self.joints]
        self.effort_limits = np.array([i[10] for i in info], dtype=float)
        self.solver = ProductionSolver(chain, tolerance=1e-10, rng=rng)
        self.dof = len(self.joints)
        self.target = self.chain.check_q(config.home_q, name="ArmConfig.home_q")
        self.target_velocity = np.zeros(self.dof)

    # -- state ----------------------------------------------------------------------------
    def q(self) -> np.ndarray:
        """Measured joint positions (n,) [rad]."""
        states = self.sim.p.getJointStates(self.body, self.joints, physicsClientId=self.sim.id)
        return np.array([s[0] for s in states])

    def qd(self) -> np.ndarray:
        """Measured joint speeds (n,) [rad/s]."""
        states = self.sim.p.getJointStates(self.body, self.joints, physicsClientId=self.sim.id)
        return np.array([s[1] for s in states])

    def tcp_pose(self) -> np.ndarray:
        """T_base_tcp (4, 4) as PyBullet has it (the world frame is the base frame)."""
        return self.sim.link_pose(self.body, self.tcp_link)

    def reset(self, q) -> None:
        """Teleport to ``q`` at rest and hold it there (initial states, not motion)."""
        q = self.check_limits(q)
        self.sim.set_joint_positions(self.body, self.joints, q)
        self.command(q, np.zeros(self.dof))

    def command(self, q_target, qd_target) -> None:
        """Position-control targets with velocity feed-forward, force-limited."""
        c = self.config
        self.target = np.asarray(q_target, dtype=float)
        self.target_velocity = np.asarray(qd_target, dtype=float)
        self.sim.p.setJointMotorControlArray(
            self.body, self.joints, self.sim.p.POSITION_CONTROL, targetPositions=list(self.target),
            targetVelocities=list(np.asarray(qd_target, dtype=float)), forces=list(self.effort_limits),
            positionGains=[c.position_gain] * self.dof, velocityGains=[c.velocity_gain] * self.dof,
            physicsClientId=self.sim.id)

    # -- motion ---------------------------------------------------------------------------
    def follow(self, path: JointPath, settle: bool = True) -> MoveResult:
        """Run a sampled joint path step by step, then settle on its last sample."""
        for k in range(path.steps):
            self.command(path.positions[k], path.velocities[k])
            self._step()
        steps = path.steps
        if settle:
            settled, extra = self.settle()
            steps += extra
            if not settled:
                return MoveResult(False, "did not settle within max_settle_steps", steps, self.q())
        return MoveResult(True, "", steps, self.q())

    def settle(self) -> tuple[bool, int]:
        """Hold the current target until joints are within tolerance and at rest, at most
        ``max_settle_steps``; returns (settled, steps used). At rest: the mean of the last two
        steps' joint speeds within ``settle_speed_rad_s``. PyBullet's solver leaves some wrist
        poses in a two-step chatter (the fingers' gear constraint against their motors: speeds
        of 2e-4 rad/s flipping sign every step, under 1e-6 rad of motion), which the mean cancels."""
        c = self.config
        self.command(self.target, np.zeros(self.dof))
        previous = None
        for k in range(c.max_settle_steps + 1):
            qd = self.qd()
            speed = qd if previous is None else 0.5 * (qd + previous)
            if (np.max(np.abs(self.q() - self.target)) <= c.settle_tolerance_rad
                    and np.max(np.abs(speed)) <= c.settle_speed_rad_s):
                return True, k
            previous = qd
            if k < c.max_settle_steps:
                self._step()
        return False, c.max_settle_steps

    def check_limits(self, q, name: str = "q") -> np.ndarray:
        """``q`` as (n,) floats, or ValueError naming the first axis outside its joint limits."""
        q = self.chain.check_q(q, name=name)
        outside = np.nonzero((q < self.chain.lower - LIMIT_SLACK_RAD) | (q > self.chain.upper + LIMIT_SLACK_RAD))[0]
        if outside.size:
            i = int(outside[0])
            raise ValueError(f"{name}[{i}] ({self.chain.joint_names[i]}): got {q[i]:.4f} rad; expected within "
                             f"[{self.chain.lower[i]:.4f}, {self.chain.upper[i]:.4f}]")
        return np.clip(q, self.chain.lower, self.chain.upper)

    def move_joints(self, q_goal, speed_fraction: float | None = None, settle: bool = True) -> MoveResult:
        """Joint-space move to ``q_goal`` (n,) [rad], every axis within speed_fraction of its limit."""
        q_goal = self.check_limits(q_goal, "q_goal")
        fraction = self.config.speed_fraction if speed_fraction is None else speed_fraction
        path = joint_move(self.target, q_goal, self.velocity_limits, self.sim.time_step_s, fraction)
        return self.follow(path, settle)

    def move_to_pose(self, T_base_tcp, speed_fraction: float | None = None, settle: bool = True) -> MoveResult:
        """Solve IK (seeded from the current target) and make a joint move there."""
        result = self.solver.solve(T_base_tcp, self.target)
        if not result.success:
            return MoveResult(False, f"IK did not converge (position error {result.position_error_m:.2e} m)",
                              0, self.q())
        move = self.move_joints(result.q, speed_fraction, settle)
        return self._with_errors(move, T_base_tcp)

    def plan_line(self, T_base_tcp_goal, start_q=None) -> tuple[np.ndarray | None, str]:
        """Joint waypoints (M + 1, n) along the straight line from the TCP pose at ``start_q``
        (default: the current target) to the goal, or (None, reason)."""
        c = self.config
        q = self.target.copy() if start_q is None else np.asarray(start_q, dtype=float)
        poses = line_poses(self.chain.forward(q), np.asarray(T_base_tcp_goal, dtype=float),
                           c.waypoint_spacing_m, c.waypoint_spacing_rad)
        waypoints = [q]
        for k, T in enumerate(poses[1:], start=1):
            result = self.solver.solve(T, waypoints[-1])
            if not result.success:
                return None, f"IK failed at waypoint {k}/{len(poses) - 1}"
            jump = float(np.max(np.abs(result.q - waypoints[-1])))
            if jump > c.max_waypoint_jump_rad:
                return None, f"joint jump of {jump:.3f} rad at waypoint {k}/{len(poses) - 1} (a branch change)"
            waypoints.append(result.q)
        return np.array(waypoints), ""

    def move_linear(self, T_base_tcp_goal, speed_mps: float = 0.25, settle: bool = True) -> MoveResult:
        """Straight-line TCP move (approach, retreat) at up to ``speed_mps`` and the axis limits."""
        waypoints, reason = self.plan_line(T_base_tcp_goal)
        if waypoints is None:
            return MoveResult(False, reason, 0, self.q())
        distance = float(np.linalg.norm(np.asarray(T_base_tcp_goal)[:3, 3] - self.chain.forward(self.target)[:3, 3]))
        min_duration = 15.0 / 8.0 * distance / speed_mps
        path = waypoint_path(waypoints, self.velocity_limits, self.sim.time_step_s, min_duration,
                             self.config.speed_fraction)
        return self._with_errors(self.follow(path, settle), T_base_tcp_goal)

    def _with_errors(self, move: MoveResult, T_goal) -> MoveResult:
        T = self.tcp_pose()
        T_goal = np.asarray(T_goal, dtype=float)
        return MoveResult(move.ok, move.reason, move.steps, move.q, float(np.linalg.norm(T[:3, 3] - T_goal[:3, 3])),
                          angle_between(T[:3, :3], T_goal[:3, :3]))
