"""The paper's proposed IK: Newton-Raphson on eq. 38 with derivative-matrix Jacobians (eqs. 37-43).

X_{i+1} = X_i - J^+ F(X_i), F = [t_d - t_n ; -1 + n_n.n_d ; -1 + o_n.o_d ; -1 + a_n.a_d]. Each
column of J comes from the forward-kinematics product with one joint's matrix replaced by its
derivative (eq. 43), exactly as the paper builds it.

Which orientation rows: eq. 38 prints three (n, o, a), and that is the default here
(``orientation_axes="noa"``, our reading); the text under it says "to orient all axes, use only
the dot product error of two axis", so ``"no"``, ``"na"`` or ``"oa"`` keep only that pair (five
rows; the pseudo-inverse then takes the minimum-norm step). Two axes fix a rotation as well as
three, but which pair is used changes the path from a far seed (docs/ik.md).

Measured limitation (see docs/ik.md): the dot-product rows of F change only to second order
near the root (|n.n_d - 1| ~ theta^2 / 2), so their Jacobian rows vanish there and Newton
converges only linearly in orientation.
"""

from __future__ import annotations

import numpy as np

from app.ik.inputs import check_count, check_seed, check_target
from app.ik.result import IKResult, iterate_paper_method
from app.spatial import paper_error_vector

DEFAULT_TOLERANCE = 1e-5
# Orientation rows of eq. 38 to use: the three printed (ours, the default) or one of the text's pairs.
ORIENTATION_AXES = ("noa", "no", "na", "oa")
PAPER_TWO_AXES = ("no", "na", "oa")


def error_rows(orientation_axes: str) -> np.ndarray:
    """Indices into eq. 38's six rows: the three position rows and one row per named axis."""
    if orientation_axes not in ORIENTATION_AXES:
        raise ValueError(f"orientation_axes: got {orientation_axes!r}; expected one of {list(ORIENTATION_AXES)}")
    return np.array([0, 1, 2] + [3 + "noa".index(c) for c in orientation_axes])


def joint_motion_derivative(chain, i: int, qi: float) -> np.ndarray:
    """d M_i / d q_i, (4, 4): M_i [k]^ for a revolute joint, [[0, k], [0, 0]] for a prismatic one."""
    D = np.zeros((4, 4))
    k = chain.axes[i]
    if chain.joint_types[i] == 0:
        M = chain.joint_motion(i, qi)
        K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
        D[:3, :3] = M[:3, :3] @ K
    else:
        D[:3, 3] = k
    return D


def forward_derivatives(chain, q) -> np.ndarray:
    """d T_base_tip / d q_i for every joint, (n, 4, 4), by the substitution of eq. 43."""
    n = chain.dof
    motions = [chain.joint_motion(i, q[i]) for i in range(n)]
    out = np.empty((n, 4, 4))
    for i in range(n):
        T = chain.fixed[0].copy()
        for j in range(n):
            M = joint_motion_derivative(chain, j, q[j]) if j == i else motions[j]
            T = T @ M @ chain.fixed[j + 1]
        out[i] = T
    return out


def paper_jacobian(chain, q, T_target: np.ndarray) -> np.ndarray:
    """dF/dq of eq. 38, (6, n): -dt/dq on top, (dn/dq . n_d, do/dq . o_d, da/dq . a_d) below (eqs. 40-41)."""
    dT = forward_derivatives(chain, q)
    J = np.empty((6, chain.dof))
    J[:3] = -dT[:, :3, 3].T
    J[3:] = np.einsum("nij,ij->jn", dT[:, :3, :3], T_target[:3, :3])
    return J


def solve_proposed(chain, T_target, seed=None, max_iterations: int = 100,
                   tolerance: float = DEFAULT_TOLERANCE, history: list | None = None,
                   orientation_axes: str = "noa") -> IKResult:
    """Newton-Raphson iterations of eq. 37 until position and angle errors are <= tolerance.

    orientation_axes: which dot-product rows of eq. 38 F keeps, one of ORIENTATION_AXES ("noa",
    the default: all three as printed; "no", "na", "oa": the text's two axes). Success, the
    history and the result's paper_metric always use the full eq. 38 norm. The result is named
    "proposed" for the default and "proposed-<pair>" otherwise.
    """
    rows = error_rows(orientation_axes)
    T_target = check_target(T_target)
    q = check_seed(chain, seed).copy()
    max_iterations = check_count(max_iterations, "max_iterations", 0)

    def newton_step(q, T):  # eq. 37 on the chosen rows of eq. 38
        J = paper_jacobian(chain, q, T_target)[rows]
        return q - np.linalg.pinv(J) @ paper_error_vector(T_target, T)[rows]

    name = "proposed" if orientation_axes == "noa" else f"proposed-{orientation_axes}"
    return iterate_paper_method(name, chain, T_target, q, newton_step, max_iterations, tolerance, history)
