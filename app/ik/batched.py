"""Batched production IK: the same damped Newton-Raphson over many targets at once, in numpy.

Every array operation covers the whole batch, so per-call overhead is paid once per iteration
rather than once per target: the form for reachability maps and parameter sweeps. Targets that
converge leave the active set; those that stall or exceed their attempt budget restart from
seeded random configurations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.ik.inputs import check_count, check_positive
from app.ik.production import (
    DEFAULT_ATTEMPT_ITERATIONS,
    DEFAULT_DAMPING,
    DEFAULT_MAX_ITERATIONS,
    DEFAULT_RESTARTS,
    DEFAULT_TOLERANCE,
)
from app.kinematics.chain import REVOLUTE, batch_jacobian, batch_joint_frames
from app.spatial import RIGID_TOLERANCE


@dataclass(frozen=True)
class BatchIKResult:
    """Per-target outcomes of :func:`solve_batch`; arrays have a leading batch axis N."""

    q: np.ndarray  # (N, n)
    success: np.ndarray  # (N,) bool
    iterations: np.ndarray  # (N,) int
    position_error_m: np.ndarray  # (N,)
    angle_error_rad: np.ndarray  # (N,)

    @property
    def solve_rate(self) -> float:
        return float(np.mean(self.success))


def _log_rotation_error(R_target: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation vectors log(R_d R^T) (N, 3) and their angles (N,)."""
    E = R_target @ np.swapaxes(R, 1, 2)
    v = np.stack([E[:, 2, 1] - E[:, 1, 2], E[:, 0, 2] - E[:, 2, 0], E[:, 1, 0] - E[:, 0, 1]], axis=1)
    s = 0.5 * np.linalg.norm(v, axis=1)
    c = 0.5 * (np.trace(E, axis1=1, axis2=2) - 1.0)
    theta = np.arctan2(s, c)
    factor = np.where(s > 1e-7, theta / np.maximum(2.0 * s, 1e-300), 0.5)
    w = v * factor[:, None]
    near_pi = (s <= 1e-7) & (c < 0.0)
    if np.any(near_pi):  # R + I = 2 k k^T: take its largest column as the axis
        Ep = E[near_pi] + np.eye(3)
        k = np.argmax(np.diagonal(Ep, axis1=1, axis2=2), axis=1)
        axis = Ep[np.arange(len(k)), :, k]
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        w[near_pi] = axis * theta[near_pi, None]
    return w, theta


def _project(chain, Q: np.ndarray) -> np.ndarray:
    """Wrap revolute joints whose finite range spans a full turn; clamp the rest (inf clamps nothing)."""
    lo, hi = chain.lower, chain.upper
    with np.errstate(invalid="ignore"):  # inf - inf for unbounded joints: not a full turn
        full_turn = (chain.joint_types == REVOLUTE) & (hi - lo >= 2 * np.pi - 1e-12) & np.isfinite(hi - lo)
    start = np.where(full_turn, lo, 0.0)  # finite everywhere: no inf - inf below
    wrapped = start + np.mod(Q - start, 2 * np.pi)
    return np.where(full_turn, wrapped, np.clip(Q, lo, hi))


def _errors(chain, Q: np.ndarray, T_target: np.ndarray):
    frames, T = batch_joint_frames(chain, Q)
    dp = T_target[:, :3, 3] - T[:, :3, 3]
    w, theta = _log_rotation_error(T_target[:, :3, :3], T[:, :3, :3])
    return frames, T, np.concatenate([dp, w], axis=1), np.linalg.norm(dp, axis=1), theta


BACKENDS = ("compiled", "numpy")
CHUNK = 2048


