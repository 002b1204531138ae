"""The paper's Figure 7: the norm of eq. 38 per iteration on the eq. 48 target from q = 0.

Runs the conventional method (eq. 26; as printed, and with the usual orientation error, half of
eq. 29's), the proposed method (eqs. 37-43; the three rows eq. 38 prints, and each two-axis form
its text prescribes) and the symbolic one (eq. 39) for a fixed number of iterations, plus the
production solver for reference, and times each method's iterations separately from the
per-iteration history (the history costs one extra FK).

Figure 7 is one sample path: from q = 0 the full Newton steps wander before they settle, so a
target moved by 1e-16 can take another number of iterations to another IK branch.
:func:`perturbation_spread` runs the same methods on targets moved by a tiny random rigid motion
and reports the spread; :func:`to_tolerance` counts iterations to the common 1e-5 stopping rule
on the eq. 48 target and on the same target with 0.707 read as 1/sqrt(2); :func:`near_root`
starts the conventional method at a root of a slightly turned target, where the printed form
keeps the angle error in a period-2 orbit and the scaled form converges.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from app.ik import solve_conventional, solve_conventional_scaled, solve_production, solve_proposed, solve_symbolic
from app.ik.symbolic import symbolic_jacobian
from app.kinematics import load_robot
from app.paper import eq48_target, eq48_target_sqrt_half
from app.spatial import paper_metric, skew

ITERATIONS = 40
TIMING_REPEATS = 5
NEVER = 1e-300  # a tolerance no solver reaches, so each runs its full iteration budget for timing
PAPER_BUDGET = 100  # iterations, with the common 1e-5 stopping rule, for the iteration counts
PAPER_TOLERANCE = 1e-5
PERTURBATION = 1e-12  # [m] and [rad]: size of the random rigid motion applied to the target
BRANCH_RAD = 1e-3  # two solutions are the same IK branch when every joint agrees within this (mod 2 pi)
NEAR_ROOT_RAD = (1e-4, 1e-3)  # start angles of the near-root check of the conventional method
NEAR_ROOT_TARGETS = 5


def _two_axes(axes: str):
    def solve(chain, T, **kw):
        return solve_proposed(chain, T, orientation_axes=axes, **kw)

    return solve


# Methods without the symbolic one (its derivation takes tens of seconds): name -> solve(chain, T, **kw).
METHODS = {
    "conventional": solve_conventional,
    "conventional-scaled": solve_conventional_scaled,
    "proposed": solve_proposed,
    "proposed-no": _two_axes("no"),
    "proposed-na": _two_axes("na"),
    "proposed-oa": _two_axes("oa"),
}


def _per_iteration_ms(solve, chain, T, iterations: int) -> float:
    samples = []
    for _ in range(TIMING_REPEATS):
        t0 = time.perf_counter()
        r = solve(chain, T, seed=np.zeros(chain.dof), max_iterations=iterations, tolerance=NEVER)
        samples.append((time.perf_counter() - t0) / max(r.iterations, 1))
    return float(np.median(samples) * 1e3)


def perturbed_target(T: np.ndarray, size: float, rng: np.random.Generator) -> np.ndarray:
    """``T`` turned by ``size`` [rad] about a random axis (in the tool frame) and moved ``size`` [m]."""
    k = rng.normal(size=3)
    K = skew(k / np.linalg.norm(k))
    u = rng.normal(size=3)
    out = T.copy()
    out[:3, :3] = T[:3, :3] @ (np.eye(3) + np.sin(size) * K + (1.0 - np.cos(size)) * K @ K)
    out[:3, 3] += size * u / np.linalg.norm(u)
    return out


def count_branches(qs: list[np.ndarray]) -> int:
    """Number of distinct configurations (revolute joints compared modulo 2 pi, BRANCH_RAD apart)."""
    seen: list[np.ndarray] = []
    for q in qs:
        if not any(np.abs((q - b + np.pi) % (2 * np.pi) - np.pi).max() < BRANCH_RAD for b in seen):
            seen.append(q)
    return len(seen)


def near_root(chain, rng: np.random.Generator, count: int = NEAR_ROOT_TARGETS) -> list[dict]:
    """The conventional method started at a root q of a target turned by a small angle (position exact).

    For each start angle in NEAR_ROOT_RAD and ``count`` random roots: the literal method's angle
    error after PAPER_BUDGET and PAPER_BUDGET + 1 iterations (a period-2 orbit keeps both at the
    start angle), the largest joint change between those two and between iterations PAPER_BUDGET - 1
    and PAPER_BUDGET + 1, and the iterations the scaled method needs.
    """
    out = []
    for angle in NEAR_ROOT_RAD:
        for _ in range(count):
            q_root = chain.random_configurations(rng, 1)[0]
            T = perturbed_target(chain.forward(q_root), angle, rng)
            T[:3, 3] = chain.forward(q_root)[:3, 3]  # orientation only
            runs = [solve_conventional(chain, T, seed=q_root, max_iterations=n, tolerance=PAPER_TOLERANCE)
                    for n in (PAPER_BUDGET - 1, PAPER_BUDGET, PAPER_BUDGET + 1)]
            scaled = solve_conventional_scaled(chain, T, seed=q_root, max_iterations=PAPER_BUDGET,
                                               tolerance=PAPER_TOLERANCE)
            out.append({"start_rad": angle, "literal_angle_rad": [r.angle_error_rad for r in runs[1:]],
                        "literal_step_rad": float(np.abs(runs[2].q - runs[1].q).max()),
                        "literal_two_step_rad": float(np.abs(runs[2].q - runs[0].q).max()),
                        "literal_success": bool(runs[1].success),
                        "scaled_success": bool(scaled.success), "scaled_iterations": int(scaled.iterations)})
    return out


def to_tolerance(chain, T: np.ndarray, methods: dict = METHODS) -> dict:
    """Per method: {success, iterations, q} solving ``T`` from q = 0 with the common 1e-5 rule."""
    out = {}
    for name, solve in methods.items():
        r = solve(chain, T, seed=np.zeros(chain.dof), max_iterations=PAPER_BUDGET, tolerance=PAPER_TOLERANCE)
        out[name] = {"success": bool(r.success), "iterations": int(r.iterations), "q": r.q.tolist()}
    return out


def perturbation_spread(chain, T: np.ndarray, count: int, rng: np.random.Generator, methods: dict = METHODS,
                        iterations: int = ITERATIONS) -> dict:
    """Solve ``count`` targets moved by PERTURBATION from ``T``, from q = 0, with each method.

    Returns {"size", "count", "methods": {name: {"iterations": [...] (None: not converged within
    PAPER_BUDGET), "converged", "min", "median", "max", "branches"}}, "proposed_histories": [...]}
    where the histories are |eq. 38| over ``iterations`` steps of the proposed method (for the plot).
    """
    targets = [perturbed_target(T, PERTURBATION, rng) for _ in range(count)]
    out = {"size": PERTURBATION, "count": count, "methods": {}, "proposed_histories": []}
    for name, solve in methods.items():
        its, qs = [], []
        for P in targets:
            r = solve(chain, P, seed=np.zeros(chain.dof), max_iterations=PAPER_BUDGET, tolerance=PAPER_TOLERANCE)
            its.append(int(r.iterations) if r.success else None)
            if r.success:
                qs.append(r.q)
        done = [i for i in its if i is not None]
        out["methods"][name] = {
            "iterations": its, "converged": len(done),
            "min": min(done) if done else None, "median": float(np.median(done)) if done else None,
            "max": max(done) if done else None, "branches": count_branches(qs),
        }
    for P in targets:
        history = [paper_metric(P, chain.forward(np.zeros(chain.dof)))]
        solve_proposed(chain, P, seed=np.zeros(chain.dof), max_iterations=iterations, tolerance=NEVER, history=history)
        out["proposed_histories"].append(history)
    return out


def figure7_data(iterations: int = ITERATIONS, perturb: int = 0, seed: int = 0) -> dict:
    chain = load_robot("irb4600")
    T = eq48_target()
    _, derive_s = symbolic_jacobian(chain)
    start = paper_metric(T, chain.forward(np.zeros(chain.dof)))
    methods = {}
    for name, solve in (*METHODS.items(), ("symbolic", solve_symbolic)):
        history = [start]
        r = solve(chain, T, seed=np.zeros(chain.dof), max_iterations=iterations, tolerance=NEVER, history=history)
        methods[name] = {"history": history, "ms_per_iteration": _per_iteration_ms(solve, chain, T, iterations),
                         "final_position_error_m": r.position_error_m, "final_angle_error_rad": r.angle_error_rad}
    r = solve_production(chain, T, seed=np.zeros(chain.dof))
    methods["symbolic"]["derivation_s"] = derive_s
    data = {"target": T.tolist(), "iterations": iterations, "methods": methods,
            "production": {"iterations": r.iterations, "paper_metric": r.paper_metric,
                           "position_error_m": r.position_error_m, "angle_error_rad": r.angle_error_rad},
            "to_tolerance": {"eq48": to_tolerance(chain, T),
                             "eq48_sqrt_half": to_tolerance(chain, eq48_target_sqrt_half())},
            "sqrt_half_max_abs_diff": float(np.abs(eq48_target_sqrt_half() - T).max()),
            "near_root": near_root(chain, np.random.default_rng(seed)), "seed": seed}
    if perturb:
        rng = np.random.default_rng(seed)
        data["perturbation"] = perturbation_spread(chain, T, perturb, rng, iterations=iterations)
        data["perturbation"]["seed"] = seed
    return data


STYLE = {"conventional": ("C0", "-"), "conventional-scaled": ("C0", "--"), "proposed": ("C1", "-"),
         "proposed-no": ("C2", "-"), "proposed-na": ("C2", "--"), "proposed-oa": ("C2", ":"), "symbolic": ("C3", "-")}


def plot(data: dict, out_png: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spread = data.get("perturbation")
    fig, axes = plt.subplots(1, 2 if spread else 1, figsize=(12.5 if spread else 7.5, 4.6), dpi=120, squeeze=False)
    ax = axes[0, 0]
    if spread:
        for k, h in enumerate(spread["proposed_histories"]):
            ax.semilogy(range(len(h)), np.maximum(np.array(h), 1e-17), color="0.75", lw=0.7, zorder=1,
                        label=f"proposed, {spread['count']} targets moved by {spread['size']:g}" if k == 0 else None)
    for name, m in data["methods"].items():
        h = np.maximum(np.array(m["history"]), 1e-17)
        colour, line = STYLE.get(name, ("k", "-"))
        ax.semilogy(range(len(h)), h, color=colour, ls=line, marker="o", ms=2.5, zorder=2,
                    label=f"{name} ({m['ms_per_iteration']:.3f} ms/iter)")
    ax.set_xlabel("iteration")
    ax.set_ylabel("norm of eq. 38")
    ax.set_title("Figure 7 reproduced: IRB 4600, eq. 48 target, q0 = 0")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    if spread:
        ax = axes[0, 1]
        names = list(spread["methods"])
        for k, name in enumerate(names):
            m = spread["methods"][name]
            its = [i for i in m["iterations"] if i is not None]
            ax.scatter(its, np.full(len(its), k) + np.random.default_rng(k).uniform(-0.15, 0.15, len(its)), s=9,
                       color=STYLE.get(name, ("k", "-"))[0])
            ax.text(PAPER_BUDGET + 2, k, f"{m['converged']}/{spread['count']}, {m['branches']} branch(es)",
                    va="center", fontsize=7)
        eq48 = data["to_tolerance"]["eq48"]
        ax.scatter([eq48[n]["iterations"] for n in names if eq48[n]["success"]],
                   [k for k, n in enumerate(names) if eq48[n]["success"]], marker="x", color="k", s=30,
                   label="eq. 48 as projected (Figure 7's target)")
        ax.set_yticks(range(len(names)), names, fontsize=8)
        ax.set_ylim(-0.6, len(names) - 0.4)
        ax.set_xlim(0, PAPER_BUDGET + 30)
        ax.set_xlabel(f"iterations to 1e-5 (budget {PAPER_BUDGET}; unconverged not shown)")
        ax.set_title(f"{spread['count']} targets moved by {spread['size']:g} m / rad from eq. 48")
        ax.grid(True, axis="x", alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out


def run_figure7(out_png: str, as_json: bool = False, perturb: int = 0, seed: int = 0) -> dict:
    data = figure7_data(perturb=perturb, seed=seed)
    path = plot(data, out_png)
    if as_json:
        print(json.dumps(data))
        return data
    names = list(data["methods"])
    print("Figure 7: norm of eq. 38 per iteration, IRB 4600, eq. 48 target, q0 = 0")
    print("conventional-scaled: half of eq. 29's orientation error; proposed-<pair>: the two-axis error of "
          "eq. 38's text (proposed: the three printed rows)")
    print("iter " + " ".join(f"{n:>19}" for n in names))
    for i in range(data["iterations"] + 1):
        print(f"{i:4d} " + " ".join(f"{data['methods'][n]['history'][i]:19.3e}" for n in names))
    for n in names:
        m = data["methods"][n]
        extra = f", derivation {m['derivation_s']:.1f} s once" if "derivation_s" in m else ""
        print(f"{n:>19}: {m['ms_per_iteration']:.3f} ms per iteration{extra}; final position "
              f"{m['final_position_error_m']:.2e} m, angle {m['final_angle_error_rad']:.2e} rad")
    p = data["production"]
    print(f"         production: {p['iterations']} iterations to |eq. 38| = {p['paper_metric']:.1e}")
    print(f"iterations to position and angle <= {PAPER_TOLERANCE:g} (budget {PAPER_BUDGET}), eq. 48 as projected "
          f"onto SO(3) | with 1/sqrt(2) for 0.707 (at most {data['sqrt_half_max_abs_diff']:.1e} apart):")
    for n, a in data["to_tolerance"]["eq48"].items():
        b = data["to_tolerance"]["eq48_sqrt_half"][n]
        same = count_branches([np.array(a["q"]), np.array(b["q"])]) == 1
        show = lambda r: str(r["iterations"]) if r["success"] else "not converged"  # noqa: E731
        branch = "" if not (a["success"] and b["success"]) else ("; same branch" if same else "; another branch")
        print(f"{n:>19}: {show(a):>13} | {show(b):>13}{branch}")
    print(f"conventional started at a root of a target turned by a small angle (seed of the roots: {seed}); "
          f"angle error after {PAPER_BUDGET} | {PAPER_BUDGET + 1} iterations as printed, largest joint change "
          f"over one | two iterations, iterations of conventional-scaled:")
    for r in data["near_root"]:
        a, b = r["literal_angle_rad"]
        scaled = r["scaled_iterations"] if r["scaled_success"] else "not converged"
        print(f"  start {r['start_rad']:.0e} rad: {a:.3e} | {b:.3e} rad, {r['literal_step_rad']:.1e} | "
              f"{r['literal_two_step_rad']:.1e} rad; scaled {scaled}")
    spread = data.get("perturbation")
    if spread:
        print(f"{spread['count']} targets moved by {spread['size']:g} m and rad from eq. 48 (seed {spread['seed']}):")
        for n, m in spread["methods"].items():
            span = f"iterations {m['min']}-{m['max']} (median {m['median']:g})" if m["converged"] else "none converged"
            print(f"{n:>19}: converged {m['converged']}/{spread['count']}, {span}, {m['branches']} IK branch(es)")
    print(f"wrote {path}")
    return data
