"""`graspdemo ik`, `graspdemo ik-bench` and `graspdemo make-urdf`."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from app.io_paths import atomic_write_text, check_output_file
from app.spatial import as_transform, pose_to_transform

SOLVER_NAMES = ("production", "conventional", "proposed", "symbolic")


def parse_target(text: str) -> np.ndarray:
    """A 4x4 matrix as a JSON nested list, or 'x,y,z,roll,pitch,yaw' in [m] and [rad]."""
    text = text.strip()
    if text.startswith("["):
        try:
            value = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"--target: not valid JSON ({exc.msg}); expected a 4x4 nested list") from None
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise ValueError("--target: expected a 4x4 nested list of numbers") from None
        if arr.shape != (4, 4):
            raise ValueError(f"--target: expected a 4x4 nested list, got shape {arr.shape}")
        return as_transform(arr, name="--target")
    parts = text.split(",")
    try:
        values = [float(v) for v in parts]
    except ValueError:
        raise ValueError(f"--target: expected 'x,y,z,roll,pitch,yaw' numbers, got {text!r}") from None
    if len(values) != 6:
        raise ValueError(f"--target: expected 6 comma-separated values x,y,z,roll,pitch,yaw, got {len(values)}")
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"--target: non-finite value in {text!r}")
    return pose_to_transform(values)


def parse_vector(text: str, name: str) -> np.ndarray:
    """Comma-separated numbers or a flat JSON list, all finite."""
    try:
        value = json.loads(text) if text.strip().startswith("[") else [float(v) for v in text.split(",")]
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name}: expected comma-separated numbers or a JSON list, got {text!r}") from None
    if arr.ndim != 1:
        raise ValueError(f"{name}: expected a flat list of numbers, got {text!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: non-finite value in {text!r}")
    return arr


def _add_robot_args(p, default_robot: str | None) -> None:
    from app.kinematics import ROBOT_NAMES

    p.add_argument("--robot", choices=ROBOT_NAMES, default=None,
                   help=f"a named robot (default {default_robot})" if default_robot else "a named robot")
    p.add_argument("--urdf", type=Path, help="your own robot: a URDF file (with --base and --tip)")
    p.add_argument("--base", help="base link of the chain in --urdf")
    p.add_argument("--tip", help="tip link of the chain in --urdf")


def _chain_from_args(args):
    from app.kinematics import chain_from_urdf, load_robot

    if args.urdf is not None:
        if args.robot:
            raise ValueError("--robot and --urdf are exclusive: give one")
        if not args.base or not args.tip:
            raise ValueError("--urdf needs --base LINK and --tip LINK")
        try:
            return chain_from_urdf(args.urdf, args.base, args.tip)
        except ValueError as exc:  # the reader's messages start "urdf FILE: ..."
            raise ValueError(f"--urdf {str(exc).removeprefix('urdf ')}") from None
    if args.base or args.tip:
        raise ValueError("--base and --tip name links of --urdf; give --urdf FILE too")
    return load_robot(args.robot or "irb4600")


def _check_count(value: int, option: str, minimum: int) -> None:
    if value < minimum:
        raise ValueError(f"{option}: expected an integer >= {minimum}, got {value}")


def register(sub) -> None:
    p = sub.add_parser("ik", help="solve inverse kinematics for one target pose")
    _add_robot_args(p, "irb4600")
    p.add_argument("--target", required=True, help="4x4 JSON nested list, or x,y,z,roll,pitch,yaw [m, rad]")
    p.add_argument("--seed", help="initial joint values (comma-separated or JSON list); default mid-limits")
    p.add_argument("--solver", choices=SOLVER_NAMES, default="production")
    p.add_argument("--tolerance", type=float, default=None, help="position [m] and angle [rad] tolerance")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_ik)

    b = sub.add_parser("ik-bench", help="IK benchmark (TRAC-IK's protocol) against TRAC-IK and PyBullet")
    _add_robot_args(b, "all three")
    b.add_argument("--poses", type=int, default=10_000, help="configurations per robot (default 10000)")
    b.add_argument("--paper-poses", type=int, default=100,
                   help="subsample for the numpy paper methods and PyBullet (default 100)")
    b.add_argument("--symbolic-poses", type=int, default=10, help="subsample for the symbolic method (default 10)")
    b.add_argument("--solvers", default=None, help="comma-separated subset of solvers")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--json", type=Path, metavar="OUT", help="write the rows as JSON")
    b.add_argument("--markdown", type=Path, metavar="OUT.md", help="also write the table as markdown")
    b.set_defaults(func=run_bench)

    u = sub.add_parser("make-urdf", help="regenerate assets/urdf/irb4600.urdf from assets/robots/irb4600.toml")
    u.add_argument("--out", type=Path, default=None)
    u.set_defaults(func=run_make_urdf)


def run_ik(args) -> int:
    from app.ik import SOLVERS

    chain = _chain_from_args(args)
    T = parse_target(args.target)
    seed = None
    if args.seed is not None:
        seed = chain.check_within_limits(parse_vector(args.seed, "--seed"), name="--seed")
    options = {}
    if args.tolerance is not None:
        if not (math.isfinite(args.tolerance) and args.tolerance > 0):
            raise ValueError(f"--tolerance: expected a positive number, got {args.tolerance:g}")
        options["tolerance"] = args.tolerance
    result = SOLVERS[args.solver](chain, T, seed=seed, **options)
    out = result.as_dict()
    out["robot"] = chain.name
    out["joint_names"] = list(chain.joint_names)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"robot {chain.name} ({chain.dof} joints, {chain.base_link} -> {chain.tip_link}), solver {result.solver}")
        print("q [rad|m]: " + ", ".join(f"{v:+.9f}" for v in result.q))
        print(f"success {result.success}  iterations {result.iterations}  restarts {result.restarts}")
        print(f"position error {result.position_error_m:.3e} m  angle error {result.angle_error_rad:.3e} rad  "
              f"paper metric (|eq. 38|) {result.paper_metric:.3e}")
    return 0 if result.success else 1


def run_bench(args) -> int:
    from pipelines.ik_bench import BenchConfig, format_table, write_outputs
    from pipelines.ik_bench import run_bench as bench

    _check_count(args.poses, "--poses", 1)
    _check_count(args.paper_poses, "--paper-poses", 1)
    _check_count(args.symbolic_poses, "--symbolic-poses", 1)
    _check_count(args.seed, "--seed", 0)
    config = BenchConfig(poses=args.poses, paper_poses=args.paper_poses, symbolic_poses=args.symbolic_poses,
                         seed=args.seed)
    if args.solvers is not None:
        names = tuple(s.strip() for s in args.solvers.split(","))
        bad = [n for n in names if n not in config.solvers]
        if bad:
            raise ValueError(f"--solvers: unknown {bad}; valid are {list(config.solvers)}")
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValueError(f"--solvers: {repeated} given more than once")
        config.solvers = names
    outputs = []  # every output path, checked before the benchmark runs
    if args.json is not None:
        outputs += [check_output_file(args.json, "--json"),
                    check_output_file(Path(args.json).with_suffix(".meta.json"), "--json (its .meta.json)")]
    if args.markdown is not None:
        outputs.append(check_output_file(args.markdown, "--markdown"))
    resolved = [p.resolve() for p in outputs]
    if len(set(resolved)) != len(resolved):
        raise ValueError("--json and --markdown name the same file; give them different paths")
    if args.urdf is not None or args.base or args.tip:
        chain = _chain_from_args(args)
        config.urdf, config.base_link, config.tip_link = args.urdf, chain.base_link, chain.tip_link
    elif args.robot:
        config.robots = (args.robot,)

    def progress(row):
        print(f"  {row['robot']:>12} {row['solver']:>18} tol {row['tolerance']:g} {row['seed_mode']:>15}: "
              f"{100 * row['solve_rate']:6.2f} %", file=sys.stderr, flush=True)

    result = bench(config, progress)
    table = format_table(result["rows"])
    m = result["machine"]
    header = f"IK benchmark, {m['date_utc']} UTC, {m['platform']}, {m['cpus']} CPUs, Python {m['python']}"
    write_outputs(result, args.json)
    print(header)
    print(table)
    if args.markdown:
        atomic_write_text(args.markdown, f"{header}\n\n{table}\n")
    return 0


def run_make_urdf(args) -> int:
    from app.kinematics.urdf_export import main

    return main([] if args.out is None else ["--out", str(args.out)])
