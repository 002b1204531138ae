"""What every IK solver returns, and the pose-error measures shared by all of them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.spatial import angle_between, paper_metric


@dataclass(frozen=True)
class IKResult:
    """Outcome of one solve. Non-convergence is a result (success=False), never an exception.

    q: (n,) joint values [rad or m], the converged or closest configuration found.
    position_error_m, angle_error_rad: |t_d - t| and the geodesic angle between R_d and R.
    paper_metric: the norm of the paper's eq. 38 vector.
    """

    solver: str
    q: np.ndarray
    success: bool
    iterations: int
    position_error_m: float
    angle_error_rad: float
    paper_metric: float
    restarts: int = 0

    def as_dict(self) -> dict:
        return {
            "solver": self.solver,
            "q": [float(v) for v in self.q],
            "success": bool(self.success),
            "iterations": int(self.iterations),
            "restarts": int(self.restarts),
            "position_error_m": float(self.position_error_m),
            "angle_error_rad": float(self.angle_error_rad),
            "paper_metric": float(self.paper_metric),
        }


def pose_errors(T_target: np.ndarray, T: np.ndarray) -> tuple[float, float, float]:
    """(position error [m], geodesic angle [rad], paper metric) between target and reached poses."""
    pos = float(np.linalg.norm(T_target[:3, 3] - T[:3, 3]))
    return pos, angle_between(T_target[:3, :3], T[:3, :3]), paper_metric(T_target, T)


def make_result(solver: str, chain, T_target: np.ndarray, q: np.ndarray, iterations: int,
                tol_position: float, tol_angle: float, restarts: int = 0) -> IKResult:
    """Build an :class:`IKResult`, judging success on the common measures."""
    pos, ang, metric = pose_errors(T_target, chain.forward(q))
    ok = bool(pos <= tol_position and ang <= tol_angle)
    return IKResult(solver, np.array(q, dtype=float), ok, int(iterations), pos, ang, metric, int(restarts))


def converged(T_target: np.ndarray, T: np.ndarray, tolerance: float) -> bool:
    """The common stopping rule: position [m] and geodesic angle [rad] both <= tolerance."""
    if np.linalg.norm(T_target[:3, 3] - T[:3, 3]) > tolerance:
        return False
    return angle_between(T_target[:3, :3], T[:3, :3]) <= tolerance


def wrap_revolute(chain, q: np.ndarray) -> np.ndarray:
    """Revolute joint values mapped into [-pi, pi): the same configuration, a readable q."""
    q = np.array(q, dtype=float)
    rev = chain.joint_types == 0
    q[rev] = (q[rev] + np.pi) % (2 * np.pi) - np.pi
    return q


def iterate_paper_method(solver: str, chain, T_target: np.ndarray, q: np.ndarray, step, max_iterations: int,
                         tolerance: float, history: list | None = None) -> IKResult:
    """The loop the paper's three methods share: q = step(q, T) until converged or out of budget.

    step(q, T) -> next q, with T = FK(q). history, if given, receives |eq. 38| after every
    iteration (Figure 7). The paper lets q run free; the result reports the equivalent angles
    in [-pi, pi).
    """
    it = 0
    for it in range(1, max_iterations + 1):
        T = chain.forward(q)
        if converged(T_target, T, tolerance):
            it -= 1
            break
        q = step(q, T)
        if history is not None:
            history.append(paper_metric(T_target, chain.forward(q)))
    return make_result(solver, chain, T_target, wrap_revolute(chain, q), it, tolerance, tolerance)
