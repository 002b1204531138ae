"""`graspdemo calibrate` (fit aTb from a pair file) and `graspdemo calib-bench` (compare the methods)."""

from __future__ import annotations

import json
import math
import sys

import numpy as np

from app.calibration import DEFAULT_METHOD, METHODS, estimate, read_pairs, write_calibration
from app.calibration.calibration_file import DEFAULT_PATH, calibration_to_json
from app.calibration.ransac import DEFAULT_THRESHOLD_MM
from app.calibration.sanity import check_calibration
from app.io_paths import check_output_file


def register(sub) -> None:
    p = sub.add_parser(
        "calibrate",
        help="camera <- robot extrinsics (aTb) from paired points; writes the calibration file",
        description="Fit the camera <- robot-base transform from paired measurements and write the "
        "calibration file the rest of the application reads (docs/calibration.md).",
    )
    p.add_argument(
        "--points",
        metavar="FILE",
        help='pair file: JSON {"pairs": [{"robot": [x,y,z], "camera": [x,y,z], "pixel": [u,v]}, ...]} '
        "in metres, or CSV with robot_x,robot_y,robot_z,camera_x,camera_y,camera_z[,u,v]",
    )
    p.add_argument(
        "--method",
        default=DEFAULT_METHOD,
        help=f"estimator, one of {', '.join(METHODS)} (default {DEFAULT_METHOD})",
    )
    p.add_argument(
        "--out",
        metavar="FILE",
        default=str(DEFAULT_PATH),
        help="calibration file to write (default: %(default)s)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the text report")
    p.add_argument(
        "--force",
        action="store_true",
        help="write the calibration even when the sanity checks (docs/reliability.md) refuse it; "
        "the refusals are then printed as warnings",
    )
    p.add_argument(
        "--threshold-mm",
        type=float,
        default=DEFAULT_THRESHOLD_MM,
        help="umeyama-ransac inlier distance [mm] (default %(default)s)",
    )
    p.add_argument(
        "--anchor", type=int, default=0, help="regression: index of the pair used as p0 (default 0)"
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="umeyama-ransac: seed of its hypothesis draws; with --sim also the cell's seed (default 0)",
    )
    p.add_argument(
        "--sim",
        action="store_true",
        help="collect the pairs in the simulated cell: a sphere on the flange seen by the RGB-D camera",
    )
    p.add_argument("--poses", type=int, default=4, help="--sim: number of robot poses, >= 4 (default 4)")
    p.add_argument(
        "--depth-noise-mm",
        type=float,
        default=0.0,
        help="--sim: depth noise sigma at 1 m [mm], growing as (z / 1 m)^2 (default 0)",
    )
    p.add_argument(
        "--png",
        metavar="FILE",
        help="--sim: the frames with the detected centres (default out/sim_calibration_seed<S>_poses<N>_...png)",
    )
    p.add_argument(
        "--renderer", default="auto", choices=("auto", "egl", "tiny"), help="--sim: renderer (default auto)"
    )
    p.set_defaults(func=run_calibrate)

    b = sub.add_parser(
        "calib-bench",
        help="benchmark every calibration method on synthetic workspaces (table + plot)",
        description="Random ground truths, N in {4,6,10,20,50}, noise sigma in {0,0.1,0.5,1,2} mm, with and "
        "without 10%% outliers at 50 mm; every method side by side with OpenCV and Open3D references.",
    )
    b.add_argument("--trials", type=int, default=200, help="trials per cell (default %(default)s)")
    b.add_argument("--seed", type=int, default=0, help="base seed (default %(default)s)")
    b.add_argument(
        "--sizes", type=int, nargs="+", metavar="N", help="numbers of pairs (default 4 6 10 20 50)"
    )
    b.add_argument(
        "--noise", type=float, nargs="+", metavar="MM", help="noise sigmas [mm] (default 0 0.1 0.5 1 2)"
    )
    b.add_argument(
        "--out-dir", default="out/calib_bench", help="where the JSON, table and PNG go (default %(default)s)"
    )
    b.add_argument(
        "--docs", action="store_true", help="also write docs/calib_bench.md and docs/calib_bench.png"
    )
    b.add_argument("--no-external", action="store_true", help="skip the OpenCV and Open3D references")
    b.add_argument("--json", action="store_true", help="print the full results as JSON")
    b.set_defaults(func=run_bench_command)


def _matrix_lines(T: np.ndarray) -> list[str]:
    return ["  [" + "  ".join(f"{v:>12.6f}" for v in row) + " ]" for row in T]


def method_options(args, pairs) -> dict:
    """The keyword options ``estimate`` takes for args.method, from the CLI flags."""
    from app.calibration import method_options as options_for

    return options_for(args.method, anchor=args.anchor, threshold_mm=args.threshold_mm, seed=args.seed,
                       pixels=pairs.pixels)


