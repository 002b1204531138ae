"""The production IK solver: damped Newton-Raphson to 1e-10, joint limits, random restarts.

Beyond the paper: the step is Levenberg-Marquardt damped (lambda grows with the error and with
every rejected step, so singular configurations give small safe steps instead of a blown-up
pseudo-inverse); the orientation error is the rotation vector log(R_d R^T), whose Jacobian does
not vanish at the root, so convergence is quadratic in orientation too; joints are wrapped or
clamped into their limits after every step; unbounded (continuous) joints run free, are
seeded and restarted within +-pi, and come back as the equivalent angle nearest the seed;
stalled attempts restart from seeded random configurations; the whole solve is bounded by an
iteration budget.
"""

from __future__ import annotations

import numpy as np

from app.ik import kernels
from app.ik.inputs import check_count, check_positive, check_seed, check_target
from app.ik.result import IKResult
from app.spatial import paper_metric

DEFAULT_TOLERANCE = 1e-10
DEFAULT_MAX_ITERATIONS = 3000
DEFAULT_ATTEMPT_ITERATIONS = 60
DEFAULT_RESTARTS = 100
DEFAULT_DAMPING = 1e-6


class ProductionSolver:
    """Reusable solver for one chain: holds the chain's arrays and a seeded restart generator.

    ``solve(T_target, seed)`` returns an :class:`IKResult`; it never raises for non-convergence.
    """

    def __init__(self, chain, tolerance: float = DEFAULT_TOLERANCE, max_iterations: int = DEFAULT_MAX_ITERATIONS,
                 attempt_iterations: int = DEFAULT_ATTEMPT_ITERATIONS, restarts: int = DEFAULT_RESTARTS,
                 damping: float = DEFAULT_DAMPING, rng: np.random.Generator | None = None):
        if chain.dof < 1:
            raise ValueError(f"chain {chain.name}: has no movable joint; nothing to solve for")
        self.chain = chain
        self.tolerance = check_positive(tolerance, "tolerance")
        self.max_iterations = check_count(max_iterations, "max_iterations")
        self.attempt_iterations = check_count(attempt_iterations, "attempt_iterations")
        self.restarts = check_count(restarts, "restarts", 0)
        self.damping = check_positive(damping, "damping")
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self._arrays = (np.ascontiguousarray(chain.fixed), np.ascontiguousarray(chain.joint_types),
                        np.ascontiguousarray(chain.axes))
        lo, hi = chain.sampling_limits()
        self._limits = (np.ascontiguousarray(np.where(np.isfinite(chain.lower), chain.lower, -np.inf)),
                        np.ascontiguousarray(np.where(np.isfinite(chain.upper), chain.upper, np.inf)))
        self._sample = (lo, hi)

    def solve(self, T_target, seed=None) -> IKResult:
        T_target = np.ascontiguousarray(check_target(T_target))
        q0 = np.ascontiguousarray(check_seed(self.chain, seed))
        restart_seeds = self.rng.uniform(*self._sample, size=(self.restarts, self.chain.dof))
        fixed, types, axes = self._arrays
        q, ok, iters, restarts, pos, ang = kernels.solve(
            fixed, types, axes, *self._limits, T_target, q0, restart_seeds, self.tolerance, self.tolerance,
            self.max_iterations, self.attempt_iterations, self.damping)
        T = kernels.forward(fixed, types, axes, q)
        return IKResult("production", q, bool(ok), int(iters), float(pos), float(ang),
                        paper_metric(T_target, T), int(restarts))


def solve_production(chain, T_target, seed=None, **options) -> IKResult:
    """One-shot form of :class:`ProductionSolver` (build the solver once for many solves)."""
    return ProductionSolver(chain, **options).solve(T_target, seed)
