"""IK benchmark after TRAC-IK's protocol (Beeson & Ames 2015), every solver in one run.

Configurations are drawn uniformly within the joint limits, mapped through FK, and solved from
the mid-limits seed (``nominal``) and from random seeds with restarts (``random-restarts``),
at each tolerance. Every solver is judged on the same measures: position error [m] and
geodesic angle [rad] both <= tolerance. Timings are wall-clock per public call (input checks
included), single thread; they are reported, never asserted.
"""

from __future__ import annotations

import json
import platform
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from app.ik.batched import solve_batch
from app.ik.conventional import solve_conventional, solve_conventional_scaled
from app.ik.production import ProductionSolver
from app.ik.proposed import solve_proposed
from app.ik.result import IKResult
from app.ik.symbolic import solve_symbolic
from app.io_paths import atomic_write_text
from app.kinematics import load_robot, robot_urdf

TOLERANCES = (1e-5, 1e-10)
SEED_MODES = ("nominal", "random-restarts")
PAPER_MAX_ITERATIONS = 100
HALF_STEP = 0.5  # alpha of conventional-half-step
PAPER_METHODS = ("conventional", "conventional-scaled", "conventional-half-step", "proposed", "symbolic")
RESTART_ATTEMPTS = 3  # random seeds for solvers without restarts of their own (random-restarts mode)
LIMIT_SLACK = 1e-9


@dataclass
class BenchConfig:
    robots: tuple[str, ...] = ("irb4600", "kuka_iiwa", "franka_panda")
    poses: int = 10_000
    paper_poses: int = 100  # numpy paper methods and PyBullet are slow: a subsample of the same targets
    symbolic_poses: int = 10  # 20 ms per iteration: nominal seeds only
    seed: int = 0
    solvers: tuple[str, ...] = ("production", "trac-ik", "pybullet", "conventional", "conventional-scaled",
                                "conventional-half-step", "proposed", "symbolic")
    batched: bool = True
    tolerances: tuple[float, ...] = TOLERANCES
    seed_modes: tuple[str, ...] = SEED_MODES
    urdf: Path | None = None  # a custom robot: URDF with base and tip links
    base_link: str | None = None
    tip_link: str | None = None


def _with_restarts(solve_once, chain, rng: np.random.Generator, seed_mode: str):
    """Wrap a single-attempt solver: one try from the nominal seed, or up to N random seeds."""

    def solve(T: np.ndarray) -> tuple[IKResult, int, None]:
        if seed_mode == "nominal":
            return solve_once(T, chain.mid_limits), 0, None
        best = None
        for attempt in range(RESTART_ATTEMPTS):
            r = solve_once(T, chain.random_configurations(rng, 1)[0])
            if (
                best is None
                or r.position_error_m + r.angle_error_rad < best.position_error_m + best.angle_error_rad
            ):
                best = r
            if r.success:
                return r, attempt, None
        return best, RESTART_ATTEMPTS - 1, None

    return solve


def _make_solver(name: str, chain, urdf: Path, tolerance: float, seed_mode: str, rng, sim):
    if name == "production":
        solver = ProductionSolver(chain, tolerance=tolerance, rng=rng)

        def solve(T):
            seed = chain.mid_limits if seed_mode == "nominal" else chain.random_configurations(rng, 1)[0]
            r = solver.solve(T, seed)
            return r, r.restarts, None

        return solve
    if name == "trac-ik":
        from pipelines.ik_references import TracIKReference

        ref = TracIKReference(chain, urdf, epsilon=tolerance)

        def solve(T):
            seed = chain.mid_limits if seed_mode == "nominal" else chain.random_configurations(rng, 1)[0]
            r = ref.solve(T, seed)
            return r, 0, ref.last_claimed

        return solve
    if name == "pybullet":
        from pipelines.ik_references import PyBulletReference

        ref = PyBulletReference(chain, urdf, sim)
        return _with_restarts(lambda T, s: ref.solve(T, s, tolerance), chain, rng, seed_mode)
    paper = {
        "conventional": solve_conventional,  # eq. 29 as printed, alpha = 1
        "conventional-scaled": solve_conventional_scaled,  # half of eq. 29's orientation error, alpha = 1
        "conventional-half-step": lambda chain, T, **kw: solve_conventional(
            chain, T, alpha=np.full(chain.dof, HALF_STEP), name="conventional-half-step", **kw),
        "proposed": solve_proposed,
        "symbolic": solve_symbolic,
    }[name]
    return _with_restarts(
        lambda T, s: paper(chain, T, seed=s, max_iterations=PAPER_MAX_ITERATIONS, tolerance=tolerance),
        chain,
        rng,
        seed_mode,
    )


def _poses_for(name: str, config: BenchConfig) -> int:
    if name == "symbolic":
        return min(config.symbolic_poses, config.poses)
    if name in PAPER_METHODS or name == "pybullet":
        return min(config.paper_poses, config.poses)
    return config.poses


