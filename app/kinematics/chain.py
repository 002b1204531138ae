"""Serial kinematic chains in one normal form, with forward kinematics and the geometric Jacobian.

Every chain, from a DH table or a URDF, is stored as

    T_base_tip(q) = F[0] M_0(q_0) F[1] M_1(q_1) ... M_{n-1}(q_{n-1}) F[n]

where F[i] are fixed (4, 4) transforms (fixed joints folded in) and M_i is a rotation about,
or a translation along, the unit axis ``axes[i]`` expressed in the joint's own frame.
Angles in [rad], lengths in [m].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from app.kinematics.dh import DHTable, dh_matrix

REVOLUTE = 0
PRISMATIC = 1
JOINT_TYPE_NAMES = {REVOLUTE: "revolute", PRISMATIC: "prismatic"}


def axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` [rad] about the unit vector ``axis`` (Rodrigues)."""
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    C = 1.0 - c
    return np.array([
        [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
        [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
        [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
    ])


@dataclass(frozen=True)
class Chain:
    """A serial chain from ``base_link`` to ``tip_link`` (see the module docstring)."""

    name: str
    base_link: str
    tip_link: str
    joint_names: tuple[str, ...]
    joint_types: np.ndarray  # (n,) int: REVOLUTE or PRISMATIC
    axes: np.ndarray  # (n, 3) unit axes in each joint frame
    fixed: np.ndarray  # (n + 1, 4, 4)
    lower: np.ndarray  # (n,) [rad] or [m]
    upper: np.ndarray  # (n,)
    velocity: np.ndarray = field(default=None)  # (n,) [rad/s] or [m/s]; may be inf

    def __post_init__(self):
        n = len(self.joint_names)
        for key, shape in (("joint_types", (n,)), ("axes", (n, 3)), ("fixed", (n + 1, 4, 4)),
                           ("lower", (n,)), ("upper", (n,))):
            arr = np.asarray(getattr(self, key))
            if arr.shape != shape:
                raise ValueError(f"Chain {self.name}: {key} has shape {arr.shape}, expected {shape}")
        if self.velocity is None:
            object.__setattr__(self, "velocity", np.full(n, np.inf))
        for key in ("joint_types", "axes", "fixed", "lower", "upper", "velocity"):
            arr = np.array(getattr(self, key), dtype=np.int64 if key == "joint_types" else float)
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)
        for key in ("axes", "fixed"):
            if not np.all(np.isfinite(getattr(self, key))):
                raise ValueError(f"Chain {self.name}: {key} contains non-finite values")
        for i, jname in enumerate(self.joint_names):
            lo, hi = self.lower[i], self.upper[i]
            if np.isnan(lo) or np.isnan(hi) or lo > hi:
                raise ValueError(f"Chain {self.name}: joint {jname!r} has limits [{lo:g}, {hi:g}]; "
                                 "expected lower <= upper, no NaN")

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    @property
    def mid_limits(self) -> np.ndarray:
        """The nominal seed of TRAC-IK's protocol: the middle of the joint limits."""
        lo, hi = self.sampling_limits()
        return 0.5 * (lo + hi)

    @property
    def unbounded(self) -> np.ndarray:
        """(n,) bool: joints without limits on either side (continuous joints)."""
        return ~np.isfinite(self.lower) & ~np.isfinite(self.upper)

    def sampling_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Finite limits for sampling and seeding: unbounded (continuous) joints get +-pi; a joint
        bounded on one side only gets one turn [rad] (or 2 pi [m]) beyond its finite limit."""
        lo_ok, hi_ok = np.isfinite(self.lower), np.isfinite(self.upper)
        lo = np.where(lo_ok, self.lower, np.where(hi_ok, self.upper - 2 * np.pi, -np.pi))
        hi = np.where(hi_ok, self.upper, np.where(lo_ok, self.lower + 2 * np.pi, np.pi))
        return lo, hi

    def wrap_unbounded(self, q, reference) -> np.ndarray:
        """q with every unbounded revolute joint moved by whole turns to within +-pi of ``reference``
        (the same configuration; the equivalent nearest the seed). q, reference: (n,) or (N, n)."""
        q = np.array(q, dtype=float)
        free = self.unbounded & (self.joint_types == REVOLUTE)
        if np.any(free):
            ref = np.broadcast_to(np.asarray(reference, dtype=float), q.shape)
            d = q[..., free] - ref[..., free]
            q[..., free] = ref[..., free] + (d + np.pi) % (2 * np.pi) - np.pi
        return q

    def limit_violations(self, q, slack: float = 0.0) -> list[int]:
        """Indices of the joints of (n,) q outside their limits by more than ``slack``."""
        q = np.asarray(q, dtype=float)
        return np.flatnonzero((q < self.lower - slack) | (q > self.upper + slack)).tolist()

    def check_within_limits(self, q, name: str = "q", slack: float = 1e-12) -> np.ndarray:
        """:meth:`check_q`, then ValueError naming the first joint outside its limits (where it has any)."""
        arr = self.check_q(q, name)
        bad = self.limit_violations(arr, slack)
        if bad:
            i = bad[0]
            raise ValueError(f"{name}: joint {self.joint_names[i]!r} = {arr[i]:g} is outside its limits "
                             f"[{self.lower[i]:g}, {self.upper[i]:g}] ({len(bad)} joint(s) outside)")
        return arr

    def random_configurations(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """(count, n) joint vectors drawn uniformly within the limits."""
        lo, hi = self.sampling_limits()
        return rng.uniform(lo, hi, size=(count, self.dof))

    def joint_motion(self, i: int, qi: float) -> np.ndarray:
        """(4, 4) motion M_i(q_i) of joint i."""
        M = np.eye(4)
        if self.joint_types[i] == REVOLUTE:
            M[:3, :3] = axis_rotation(self.axes[i], qi)
        else:
            M[:3, 3] = self.axes[i] * qi
        return M

    def check_q(self, q, name: str = "q") -> np.ndarray:
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self.dof,):
            raise ValueError(f"{name}: expected {self.dof} joint values for {self.name}, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: contains non-finite values: {arr.tolist()}")
        return arr

    def joint_frames(self, q) -> tuple[np.ndarray, np.ndarray]:
        """World frames of each joint before its motion (n, 4, 4), and the tip pose (4, 4)."""
        q = np.asarray(q, dtype=float)
        frames = np.empty((self.dof, 4, 4))
        T = self.fixed[0].copy()
        for i in range(self.dof):
            frames[i] = T
            T = T @ self.joint_motion(i, q[i]) @ self.fixed[i + 1]
        return frames, T

    def forward(self, q) -> np.ndarray:
        """T_base_tip(q), (4, 4)."""
        return self.joint_frames(q)[1]

    def jacobian(self, q) -> np.ndarray:
        """Geometric Jacobian (6, n) at the tip, in the base frame: rows [v; omega] (eqs. 30-32)."""
        frames, T = self.joint_frames(q)
        J = np.empty((6, self.dof))
        p_tip = T[:3, 3]
        for i in range(self.dof):
            z = frames[i, :3, :3] @ self.axes[i]
            if self.joint_types[i] == REVOLUTE:
                J[:3, i] = np.cross(z, p_tip - frames[i, :3, 3])
                J[3:, i] = z
            else:
                J[:3, i] = z
                J[3:, i] = 0.0
        return J

    def forward_batch(self, Q) -> np.ndarray:
        """T_base_tip for many configurations: (N, n) -> (N, 4, 4), vectorised."""
        Q = np.asarray(Q, dtype=float)
        return batch_joint_frames(self, Q)[1]


def batch_joint_frames(chain: Chain, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised :meth:`Chain.joint_frames`: (N, n) -> (N, n, 4, 4) joint frames, (N, 4, 4) tips."""
    N = Q.shape[0]
    frames = np.empty((N, chain.dof, 4, 4))
    T = np.broadcast_to(chain.fixed[0], (N, 4, 4)).copy()
    for i in range(chain.dof):
        frames[:, i] = T
        M = np.broadcast_to(np.eye(4), (N, 4, 4)).copy()
        if chain.joint_types[i] == REVOLUTE:
            x, y, z = chain.axes[i]
            c, s = np.cos(Q[:, i]), np.sin(Q[:, i])
            C = 1.0 - c
            M[:, 0, 0] = c + x * x * C
            M[:, 0, 1] = x * y * C - z * s
            M[:, 0, 2] = x * z * C + y * s
            M[:, 1, 0] = y * x * C + z * s
            M[:, 1, 1] = c + y * y * C
            M[:, 1, 2] = y * z * C - x * s
            M[:, 2, 0] = z * x * C - y * s
            M[:, 2, 1] = z * y * C + x * s
            M[:, 2, 2] = c + z * z * C
        else:
            M[:, :3, 3] = chain.axes[i] * Q[:, i:i + 1]
        T = T @ M @ chain.fixed[i + 1]
    return frames, T


def batch_jacobian(chain: Chain, frames: np.ndarray, T_tip: np.ndarray) -> np.ndarray:
    """Vectorised geometric Jacobian: (N, 6, n) from :func:`batch_joint_frames` output."""
    z = (frames[:, :, :3, :3] @ chain.axes[None, :, :, None])[..., 0]  # (N, n, 3); faster than einsum
    r = T_tip[:, None, :3, 3] - frames[:, :, :3, 3]
    revolute = (chain.joint_types == REVOLUTE)[None, :, None]
    lin = np.where(revolute, np.cross(z, r), z)
    ang = np.where(revolute, z, 0.0)
    return np.concatenate([lin, ang], axis=2).transpose(0, 2, 1)


def chain_from_dh(table: DHTable) -> Chain:
    """Normal form of a DH arm: joint i rotates about z of frame i-1 rotated by its offset."""
    n = table.dof
    fixed = np.empty((n + 1, 4, 4))
    fixed[0] = dh_matrix(*table.base)
    for i, j in enumerate(table.joints):
        offset = dh_matrix(j.theta_offset, 0.0, 0.0, 0.0)
        fixed[i] = fixed[i] @ offset  # fixed[i] already holds the previous link's Tz Tx Rx
        fixed[i + 1] = dh_matrix(0.0, j.d, j.a, j.alpha)
    return Chain(
        name=table.name,
        base_link="base_link",
        tip_link="flange",
        joint_names=tuple(j.name for j in table.joints),
        joint_types=np.zeros(n, dtype=np.int64),
        axes=np.tile([0.0, 0.0, 1.0], (n, 1)),
        fixed=fixed,
        lower=np.array([j.lower for j in table.joints]),
        upper=np.array([j.upper for j in table.joints]),
        velocity=np.array([j.velocity for j in table.joints]),
    )