def solve_batch(chain, T_targets, seeds=None, rng: np.random.Generator | None = None,
                tolerance: float = DEFAULT_TOLERANCE, max_iterations: int = DEFAULT_MAX_ITERATIONS,
                attempt_iterations: int = DEFAULT_ATTEMPT_ITERATIONS, damping: float = DEFAULT_DAMPING,
                backend: str = "compiled", restarts: int = DEFAULT_RESTARTS) -> BatchIKResult:
    """Solve IK for targets (N, 4, 4) from seeds (N, n) (default: mid-limits).

    backend "compiled": the production kernel in one parallel compiled loop over the batch
    (numba prange; identical per-target results to :class:`ProductionSolver`);
    backend "numpy": every iteration is one set of vectorised array operations over the batch.
    Unbounded (continuous) revolute joints run free and come back within +-pi of their seed.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend: unknown {backend!r}; valid are {list(BACKENDS)}")
    T_targets = np.asarray(T_targets, dtype=float)
    if T_targets.ndim != 3 or T_targets.shape[1:] != (4, 4):
        raise ValueError(f"targets: expected shape (N, 4, 4), got {T_targets.shape}")
    if not np.all(np.isfinite(T_targets)):
        raise ValueError("targets: contain non-finite values")
    R = T_targets[:, :3, :3]
    ortho = np.abs(R @ np.swapaxes(R, 1, 2) - np.eye(3)).max(axis=(1, 2))
    bad = np.flatnonzero((ortho > RIGID_TOLERANCE) | (np.linalg.det(R) < 0))
    if bad.size:
        raise ValueError(f"targets: {bad.size} are not rigid transforms (first at index {bad[0]})")
    tolerance = check_positive(tolerance, "tolerance")
    max_iterations = check_count(max_iterations, "max_iterations")
    if chain.dof < 1:
        raise ValueError(f"chain {chain.name}: has no movable joint; nothing to solve for")
    N, n = T_targets.shape[0], chain.dof
    rng = rng if rng is not None else np.random.default_rng(0)
    lo, hi = chain.sampling_limits()
    if seeds is None:
        Q = np.tile(chain.mid_limits, (N, 1))
    else:
        Q = np.array(seeds, dtype=float)
        if Q.shape != (N, n):
            raise ValueError(f"seeds: expected shape ({N}, {n}), got {Q.shape}")
    Q = _project(chain, Q)
    if backend == "compiled":
        return _solve_compiled(chain, T_targets, Q, rng, tolerance, max_iterations, attempt_iterations, damping,
                               check_count(restarts, "restarts", 0))

    Q_seed = Q.copy()
    out_q = Q.copy()
    out_ok = np.zeros(N, dtype=bool)
    out_it = np.zeros(N, dtype=np.int64)
    out_pos = np.full(N, np.inf)
    out_ang = np.full(N, np.inf)
    active = np.arange(N)
    mu = np.ones(N)
    attempt = np.zeros(N, dtype=np.int64)
    stall = np.zeros(N, dtype=np.int64)
    frames, T, e, pos, ang = _errors(chain, Q, T_targets)
    eye = np.eye(n)
    for _ in range(max_iterations + 1):
        cost = pos ** 2 + ang ** 2
        better = cost < out_pos[active] ** 2 + out_ang[active] ** 2
        idx = active[better]
        out_q[idx], out_pos[idx], out_ang[idx] = Q[better], pos[better], ang[better]
        done = (pos <= tolerance) & (ang <= tolerance)
        out_ok[active[done]] = True
        keep = ~done & (out_it[active] < max_iterations)
        if not np.any(keep):
            break
        active, Q, frames, T, e, pos, ang, cost = (a[keep] for a in (active, Q, frames, T, e, pos, ang, cost))
        mu, attempt, stall = mu[keep], attempt[keep], stall[keep]
        T_act = T_targets[active]
        restart = (attempt >= attempt_iterations) | (stall >= 8)
        if np.any(restart):
            Q[restart] = rng.uniform(lo, hi, size=(int(restart.sum()), n))
            f_r, T_r, e_r, p_r, a_r = _errors(chain, Q[restart], T_act[restart])
            frames[restart], T[restart], e[restart], pos[restart], ang[restart] = f_r, T_r, e_r, p_r, a_r
            cost = pos ** 2 + ang ** 2
            mu[restart], attempt[restart], stall[restart] = 1.0, 0, 0
        out_it[active] += 1
        attempt += 1
        J = batch_jacobian(chain, frames, T)
        Jt = np.swapaxes(J, 1, 2)
        lam = mu * (0.5 * cost + damping)
        H = Jt @ J + lam[:, None, None] * eye
        dq = np.linalg.solve(H, (Jt @ e[:, :, None]))[:, :, 0]
        Q_t = _project(chain, Q + dq)
        f_t, T_t, e_t, p_t, a_t = _errors(chain, Q_t, T_act)
        cost_t = p_t ** 2 + a_t ** 2
        acc = cost_t < cost
        for dst, src in ((Q, Q_t), (frames, f_t), (T, T_t), (e, e_t), (pos, p_t), (ang, a_t)):
            dst[acc] = src[acc]
        mu = np.where(acc, np.maximum(mu * 0.3, 1e-6), mu * 10.0)
        stall = np.where(acc & (cost_t < 0.98 * cost), 0, stall + 1)
    return BatchIKResult(chain.wrap_unbounded(out_q, Q_seed), out_ok, out_it, out_pos, out_ang)


def _solve_compiled(chain, T_targets, Q, rng, tolerance, max_iterations, attempt_iterations, damping, restarts):
    from app.ik import kernels

    lo, hi = chain.sampling_limits()
    arrays = (np.ascontiguousarray(chain.fixed), np.ascontiguousarray(chain.joint_types),
              np.ascontiguousarray(chain.axes), np.ascontiguousarray(chain.lower), np.ascontiguousarray(chain.upper))
    parts = []
    for start in range(0, len(Q), CHUNK):  # chunks bound the memory of the restart seeds
        stop = min(start + CHUNK, len(Q))
        restart_seeds = rng.uniform(lo, hi, size=(stop - start, restarts, chain.dof))
        parts.append(kernels.solve_many(*arrays, np.ascontiguousarray(T_targets[start:stop]),
                                        np.ascontiguousarray(Q[start:stop]), restart_seeds, tolerance, tolerance,
                                        max_iterations, attempt_iterations, damping))
    q, ok, it, pos, ang = (np.concatenate([p[k] for p in parts]) for k in range(5))
    return BatchIKResult(q, ok, it, pos, ang)
