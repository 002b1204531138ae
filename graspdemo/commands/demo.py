"""`graspdemo demo`: the eq. 48 target solved from q = 0 by the production solver and the paper's two methods."""

from __future__ import annotations

import numpy as np

from app.paper import eq48_target


def register(sub) -> None:
    p = sub.add_parser("demo", help="the paper's eq. 48 target solved by every IK method")
    p.set_defaults(func=run)


def run(args) -> int:
    from app.ik import solve_conventional, solve_production, solve_proposed
    from app.kinematics import load_robot

    chain = load_robot("irb4600")
    T = eq48_target()
    print("IRB 4600 (paper Table-1), target: the paper's eq. 48, from q = 0")
    print(np.array2string(T, precision=4, suppress_small=True))
    for solve in (solve_production, solve_proposed, solve_conventional):
        r = solve(chain, T, seed=np.zeros(chain.dof))
        print(f"{r.solver:>12}: success {str(r.success):5}  iterations {r.iterations:3d}  "
              f"position {r.position_error_m:.2e} m  angle {r.angle_error_rad:.2e} rad  |eq. 38| {r.paper_metric:.2e}")
        print(f"{'':>12}  q [deg] = " + ", ".join(f"{np.degrees(v):+.4f}" for v in r.q))
    return 0