def check_args(args) -> None:
    """Refuse bad options before any work, each naming its option (the --sim settings are checked by
    the simulated cell's own configuration)."""
    if args.method not in METHODS:
        raise ValueError(f"--method: unknown {args.method!r}; valid methods: {', '.join(METHODS)}")
    if not (math.isfinite(args.threshold_mm) and args.threshold_mm > 0):
        raise ValueError(f"--threshold-mm: expected a positive number [mm], got {args.threshold_mm:g}")
    if args.anchor < 0:
        raise ValueError(f"--anchor: expected a pair index >= 0, got {args.anchor}")
    if args.seed < 0:
        raise ValueError(f"--seed: expected an integer >= 0, got {args.seed}")
    check_output_file(args.out, "--out")
    if args.sim:
        if args.points:
            raise ValueError("--sim collects its own pairs; drop --points")
        if args.png is not None:
            check_output_file(args.png, "--png")
    elif not args.points:
        raise ValueError("--points FILE is required (or --sim)")


def sanity_threshold_mm(args) -> float:
    """The inlier threshold the residual rms is judged against: --threshold-mm (default 10 mm)."""
    return float(args.threshold_mm)


def run_calibrate(args) -> int:
    check_args(args)
    if args.sim:
        return run_sim(args)
    try:
        pairs = read_pairs(args.points)
    except ValueError as exc:
        raise ValueError(f"--points {exc}") from None
    if args.method in ("regression", "regression-orthonormal") and args.anchor >= len(pairs):
        raise ValueError(f"--anchor: pair index {args.anchor} is out of range for {len(pairs)} pairs "
                         f"(0..{len(pairs) - 1})")
    options = method_options(args, pairs)
    calibration = estimate(pairs.points_base, pairs.points_cam, method=args.method, **options)
    report = check_calibration(calibration.T_cam_base, pairs.points_base, pairs.points_cam,
                               residuals_mm=calibration.residuals_mm, inliers=calibration.inliers,
                               threshold_mm=sanity_threshold_mm(args))
    if not args.force:
        report.raise_if_refused(f"{pairs.source}")
    for issue in report.issues:
        kind = "refused, written with --force" if issue.severity == "refuse" else "warning"
        print(f"graspdemo calibrate: {kind}: {issue.message}", file=sys.stderr)
    recorded = {k: v for k, v in options.items() if k in ("anchor", "threshold_mm")}
    if args.method == "umeyama-ransac":
        recorded["seed"] = args.seed
    out = write_calibration(args.out, calibration, pairs, options=recorded)

    if args.json:
        data = calibration_to_json(calibration, pairs, options=recorded)
        data["n_points"] = calibration.n_points
        data["out"] = str(out)
        print(json.dumps(data))
        return 0
    c = calibration
    print(f"calibration: {c.n_points} pairs from {pairs.source}, method {c.method}")
    print("T_cam_base (aTb: robot-base points -> camera frame) [m]")
    print("\n".join(_matrix_lines(c.T_cam_base)))
    print("T_base_cam (bTa: camera-frame points -> robot base) [m]")
    print("\n".join(_matrix_lines(c.T_base_cam)))
    if not c.rigid:
        R = c.T_cam_base[:3, :3]
        err = np.abs(R.T @ R - np.eye(3)).max()
        print(f"note: rotation block is not orthonormal (max |R^T R - I| = {err:.2e})")
    if c.dlt is not None:
        print("K (intrinsics) [px]")
        print("\n".join(_matrix_lines(c.dlt.K)))
    header = "  pair   residual [mm]" + ("   reprojection [px]" if c.dlt is not None else "") + "   used"
    print(header)
    for i, r in enumerate(c.residuals_mm):
        px = f"   {c.dlt.reprojection_error_px[i]:>17.3f}" if c.dlt is not None else ""
        print(f"  {i:>4}   {r:>13.3f}{px}   {'yes' if c.inliers[i] else 'no (outlier)'}")
    print(f"rms {c.rms_mm:.3f} mm, max {c.max_mm:.3f} mm over {int(c.inliers.sum())}/{c.n_points} pairs used")
    if c.dlt is not None:
        print(f"rms reprojection {c.dlt.rms_reprojection_px:.3f} px")
    print(f"wrote {out}")
    return 0


def run_sim(args) -> int:
    """`calibrate --sim`: the paper's sphere-on-the-gripper calibration in the simulated cell."""
    from pipelines.sim_calibration_report import SimCalibrationConfig, run_sim_calibration

    config = SimCalibrationConfig(
        poses=args.poses,
        depth_noise_mm=args.depth_noise_mm,
        method=args.method,
        seed=args.seed,
        threshold_mm=args.threshold_mm,
        anchor=args.anchor,
        renderer=args.renderer,
    )
    run_sim_calibration(config, out=args.out, png=args.png, as_json=args.json)
    return 0


def run_bench_command(args) -> int:
    from pipelines.calib_bench import DOCS_DIR, NOISE_MM, SIZES, run_bench

    run_bench(
        trials=args.trials,
        seed=args.seed,
        sizes=args.sizes or SIZES,
        noises=args.noise if args.noise is not None else NOISE_MM,
        out_dir=args.out_dir,
        docs_dir=DOCS_DIR if args.docs else None,
        external=not args.no_external,
        as_json=args.json,
    )
    return 0
