"""The conventional iterative IK the paper compares against (eqs. 26, 29-32).

q_{k+1} = q_k + alpha o (J^+ W_k), with W = [t_d - t_n ; n_n x n_d + o_n x o_d + a_n x a_d] and
J the geometric Jacobian built from the joint z axes and origins (eqs. 30-32).
Note: the orientation part equals 2 sin(theta) k, so it stops growing past 90 deg and vanishes
at 180 deg (a false stationary point); the step is therefore not a Newton step in orientation.
"""

from __future__ import annotations

import numpy as np

from app.ik.inputs import check_count, check_seed, check_target
from app.ik.result import IKResult, iterate_paper_method

DEFAULT_TOLERANCE = 1e-5


def velocity_vector(T_target: np.ndarray, T: np.ndarray) -> np.ndarray:
    """W of eq. 29, shape (6,)."""
    w = np.zeros(3)
    for k in range(3):
        w += np.cross(T[:3, k], T_target[:3, k])
    return np.concatenate([T_target[:3, 3] - T[:3, 3], w])


def solve_conventional(chain, T_target, seed=None, alpha=None, max_iterations: int = 100,
                       tolerance: float = DEFAULT_TOLERANCE, history: list | None = None) -> IKResult:
    """Iterate eq. 26 from ``seed`` until position and angle errors are <= tolerance, or the budget ends.

    alpha: (n,) weight vector (the paper sets it to ones). history, if given, receives the
    eq. 38 norm after every iteration (for Figure 7).
    """
    T_target = check_target(T_target)
    q = check_seed(chain, seed).copy()
    max_iterations = check_count(max_iterations, "max_iterations", 0)
    a = np.ones(chain.dof) if alpha is None else chain.check_q(alpha, name="alpha")

    def step(q, T):  # eq. 26
        return q + a * (np.linalg.pinv(chain.jacobian(q)) @ velocity_vector(T_target, T))

    return iterate_paper_method("conventional", chain, T_target, q, step, max_iterations, tolerance, history)
