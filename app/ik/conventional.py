"""The conventional iterative IK the paper compares against (eqs. 26, 29-32).

q_{k+1} = q_k + alpha o (J^+ W_k), with W = [t_d - t_n ; s (n_n x n_d + o_n x o_d + a_n x a_d)]
and J the geometric Jacobian built from the joint z axes and origins (eqs. 30-32).

The paper's W has s = 1 (``PAPER_ORIENTATION_SCALE``, the default). Its orientation part equals
2 sin(theta) k, twice the usual error 1/2 sum(n x n_d) (Siciliano et al., *Robotics*, eq. 3.85),
so with the paper's alpha = 1 every step rotates twice the error: near the root the orientation
error flips sign and keeps its size, a period-2 orbit that never converges. s = 1/2
(``CORRECTED_ORIENTATION_SCALE``, :func:`solve_conventional_scaled`) makes the step a
Gauss-Newton step in orientation near the root. Either way the term stops growing past 90 deg and
vanishes at 180 deg (a false stationary point).
"""

from __future__ import annotations

import numpy as np

from app.ik.inputs import check_count, check_positive, check_seed, check_target
from app.ik.result import IKResult, iterate_paper_method

DEFAULT_TOLERANCE = 1e-5
PAPER_ORIENTATION_SCALE = 1.0  # eq. 29 as printed
CORRECTED_ORIENTATION_SCALE = 0.5  # the 1/2 of the usual axis-pair orientation error


def velocity_vector(T_target: np.ndarray, T: np.ndarray, orientation_scale: float = PAPER_ORIENTATION_SCALE
                    ) -> np.ndarray:
    """W of eq. 29, shape (6,): [t_d - t [m] ; orientation_scale * sum_k r_k x r_d,k]."""
    w = np.zeros(3)
    for k in range(3):
        w += np.cross(T[:3, k], T_target[:3, k])
    return np.concatenate([T_target[:3, 3] - T[:3, 3], orientation_scale * w])


def solve_conventional(chain, T_target, seed=None, alpha=None, max_iterations: int = 100,
                       tolerance: float = DEFAULT_TOLERANCE, history: list | None = None,
                       orientation_scale: float = PAPER_ORIENTATION_SCALE, name: str = "conventional") -> IKResult:
    """Iterate eq. 26 from ``seed`` until position and angle errors are <= tolerance, or the budget ends.

    alpha: (n,) weight vector (the paper sets it to ones). orientation_scale: factor on the
    orientation part of W (1 = eq. 29 as printed; 1/2 = the usual error, see the module notes).
    history, if given, receives the eq. 38 norm after every iteration (for Figure 7). name: the
    solver name the result carries.
    """
    T_target = check_target(T_target)
    q = check_seed(chain, seed).copy()
    max_iterations = check_count(max_iterations, "max_iterations", 0)
    scale = check_positive(orientation_scale, "orientation_scale")
    a = np.ones(chain.dof) if alpha is None else chain.check_q(alpha, name="alpha")

    def step(q, T):  # eq. 26
        return q + a * (np.linalg.pinv(chain.jacobian(q)) @ velocity_vector(T_target, T, scale))

    return iterate_paper_method(name, chain, T_target, q, step, max_iterations, tolerance, history)


def solve_conventional_scaled(chain, T_target, seed=None, alpha=None, max_iterations: int = 100,
                              tolerance: float = DEFAULT_TOLERANCE, history: list | None = None) -> IKResult:
    """Eq. 26 with the usual orientation error (1/2 of eq. 29's) and, by default, the paper's alpha = 1."""
    return solve_conventional(chain, T_target, seed, alpha, max_iterations, tolerance, history,
                              orientation_scale=CORRECTED_ORIENTATION_SCALE, name="conventional-scaled")
