"""Inverse kinematics: the paper's methods, the production solver and its batched form.

Every solver returns an :class:`IKResult`; none raises because it did not converge.
"""

from app.ik.batched import BatchIKResult, solve_batch
from app.ik.conventional import solve_conventional, solve_conventional_scaled
from app.ik.production import ProductionSolver, solve_production
from app.ik.proposed import ORIENTATION_AXES, solve_proposed
from app.ik.result import IKResult, pose_errors
from app.ik.symbolic import solve_symbolic

SOLVERS = {
    "production": solve_production,
    "conventional": solve_conventional,
    "proposed": solve_proposed,
    "symbolic": solve_symbolic,
}

__all__ = [
    "ORIENTATION_AXES", "SOLVERS", "BatchIKResult", "IKResult", "ProductionSolver", "pose_errors", "solve_batch",
    "solve_conventional", "solve_conventional_scaled", "solve_production", "solve_proposed", "solve_symbolic",
]
