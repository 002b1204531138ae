"""`graspdemo paper --table3`: the paper's Table-3, in the simulated cell.

For random reachable targets (poses of the paper's end frame, DH frame 6, the URDF's ``flange``
link, for random joint vectors whose arm pose and joint path from home stay clear of the floor),
each IK solver runs from the paper's start, the null joint vector; the simulated arm is then
driven to the solution under position control (force-limited motors, gravity on) until it
settles, held a further HOLD_STEPS, and the flange pose is read back from PyBullet. A solver's
answer may be another IK branch whose joint path sweeps through the floor: the arm's collisions
with the scenery are switched off for this experiment, so the table measures IK and tracking,
and each row reports the path's clearance (negative: a real cell would have hit the floor). The
eq. 38 norm between target and read-back pose is what the paper tabulates; the same norm on the
solver's own forward kinematics separates solver error from tracking error.

The conventional method runs three ways: as the paper prints it (eq. 29, alpha = 1), with the
usual orientation error (half of eq. 29's, ``conventional-scaled``) and with alpha = 1/2 on the
printed error (``conventional-half-step``). The paper's 99.84 % compares with the first.
"""

from __future__ import annotations

import json

import numpy as np

from app.ik import ProductionSolver, solve_conventional, solve_conventional_scaled, solve_proposed
from app.kinematics import chain_from_urdf
from app.paper import PAPER_TABLE3
from app.sim.config import CellConfig
from app.sim.world import World
from app.spatial import angle_between, matrix_to_rpy, paper_metric

SOLVERS = ("conventional", "conventional-scaled", "conventional-half-step", "proposed", "production")
CONVENTIONAL = ("conventional", "conventional-scaled", "conventional-half-step")
HALF_STEP = 0.5  # alpha of conventional-half-step (every joint)
MEASURES = {"eq38_sim": "eq. 38 norm", "position_error_m": "position [m]", "angle_error_rad": "angle [rad]"}
PAPER_ITERATIONS = 100  # iteration budget of the paper's two methods
PAPER_TOLERANCE = 1e-5
MIN_TIP_HEIGHT_M = 0.5
MIN_CLEARANCE_M = 0.05
MAX_TARGET_DRAWS = 500
HOLD_STEPS = 240  # extra steps held after settling, so the read-back is the steady state


def draw_targets(world: World, chain, count: int, rng: np.random.Generator) -> list[np.ndarray]:
    """``count`` poses of ``chain``'s tip for random joint vectors: the tip at least
    MIN_TIP_HEIGHT_M up, arm and the joint path from home at least MIN_CLEARANCE_M from the scenery."""
    home = np.asarray(world.config.arm.home_q, dtype=float)
    targets = []
    for _ in range(MAX_TARGET_DRAWS):
        if len(targets) == count:
            break
        q = chain.random_configurations(rng, 1)[0]
        T = chain.forward(q)
        if T[2, 3] < MIN_TIP_HEIGHT_M or world.path_clearance(home, q) < MIN_CLEARANCE_M:
            continue
        targets.append(T)
    if len(targets) < count:
        raise ValueError(f"table3: drew {len(targets)} usable targets of {count} in {MAX_TARGET_DRAWS} tries")
    return targets


def drive_and_read(world: World, q, link: int) -> tuple[np.ndarray, bool, int]:
    """From home, drive to ``q`` with position control, settle, hold; return (the pose of ``link``
    read from PyBullet, settled, steps)."""
    world.arm.reset(world.config.arm.home_q)
    move = world.arm.move_joints(q)
    world.arm.command(world.arm.target, np.zeros(6))
    world.step(HOLD_STEPS)
    return world.sim.link_pose(world.robot, link), move.ok, move.steps + HOLD_STEPS


