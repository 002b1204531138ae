"""The paper's Figure 7: the norm of eq. 38 per iteration on the eq. 48 target from q = 0.

Runs the conventional (eq. 26), proposed (eqs. 37-43) and symbolic (eq. 39) methods for a fixed
number of iterations, plus the production solver for reference, and times each method's
iterations separately from the per-iteration history (the history costs one extra FK).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from app.ik import solve_conventional, solve_production, solve_proposed, solve_symbolic
from app.ik.symbolic import symbolic_jacobian
from app.kinematics import load_robot
from app.paper import eq48_target
from app.spatial import paper_metric

ITERATIONS = 40
TIMING_REPEATS = 5
NEVER = 1e-300  # a tolerance no solver reaches, so each runs its full iteration budget for timing


def _per_iteration_ms(solve, chain, T, iterations: int) -> float:
    samples = []
    for _ in range(TIMING_REPEATS):
        t0 = time.perf_counter()
        r = solve(chain, T, seed=np.zeros(chain.dof), max_iterations=iterations, tolerance=NEVER)
        samples.append((time.perf_counter() - t0) / max(r.iterations, 1))
    return float(np.median(samples) * 1e3)


def figure7_data(iterations: int = ITERATIONS) -> dict:
    chain = load_robot("irb4600")
    T = eq48_target()
    _, derive_s = symbolic_jacobian(chain)
    start = paper_metric(T, chain.forward(np.zeros(chain.dof)))
    methods = {}
    for name, solve in (("conventional", solve_conventional), ("proposed", solve_proposed),
                        ("symbolic", solve_symbolic)):
        history = [start]
        r = solve(chain, T, seed=np.zeros(chain.dof), max_iterations=iterations, tolerance=NEVER, history=history)
        methods[name] = {"history": history, "ms_per_iteration": _per_iteration_ms(solve, chain, T, iterations),
                         "final_position_error_m": r.position_error_m, "final_angle_error_rad": r.angle_error_rad}
    r = solve_production(chain, T, seed=np.zeros(chain.dof))
    methods["symbolic"]["derivation_s"] = derive_s
    return {"target": T.tolist(), "iterations": iterations, "methods": methods,
            "production": {"iterations": r.iterations, "paper_metric": r.paper_metric,
                           "position_error_m": r.position_error_m, "angle_error_rad": r.angle_error_rad}}


def plot(data: dict, out_png: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=120)
    for name, m in data["methods"].items():
        h = np.maximum(np.array(m["history"]), 1e-17)
        ax.semilogy(range(len(h)), h, marker="o", ms=3, label=f"{name} ({m['ms_per_iteration']:.3f} ms/iter)")
    ax.set_xlabel("iteration")
    ax.set_ylabel("norm of eq. 38")
    ax.set_title("Figure 7 reproduced: IRB 4600, eq. 48 target, q0 = 0")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out


def run_figure7(out_png: str, as_json: bool = False) -> dict:
    data = figure7_data()
    path = plot(data, out_png)
    if as_json:
        print(json.dumps(data))
        return data
    names = list(data["methods"])
    print("Figure 7: norm of eq. 38 per iteration, IRB 4600, eq. 48 target, q0 = 0")
    print("iter " + " ".join(f"{n:>14}" for n in names))
    for i in range(data["iterations"] + 1):
        print(f"{i:4d} " + " ".join(f"{data['methods'][n]['history'][i]:14.3e}" for n in names))
    for n in names:
        m = data["methods"][n]
        extra = f", derivation {m['derivation_s']:.1f} s once" if "derivation_s" in m else ""
        print(f"{n:>12}: {m['ms_per_iteration']:.3f} ms per iteration{extra}; final position "
              f"{m['final_position_error_m']:.2e} m, angle {m['final_angle_error_rad']:.2e} rad")
    p = data["production"]
    print(f"  production: {p['iterations']} iterations to |eq. 38| = {p['paper_metric']:.1e}")
    print(f"wrote {path}")
    return data
