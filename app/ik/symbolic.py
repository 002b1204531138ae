"""The paper's symbolic-Jacobian variant (eq. 39): F and dF/dq derived with sympy.

The symbolic forward kinematics of the chain is differentiated once per chain (that is the
expensive step the paper warns about) and compiled with ``lambdify``; each iteration then
evaluates the expressions. Used for the Figure 7 comparison.
"""

from __future__ import annotations

import time
from functools import lru_cache

import numpy as np

from app.ik.inputs import check_count, check_seed, check_target
from app.ik.result import IKResult, iterate_paper_method
from app.spatial import paper_error_vector

DEFAULT_TOLERANCE = 1e-5


@lru_cache(maxsize=8)
def _compiled(chain_key: tuple):
    import sympy as sp

    fixed, types, axes = chain_key
    fixed = np.array(fixed).reshape(-1, 4, 4)
    n = len(types)
    q = sp.symbols(f"q0:{n}")
    Td = sp.MatrixSymbol("Td", 4, 4)
    T = sp.Matrix(fixed[0])
    for i in range(n):
        k = axes[3 * i:3 * i + 3]
        M = sp.eye(4)
        if types[i] == 0:
            K = sp.Matrix([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
            M[:3, :3] = sp.eye(3) + sp.sin(q[i]) * K + (1 - sp.cos(q[i])) * K * K
        else:
            M[:3, 3] = sp.Matrix(k) * q[i]
        T = T * M * sp.Matrix(fixed[i + 1])
    Tdm = sp.Matrix(Td)
    F = sp.Matrix([
        Tdm[0, 3] - T[0, 3], Tdm[1, 3] - T[1, 3], Tdm[2, 3] - T[2, 3],
        *[-1 + sum(T[r, c] * Tdm[r, c] for r in range(3)) for c in range(3)],
    ])
    J = F.jacobian(sp.Matrix(q))
    return sp.lambdify([q, Td], J, modules="numpy")


def symbolic_jacobian(chain):
    """(callable J(q, T_target) -> (6, n), seconds spent deriving it); derived once per chain."""
    key = (tuple(chain.fixed.ravel()), tuple(int(t) for t in chain.joint_types), tuple(chain.axes.ravel()))
    start = time.perf_counter()
    fn = _compiled(key)
    return fn, time.perf_counter() - start


def solve_symbolic(chain, T_target, seed=None, max_iterations: int = 100,
                   tolerance: float = DEFAULT_TOLERANCE, history: list | None = None) -> IKResult:
    """Newton-Raphson on eq. 38 like :func:`solve_proposed`, with the symbolic Jacobian of eq. 39."""
    T_target = check_target(T_target)
    q = check_seed(chain, seed).copy()
    max_iterations = check_count(max_iterations, "max_iterations", 0)
    jac, _ = symbolic_jacobian(chain)

    def newton_step(q, T):  # eq. 37 with the Jacobian of eq. 39
        return q - np.linalg.pinv(np.array(jac(q, T_target), dtype=float)) @ paper_error_vector(T_target, T)

    return iterate_paper_method("symbolic", chain, T_target, q, newton_step, max_iterations, tolerance, history)