def bench_robot(robot: str, chain, urdf: Path, config: BenchConfig, sim, progress=None) -> list[dict]:
    rng = np.random.default_rng(config.seed)
    Q = chain.random_configurations(rng, config.poses)
    targets = chain.forward_batch(Q)
    rows = []
    for tolerance in config.tolerances:
        for seed_mode in config.seed_modes:
            for name in config.solvers:
                if name == "symbolic" and (chain.dof > 6 or seed_mode != "nominal"):
                    continue  # sympy's expansion of a 7-joint product is minutes of derivation per robot
                count = _poses_for(name, config)
                solve = _make_solver(
                    name, chain, urdf, tolerance, seed_mode, np.random.default_rng(config.seed + 1), sim
                )
                solve(targets[0])  # warm-up: JIT compilation, symbolic derivation
                times, ok, iters, restarts, violations, claimed = [], 0, [], [], 0, 0
                for T in targets[:count]:
                    t0 = time.perf_counter()
                    r, n_restarts, own_claim = solve(T)
                    times.append(time.perf_counter() - t0)
                    claimed += bool(own_claim)
                    ok += r.success
                    iters.append(r.iterations)
                    restarts.append(n_restarts)
                    if r.success and (
                        np.any(r.q < chain.lower - LIMIT_SLACK) or np.any(r.q > chain.upper + LIMIT_SLACK)
                    ):
                        violations += 1
                times_ms = np.array(times) * 1e3
                rows.append(
                    {
                        "robot": robot,
                        "solver": name,
                        "tolerance": tolerance,
                        "seed_mode": seed_mode,
                        "poses": count,
                        "solve_rate": ok / count,
                        "median_ms": float(np.median(times_ms)),
                        "p95_ms": float(np.percentile(times_ms, 95)),
                        "mean_ms": float(np.mean(times_ms)),
                        "single_thread_solves_per_s": float(1e3 / np.mean(times_ms)),
                        "mean_iterations": float(np.mean(iters)),
                        "mean_restarts": float(np.mean(restarts)),
                        "limit_violations": int(violations),
                    }
                )
                if name == "trac-ik":  # TRAC-IK's own success test (per-component twist <= epsilon)
                    rows[-1]["claimed_rate"] = claimed / count
                if progress:
                    progress(rows[-1])
    if not config.batched:
        return rows
    # Batched throughput: the production solver over every target at once, both backends.
    solve_batch(chain, targets[:4])  # warm-up: JIT compilation
    for tolerance, backend in ((t, b) for t in config.tolerances for b in ("compiled", "numpy")):
        t0 = time.perf_counter()
        res = solve_batch(chain, targets, rng=np.random.default_rng(config.seed + 2), tolerance=tolerance,
                          backend=backend)
        dt = time.perf_counter() - t0
        outside = (np.any(res.q < chain.lower - LIMIT_SLACK, axis=1)
                   | np.any(res.q > chain.upper + LIMIT_SLACK, axis=1))
        row = {
            "robot": robot, "solver": f"batched-{backend}", "tolerance": tolerance, "seed_mode": "nominal",
            "poses": config.poses, "solve_rate": res.solve_rate, "median_ms": float("nan"), "p95_ms": float("nan"),
            "mean_ms": dt * 1e3 / config.poses, "single_thread_solves_per_s": float("nan"),
            "mean_iterations": float(np.mean(res.iterations)), "mean_restarts": float("nan"),
            "limit_violations": int(np.sum(res.success & outside)), "batched_solves_per_s": config.poses / dt,
        }
        rows.append(row)
        if progress:
            progress(row)
    return rows


def machine_info() -> dict:
    import os

    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "date_utc": datetime.now(UTC).strftime("%Y-%m-%d %H:%M"),
    }


def run_bench(config: BenchConfig, progress=None) -> dict:
    from app.sim import BulletClient

    all_rows = []
    with BulletClient() as sim:
        if config.urdf is not None:
            from app.kinematics import chain_from_urdf

            chain = chain_from_urdf(config.urdf, config.base_link, config.tip_link)
            all_rows += bench_robot(chain.name, chain, Path(config.urdf), config, sim, progress)
        else:
            for robot in config.robots:
                urdf, _, _ = robot_urdf(robot)
                all_rows += bench_robot(robot, load_robot(robot), urdf, config, sim, progress)
    return {
        "machine": machine_info(),
        "config": {k: (str(v) if isinstance(v, Path) else v) for k, v in config.__dict__.items()},
        "rows": all_rows,
    }


def format_table(rows: list[dict]) -> str:
    """A markdown table of benchmark rows."""
    head = (
        "| robot | solver | tol | seeds | poses | solved | median ms | p95 ms | mean it | "
        "limit viol. | batched solves/s |"
    )
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        batched = f"{r['batched_solves_per_s']:,.0f}" if "batched_solves_per_s" in r else ""
        med = "" if np.isnan(r["median_ms"]) else f"{r['median_ms']:.3f}"
        p95 = "" if np.isnan(r["p95_ms"]) else f"{r['p95_ms']:.3f}"
        lines.append(
            f"| {r['robot']} | {r['solver']} | {r['tolerance']:g} | {r['seed_mode']} | {r['poses']} | "
            f"{100 * r['solve_rate']:.2f} % | {med} | {p95} | {r['mean_iterations']:.1f} | "
            f"{r['limit_violations']} | {batched} |"
        )
    return "\n".join(lines)


def write_outputs(result: dict, json_path: Path | None) -> None:
    if json_path is not None:
        json_path = Path(json_path)
        atomic_write_text(json_path, json.dumps(result["rows"], indent=1))
        atomic_write_text(
            json_path.with_suffix(".meta.json"),
            json.dumps({"machine": result["machine"], "config": result["config"]}, indent=1),
        )
