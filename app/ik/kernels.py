"""Compiled (numba) kernels of the production solver: FK, geometric Jacobian, damped NR loop.

Kept apart from the numpy reference in app.kinematics.chain so the solver pays no per-call
overhead of small numpy operations (which dominates 6x6 math in plain numpy). The chain is
passed as its normal-form arrays: fixed (n+1, 4, 4), types (n,), axes (n, 3).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit, prange

# The batched kernel's threads: OpenMP or numba's own work queue. TBB comes first by default, and
# the TBB some environments ship is older than numba accepts (it warns on every first call).
numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]

TWO_PI = 2.0 * math.pi


@njit(cache=True)
def _mul44(A, B, out):
    """out = A B for affine (4, 4) matrices (last rows [0, 0, 0, 1])."""
    for r in range(3):
        for c in range(4):
            out[r, c] = A[r, 0] * B[0, c] + A[r, 1] * B[1, c] + A[r, 2] * B[2, c]
        out[r, 3] += A[r, 3]
    out[3, 0] = 0.0
    out[3, 1] = 0.0
    out[3, 2] = 0.0
    out[3, 3] = 1.0


@njit(cache=True)
def _motion(jtype, axis, qi, M):
    for r in range(4):
        for c in range(4):
            M[r, c] = 1.0 if r == c else 0.0
    if jtype == 0:
        x, y, z = axis[0], axis[1], axis[2]
        c = math.cos(qi)
        s = math.sin(qi)
        C = 1.0 - c
        M[0, 0] = c + x * x * C
        M[0, 1] = x * y * C - z * s
        M[0, 2] = x * z * C + y * s
        M[1, 0] = y * x * C + z * s
        M[1, 1] = c + y * y * C
        M[1, 2] = y * z * C - x * s
        M[2, 0] = z * x * C - y * s
        M[2, 1] = z * y * C + x * s
        M[2, 2] = c + z * z * C
    else:
        M[0, 3] = axis[0] * qi
        M[1, 3] = axis[1] * qi
        M[2, 3] = axis[2] * qi


@njit(cache=True)
def forward_frames(fixed, types, axes, q, frames, tip, M, tmp):
    """Joint frames (n, 4, 4) before each motion and the tip pose, written in place."""
    n = types.shape[0]
    for r in range(4):
        for c in range(4):
            tip[r, c] = fixed[0, r, c]
    for i in range(n):
        for r in range(4):
            for c in range(4):
                frames[i, r, c] = tip[r, c]
        _motion(types[i], axes[i], q[i], M)
        _mul44(tip, M, tmp)
        _mul44(tmp, fixed[i + 1], tip)


@njit(cache=True)
def forward(fixed, types, axes, q):
    n = types.shape[0]
    frames = np.empty((n, 4, 4))
    tip = np.empty((4, 4))
    forward_frames(fixed, types, axes, q, frames, tip, np.empty((4, 4)), np.empty((4, 4)))
    return tip


@njit(cache=True)
def jacobian(types, axes, frames, tip, J):
    """Geometric Jacobian (6, n) at the tip, base frame, rows [v; omega]."""
    n = types.shape[0]
    for i in range(n):
        a = axes[i]
        zx = frames[i, 0, 0] * a[0] + frames[i, 0, 1] * a[1] + frames[i, 0, 2] * a[2]
        zy = frames[i, 1, 0] * a[0] + frames[i, 1, 1] * a[1] + frames[i, 1, 2] * a[2]
        zz = frames[i, 2, 0] * a[0] + frames[i, 2, 1] * a[1] + frames[i, 2, 2] * a[2]
        if types[i] == 0:
            rx = tip[0, 3] - frames[i, 0, 3]
            ry = tip[1, 3] - frames[i, 1, 3]
            rz = tip[2, 3] - frames[i, 2, 3]
            J[0, i] = zy * rz - zz * ry
            J[1, i] = zz * rx - zx * rz
            J[2, i] = zx * ry - zy * rx
            J[3, i] = zx
            J[4, i] = zy
            J[5, i] = zz
        else:
            J[0, i] = zx
            J[1, i] = zy
            J[2, i] = zz
            J[3, i] = 0.0
            J[4, i] = 0.0
            J[5, i] = 0.0


@njit(cache=True)
def pose_error(T_target, tip, e):
    """e = [t_d - t ; log(R_d R^T)] (6,), returns (position error [m], angle [rad])."""
    for k in range(3):
        e[k] = T_target[k, 3] - tip[k, 3]
    # R_err = R_d R^T
    R = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            R[r, c] = T_target[r, 0] * tip[c, 0] + T_target[r, 1] * tip[c, 1] + T_target[r, 2] * tip[c, 2]
    vx = R[2, 1] - R[1, 2]
    vy = R[0, 2] - R[2, 0]
    vz = R[1, 0] - R[0, 1]
    s = 0.5 * math.sqrt(vx * vx + vy * vy + vz * vz)
    cth = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    theta = math.atan2(s, cth)
    if s > 1e-7:
        f = theta / (2.0 * s)
        e[3] = f * vx
        e[4] = f * vy
        e[5] = f * vz
    elif cth > 0.0:  # small angle: log ~ vee(R - R^T) / 2
        e[3] = 0.5 * vx
        e[4] = 0.5 * vy
        e[5] = 0.5 * vz
    else:  # near pi: R + I = 2 k k^T, so its largest column is along the axis k
        k = 0
        if R[1, 1] > R[k, k]:
            k = 1
        if R[2, 2] > R[k, k]:
            k = 2
        ax0 = R[0, k] + (1.0 if k == 0 else 0.0)
        ax1 = R[1, k] + (1.0 if k == 1 else 0.0)
        ax2 = R[2, k] + (1.0 if k == 2 else 0.0)
        norm = math.sqrt(ax0 * ax0 + ax1 * ax1 + ax2 * ax2)
        sign = -1.0 if vx * ax0 + vy * ax1 + vz * ax2 < 0.0 else 1.0
        e[3] = sign * theta * ax0 / norm
        e[4] = sign * theta * ax1 / norm
        e[5] = sign * theta * ax2 / norm
    pos = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    return pos, theta


@njit(cache=True)
def project_to_limits(types, lower, upper, q):
    """Wrap revolute joints whose finite range spans a full turn; clamp everything else.

    An infinite limit clamps nothing, so unbounded (continuous) joints run free.
    """
    n = types.shape[0]
    for i in range(n):
        lo = lower[i]
        hi = upper[i]
        if types[i] == 0 and hi - lo >= TWO_PI - 1e-12 and math.isfinite(hi - lo):
            q[i] = lo + ((q[i] - lo) % TWO_PI)
        elif q[i] < lo:
            q[i] = lo
        elif q[i] > hi:
            q[i] = hi


@njit(cache=True)
def wrap_to_seed(types, lower, upper, seed, q):
    """Move unbounded revolute joints by whole turns to within +-pi of the seed (same pose)."""
    n = types.shape[0]
    for i in range(n):
        if types[i] == 0 and not math.isfinite(lower[i]) and not math.isfinite(upper[i]):
            q[i] = seed[i] + ((q[i] - seed[i] + math.pi) % TWO_PI) - math.pi


@njit(cache=True)
def _cholesky_solve(H, g, out):
    """Solve H out = g for a symmetric positive definite (n, n) H, in place of a LAPACK call."""
    n = H.shape[0]
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = H[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = math.sqrt(max(s, 1e-300))
            else:
                L[i, j] = s / L[j, j]
    y = np.empty(n)
    for i in range(n):
        s = g[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * out[k]
        out[i] = s / L[i, i]


@njit(cache=True)
def solve(fixed, types, axes, lower, upper, T_target, seed, restart_seeds,
          tol_position, tol_angle, max_iterations, attempt_iterations, damping):
    """Damped Newton-Raphson (Levenberg-Marquardt) with joint limits and random restarts.

    Each iteration solves (J^T J + lambda I) dq = J^T e, lambda = mu (|e|^2 / 2 + damping),
    accepting a step only if it lowers |e|, else raising mu (so singular configurations give
    small, safe steps). An attempt that has not converged after ``attempt_iterations`` or that
    stalls restarts from the next row of ``restart_seeds``. Returns
    (q_best, success, iterations, restarts, position error, angle error).
    """
    n = types.shape[0]
    frames = np.empty((n, 4, 4))
    tip = np.empty((4, 4))
    M = np.empty((4, 4))
    tmp = np.empty((4, 4))
    J = np.empty((6, n))
    H = np.empty((n, n))
    g = np.empty(n)
    dq = np.empty(n)
    e = np.empty(6)
    e_trial = np.empty(6)
    q = seed.copy()
    project_to_limits(types, lower, upper, q)
    q_seed = q.copy()
    q_trial = np.empty(n)
    q_best = q.copy()
    best_cost = 1e300
    best_pos = 1e300
    best_ang = 1e300
    iterations = 0
    restarts = 0
    forward_frames(fixed, types, axes, q, frames, tip, M, tmp)
    pos, ang = pose_error(T_target, tip, e)
    attempt_it = 0
    mu = 1.0
    stall = 0
    while True:
        cost = pos * pos + ang * ang
        if cost < best_cost:
            best_cost = cost
            best_pos = pos
            best_ang = ang
            q_best[:] = q
        if pos <= tol_position and ang <= tol_angle:
            wrap_to_seed(types, lower, upper, q_seed, q_best)
            return q_best, True, iterations, restarts, best_pos, best_ang
        if iterations >= max_iterations:
            wrap_to_seed(types, lower, upper, q_seed, q_best)
            return q_best, False, iterations, restarts, best_pos, best_ang
        if attempt_it >= attempt_iterations or stall >= 8:
            if restarts >= restart_seeds.shape[0]:
                wrap_to_seed(types, lower, upper, q_seed, q_best)
                return q_best, False, iterations, restarts, best_pos, best_ang
            q[:] = restart_seeds[restarts]
            project_to_limits(types, lower, upper, q)
            restarts += 1
            attempt_it = 0
            mu = 1.0
            stall = 0
            forward_frames(fixed, types, axes, q, frames, tip, M, tmp)
            pos, ang = pose_error(T_target, tip, e)
            continue
        iterations += 1
        attempt_it += 1
        jacobian(types, axes, frames, tip, J)
        lam = mu * (0.5 * cost + damping)
        for r in range(n):
            s = 0.0
            for k in range(6):
                s += J[k, r] * e[k]
            g[r] = s
            for c in range(r + 1):
                s = 0.0
                for k in range(6):
                    s += J[k, r] * J[k, c]
                H[r, c] = s
                H[c, r] = s
            H[r, r] += lam
        _cholesky_solve(H, g, dq)
        for r in range(n):
            q_trial[r] = q[r] + dq[r]
        project_to_limits(types, lower, upper, q_trial)
        forward_frames(fixed, types, axes, q_trial, frames, tip, M, tmp)
        pos_t, ang_t = pose_error(T_target, tip, e_trial)
        cost_t = pos_t * pos_t + ang_t * ang_t
        if cost_t < cost:
            q[:] = q_trial
            e[:] = e_trial
            pos = pos_t
            ang = ang_t
            mu = max(mu * 0.3, 1e-6)
            stall = 0 if cost_t < 0.98 * cost else stall + 1
        else:
            mu = mu * 10.0
            stall += 1
            forward_frames(fixed, types, axes, q, frames, tip, M, tmp)


@njit(cache=True, parallel=True)
def solve_many(fixed, types, axes, lower, upper, T_targets, seeds, restart_seeds,
               tol_position, tol_angle, max_iterations, attempt_iterations, damping):
    """:func:`solve` over a batch of targets (N, 4, 4), one compiled loop spread over the cores."""
    N = T_targets.shape[0]
    n = types.shape[0]
    Q = np.empty((N, n))
    ok = np.zeros(N, dtype=np.bool_)
    iterations = np.zeros(N, dtype=np.int64)
    pos = np.empty(N)
    ang = np.empty(N)
    for k in prange(N):
        q, s, it, _, p, a = solve(fixed, types, axes, lower, upper, T_targets[k], seeds[k], restart_seeds[k],
                                  tol_position, tol_angle, max_iterations, attempt_iterations, damping)
        Q[k] = q
        ok[k] = s
        iterations[k] = it
        pos[k] = p
        ang[k] = a
    return Q, ok, iterations, pos, ang