def table3_rows(count: int = 5, seed: int = 0) -> tuple[list[dict], dict]:
    rng = np.random.default_rng(seed)
    cell = CellConfig(belt=None, bins=None)
    rows = []
    with World(cell, rng=rng) as world:
        world.set_arm_collisions(False)
        chain = chain_from_urdf(world.urdf_path, "base_link", "flange", name=cell.robot.model)
        flange = world.sim.link_index(world.robot, "flange")
        production = ProductionSolver(chain, tolerance=1e-10, rng=rng)
        targets = draw_targets(world, chain, count, rng)
        home = np.asarray(cell.arm.home_q, dtype=float)
        q0 = np.zeros(chain.dof)
        for k, T in enumerate(targets):
            row = {"test": k + 1, "target": T.tolist(), "target_xyz_m": T[:3, 3].tolist(),
                   "target_rpy_rad": matrix_to_rpy(T[:3, :3]).tolist()}
            paper = {"seed": q0, "max_iterations": PAPER_ITERATIONS, "tolerance": PAPER_TOLERANCE}
            results = {
                "conventional": solve_conventional(chain, T, **paper),
                "conventional-scaled": solve_conventional_scaled(chain, T, **paper),
                "conventional-half-step": solve_conventional(chain, T, alpha=np.full(chain.dof, HALF_STEP),
                                                             name="conventional-half-step", **paper),
                "proposed": solve_proposed(chain, T, **paper),
                "production": production.solve(T, q0),
            }
            for name in SOLVERS:
                r = results[name]
                clearance = world.path_clearance(home, r.q)
                T_sim, settled, steps = drive_and_read(world, r.q, flange)
                row[name] = {
                    "eq38_sim": paper_metric(T, T_sim),
                    "eq38_solver": r.paper_metric,
                    "position_error_m": float(np.linalg.norm(T[:3, 3] - T_sim[:3, 3])),
                    "angle_error_rad": angle_between(T[:3, :3], T_sim[:3, :3]),
                    "solver_success": r.success, "iterations": r.iterations, "q": r.q.tolist(),
                    "settled": settled, "steps": steps, "path_clearance_m": clearance,
                }
            rows.append(row)
        meta = {"seed": seed, "renderer": world.renderer, "time_step_s": cell.time_step_s,
                "hold_steps": HOLD_STEPS, "position_gain": cell.arm.position_gain}
    return rows, meta


def reductions(rows: list[dict]) -> dict:
    """Mean error of the proposed method relative to each conventional variant, per measure:
    {variant: {measure: percent reduction of the mean (100 = no error left; negative = larger)}}."""
    out = {}
    for variant in CONVENTIONAL:
        out[variant] = {}
        for key in MEASURES:
            conv = np.mean([r[variant][key] for r in rows])
            prop = np.mean([r["proposed"][key] for r in rows])
            out[variant][key] = float(100 * (1 - prop / conv))
    return out


def run_table3(count: int = 5, seed: int = 0, as_json: bool = False) -> list[dict]:
    rows, meta = table3_rows(count, seed)
    if as_json:
        print(json.dumps(rows))
        return rows
    print(f"Table-3 in the simulated cell: {count} random reachable targets (seed {seed}); every solver starts "
          "from q = 0; the arm is driven there under position control and the flange pose read back from PyBullet.")
    print("conventional: eq. 29 as printed, alpha = 1; -scaled: half its orientation error (the usual one); "
          "-half-step: alpha = 1/2")
    print("eq. 38 norm, target vs. simulated flange (solver's own FK in brackets); paper's Coppelia values beside")
    short = {"conventional": "conventional", "conventional-scaled": "conv.-scaled",
             "conventional-half-step": "conv.-half-step", "proposed": "proposed", "production": "production"}
    print(f"{'test':>4}  " + "  ".join(f"{short[n]:>20}" for n in SOLVERS)
          + f"  {'paper conv.':>11}  {'paper prop.':>11}")
    for row in rows:
        cells = [f"{row[n]['eq38_sim']:.3e} [{row[n]['eq38_solver']:.1e}]"
                 + ("" if row[n]["solver_success"] else "*") for n in SOLVERS]
        i = row["test"] - 1
        paper = [f"{PAPER_TABLE3[n][i]:>11.3e}" if i < 5 else f"{'':>11}" for n in ("conventional", "proposed")]
        print(f"{row['test']:>4}  " + "  ".join(f"{c:>20}" for c in cells) + "  " + "  ".join(paper))
    for name in SOLVERS:
        values = np.array([r[name]["eq38_sim"] for r in rows])
        pos = np.array([r[name]["position_error_m"] for r in rows])
        iters = [r[name]["iterations"] for r in rows if r[name]["solver_success"]]
        span = f", iterations {min(iters)}-{max(iters)}" if iters and name != "production" else ""
        ang = np.array([r[name]["angle_error_rad"] for r in rows])
        print(f"{name:>22}: eq. 38 mean {values.mean():.3e}, median {np.median(values):.3e}; position mean "
              f"{pos.mean():.2e} m, max {pos.max() * 1e3:.3f} mm; angle mean {ang.mean():.2e} rad; solver converged "
              f"{sum(r[name]['solver_success'] for r in rows)}/{len(rows)}{span}")
    print("proposed vs each conventional variant: reduction of the mean error (the paper: 99.84 % on eq. 38 "
          "against eq. 29 as printed)")
    for variant, by_measure in reductions(rows).items():
        print(f"{variant:>22}: " + ", ".join(f"{MEASURES[k]} {v:.4f} %" for k, v in by_measure.items()))
    print("* = the solver reported no convergence within its budget")
    blocked = [(r["test"], n) for r in rows for n in SOLVERS if r[n]["path_clearance_m"] < 0]
    if blocked:
        print("joint paths through the floor (arm collisions off for this table): "
              + ", ".join(f"test {t} {n}" for t, n in blocked))
    return rows
