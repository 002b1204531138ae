"""`graspdemo calib-bench`: every calibration method side by side on synthetic workspaces.

Each trial draws a ground-truth camera and N robot-frame points, perturbs the camera-side
measurements and runs every method on the same data:

* points: uniform directions on the upper hemisphere around the robot base, radius uniform in
  0.2-1.5 m; 200 further points drawn the same way are the held-out set (noise-free);
* camera: 3 m from the base, elevation 20-70 deg, looking at the base (+-0.3 m jitter) with a
  random roll, so every point lies 1-4.8 m in front of it (OpenCV axes: z forward);
* noise: isotropic Gaussian, sigma per axis, on the camera-frame points only (the robot's
  forward kinematics is taken as exact); pixels for the DLT are the pinhole projection
  (fx = fy = 600, cx = 320, cy = 240) of the true camera points plus Gaussian pixel noise of
  fx * sigma / z per axis, the image-plane equivalent of the same lateral noise at that depth;
* outliers: max(1, round(10 % of N)) pairs have their camera point moved 50 mm in a random
  direction (their pixels are projected from the moved point).

Errors are measured on T_cam_base: rotation [deg] (geodesic; nearest rotation for the plain
regression), translation [mm], the paper's metric, and the median held-out point error [mm].
OpenCV's estimateAffine3D(force_rotation=True) and Open3D's point-to-point estimation are the
external references (both Umeyama; OpenCV's Python binding always estimates a scale as well,
and its translation is the one that goes with that scale).
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from app.calibration import (
    DEFAULT_METHOD,
    estimate,
    heldout_errors_mm,
    orthonormality_error,
    paper_metric,
    rotation_error_deg,
    translation_error_mm,
)
from app.calibration.umeyama import fit_rigid
from app.paths import REPO_ROOT
from app.spatial import invert_transform

SIZES = (4, 6, 10, 20, 50)
NOISE_MM = (0.0, 0.1, 0.5, 1.0, 2.0)
TRIALS = 200
CASES = ("clean", "outliers")
OUTLIER_FRACTION = 0.10
OUTLIER_MM = 50.0
RADIUS_M = (0.2, 1.5)
CAMERA_DISTANCE_M = 3.0
CAMERA_ELEVATION_DEG = (20.0, 70.0)
TARGET_JITTER_M = 0.3
N_HELDOUT = 200
K_BENCH = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])
HEADLINE_N = 20
HEADLINE_SIGMA_MM = 1.0
P0_STUDY_N = 20
P0_STUDY_SIGMA_MM = 1.0

# Targets from the issue.
NOISE_FREE_METRIC_MAX = 1e-9
DEFAULT_VS_UMEYAMA_MAX = 1.05
TRANSLATION_MEDIAN_MAX_MM = 1.0
RANSAC_OUTLIER_RATIO_MAX = 1.2

OWN_METHODS = ("regression", "regression-orthonormal", "umeyama", "umeyama-ransac", "dlt")
EXTERNAL_METHODS = ("opencv", "open3d")
ORACLE = "umeyama-oracle"  # Umeyama on the true inliers: the bound for any outlier rejection
LABELS = {
    "opencv": "OpenCV estimateAffine3D",
    "open3d": "Open3D point-to-point",
    ORACLE: "Umeyama on true inliers (oracle)",
}
DEFAULT_OUT_DIR = Path("out/calib_bench")
DOCS_DIR = REPO_ROOT / "docs"


# --- data ------------------------------------------------------------------------------------


def workspace_points(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3) robot-frame points [m]: upper-hemisphere directions, radius uniform in RADIUS_M."""
    z = rng.uniform(0.0, 1.0, n)
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    s = np.sqrt(1.0 - z**2)
    r = rng.uniform(*RADIUS_M, n)
    return r[:, None] * np.column_stack([s * np.cos(phi), s * np.sin(phi), z])


def random_camera(rng: np.random.Generator) -> np.ndarray:
    """A T_cam_base (4, 4) for a camera looking at the workspace (OpenCV axes: z forward)."""
    az = rng.uniform(0.0, 2.0 * np.pi)
    el = np.radians(rng.uniform(*CAMERA_ELEVATION_DEG))
    centre = CAMERA_DISTANCE_M * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    target = rng.uniform(-TARGET_JITTER_M, TARGET_JITTER_M, 3)
    z_axis = (target - centre) / np.linalg.norm(target - centre)
    x_axis = np.cross(z_axis, [0.0, 0.0, 1.0])
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(z_axis, x_axis)
    roll = rng.uniform(-np.pi, np.pi)
    c, s = np.cos(roll), np.sin(roll)
    x_axis, y_axis = c * x_axis + s * y_axis, -s * x_axis + c * y_axis
    T_base_cam = np.eye(4)
    T_base_cam[:3, :3] = np.column_stack([x_axis, y_axis, z_axis])
    T_base_cam[:3, 3] = centre
    return invert_transform(T_base_cam)


def make_trial(rng: np.random.Generator, n: int, sigma_mm: float) -> dict:
    """One synthetic data set without outliers: truth, noisy camera points, pixels, held-out points."""
    T_cam_base = random_camera(rng)
    base = workspace_points(rng, n)
    cam_true = base @ T_cam_base[:3, :3].T + T_cam_base[:3, 3]
    if cam_true[:, 2].min() <= 0.1:
        raise RuntimeError("benchmark geometry put a point behind the camera")
    sigma = sigma_mm / 1000.0
    cam_noise = rng.normal(0.0, sigma, cam_true.shape)
    # Pixel noise in units of the lateral-equivalent sigma (fx * sigma / z) per axis.
    px_noise = rng.normal(size=(n, 2))
    held_base = workspace_points(rng, N_HELDOUT)
    trial = {
        "T_cam_base": T_cam_base,
        "points_base": base,
        "cam_true": cam_true,
        "cam_noise": cam_noise,
        "px_noise": px_noise,
        "sigma": sigma,
        "is_outlier": np.zeros(n, bool),
        "held_base": held_base,
        "held_cam": held_base @ T_cam_base[:3, :3].T + T_cam_base[:3, 3],
    }
    return _measurements(trial, np.zeros((n, 3)))


def _measurements(trial: dict, shift: np.ndarray) -> dict:
    """Fill in points_cam and pixels for camera points displaced by ``shift`` (N, 3) [m]."""
    moved = trial["cam_true"] + shift
    h = moved @ K_BENCH.T
    sigma_px = K_BENCH[0, 0] * trial["sigma"] / moved[:, 2]
    trial["points_cam"] = moved + trial["cam_noise"]
    trial["pixels"] = h[:, :2] / h[:, 2:3] + trial["px_noise"] * sigma_px[:, None]
    return trial


def with_outliers(trial: dict, rng: np.random.Generator) -> dict:
    """The same trial with max(1, round(10 % of N)) camera points moved OUTLIER_MM in random directions."""
    n = trial["points_base"].shape[0]
    k = max(1, round(OUTLIER_FRACTION * n))
    idx = rng.choice(n, size=k, replace=False)
    d = rng.normal(size=(k, 3))
    shift = np.zeros((n, 3))
    shift[idx] = OUTLIER_MM / 1000.0 * d / np.linalg.norm(d, axis=1, keepdims=True)
    out = dict(trial)
    out["is_outlier"] = np.zeros(n, bool)
    out["is_outlier"][idx] = True
    return _measurements(out, shift)


# --- methods ---------------------------------------------------------------------------------


def external_estimators() -> tuple[dict, dict]:
    """The reference implementations that import here, and why the others are missing."""
    found, missing = {}, {}
    try:
        import cv2

        def opencv(base, cam):
            M, _scale = cv2.estimateAffine3D(base, cam, force_rotation=True)
            T = np.eye(4)
            T[:3] = M
            return T

        found["opencv"] = opencv
    except Exception as exc:  # an optional reference: report, do not fail the benchmark
        missing["opencv"] = f"{type(exc).__name__}: {exc}"
    try:
        import open3d as o3d

        estimation = o3d.pipelines.registration.TransformationEstimationPointToPoint(False)

        def open3d(base, cam):
            src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(base))
            dst = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cam))
            pairs = np.repeat(np.arange(len(base), dtype=np.int32)[:, None], 2, axis=1)
            return np.asarray(estimation.compute_transformation(src, dst, o3d.utility.Vector2iVector(pairs)))

        found["open3d"] = open3d
    except Exception as exc:  # an optional reference: report, do not fail the benchmark
        missing["open3d"] = f"{type(exc).__name__}: {exc}"
    return found, missing


def run_method(name: str, trial: dict, externals: dict, rng: np.random.Generator) -> np.ndarray | None:
    """T_cam_base (4, 4) from method ``name`` on ``trial``, or None where the method does not apply."""
    base, cam = trial["points_base"], trial["points_cam"]
    try:
        if name in externals:
            return externals[name](base, cam)
        if name == ORACLE:
            keep = ~trial["is_outlier"]
            return fit_rigid(base[keep], cam[keep])
        if name == "dlt":
            return estimate(base, method="dlt", pixels=trial["pixels"]).T_cam_base
        if name == "umeyama-ransac":
            return estimate(base, cam, method=name, rng=rng).T_cam_base
        return estimate(base, cam, method=name).T_cam_base
    except ValueError:  # e.g. the DLT with fewer than 6 points
        return None


def measure(T_est: np.ndarray | None, trial: dict) -> list[float]:
    if T_est is None:
        return [np.nan] * 5
    T_true = trial["T_cam_base"]
    return [
        rotation_error_deg(T_est, T_true),
        translation_error_mm(T_est, T_true),
        paper_metric(T_est, T_true),
        float(np.median(heldout_errors_mm(T_est, trial["held_base"], trial["held_cam"]))),
        orthonormality_error(T_est),
    ]


FIELDS = ("rot_deg", "trans_mm", "paper_metric", "heldout_mm", "orthonormality")


def summarise(samples: np.ndarray) -> dict:
    """samples (trials, len(FIELDS)) -> median / p95 / max per field (NaN-free trials only)."""
    ok = ~np.isnan(samples[:, 0])
    if not ok.any():
        return {"trials": 0}
    s = samples[ok]
    out = {"trials": int(ok.sum())}
    for k, field in enumerate(FIELDS):
        out[field] = {
            "median": float(np.median(s[:, k])),
            "p95": float(np.percentile(s[:, k], 95)),
            "max": float(s[:, k].max()),
        }
    return out


# --- the run ---------------------------------------------------------------------------------


def run_cells(methods, externals, sizes, noises, trials, seed, progress) -> list[dict]:
    """Each (N, sigma) cell runs ``trials`` data sets twice: as drawn and with outliers added, so
    the two cases differ only by the outliers (paired comparison)."""
    cells = []
    for ni, n in enumerate(sizes):
        for si, sigma in enumerate(noises):
            # One generator per cell (seed, N, sigma): cells are independent and repeatable.
            rng = np.random.default_rng([seed, ni, si])
            samples = {(c, m): np.full((trials, len(FIELDS)), np.nan) for c in CASES for m in methods}
            seconds = {(c, m): 0.0 for c in CASES for m in methods}
            for t in range(trials):
                clean = make_trial(rng, n, sigma)
                for case, trial in (("clean", clean), ("outliers", with_outliers(clean, rng))):
                    for m in methods:
                        start = time.perf_counter()
                        T = run_method(m, trial, externals, rng)
                        seconds[case, m] += time.perf_counter() - start
                        samples[case, m][t] = measure(T, trial)
            for case in CASES:
                cell = {"case": case, "n": n, "sigma_mm": sigma, "methods": {}}
                for m in methods:
                    summary = summarise(samples[case, m])
                    summary["time_us"] = 1e6 * seconds[case, m] / trials
                    cell["methods"][m] = summary
                cells.append(cell)
            progress(f"  N={n:<3} sigma={sigma:<4} mm done")
    return cells


def run_p0_study(trials: int, seed: int) -> dict:
    """Noise on one pair only: on the regression's anchor p0, or on some other pair."""
    methods = ("regression", "regression-orthonormal", "umeyama")
    out = {"n": P0_STUDY_N, "sigma_mm": P0_STUDY_SIGMA_MM, "rows": {}}
    for wi, where in enumerate(("p0", "other")):
        rng = np.random.default_rng([seed, 99, wi])
        samples = {m: np.full((trials, len(FIELDS)), np.nan) for m in methods}
        for t in range(trials):
            trial = make_trial(rng, P0_STUDY_N, 0.0)
            k = 0 if where == "p0" else int(rng.integers(1, P0_STUDY_N))
            trial["points_cam"][k] += rng.normal(0.0, P0_STUDY_SIGMA_MM / 1000.0, 3)
            for m in methods:
                samples[m][t] = measure(run_method(m, trial, {}, rng), trial)
        out["rows"][where] = {m: summarise(samples[m]) for m in methods}
    return out


def _cell(cells, case, n, sigma):
    for c in cells:
        if c["case"] == case and c["n"] == n and c["sigma_mm"] == sigma:
            return c
    return None


def _med(cell, method, field):
    m = cell["methods"].get(method, {}) if cell else {}
    return m[field]["median"] if m.get("trials") else np.nan


def evaluate_targets(cells, methods) -> dict:
    """The issue's targets, each with the measured numbers and met/not met."""
    targets = {}
    worst = {}
    for m in methods:
        vals = [
            c["methods"][m]["paper_metric"]["max"]
            for c in cells
            if c["case"] == "clean" and c["sigma_mm"] == 0.0 and c["methods"][m].get("trials")
        ]
        if vals:
            worst[m] = max(vals)
    if worst:
        targets["noise_free_metric"] = {
            "limit": NOISE_FREE_METRIC_MAX,
            "max_per_method": worst,
            "met": all(v <= NOISE_FREE_METRIC_MAX for v in worst.values()),
        }
    head = _cell(cells, "clean", HEADLINE_N, HEADLINE_SIGMA_MM)
    if head and "umeyama" in methods:
        ratios = {
            f: _med(head, DEFAULT_METHOD, f) / _med(head, "umeyama", f) for f in ("rot_deg", "trans_mm")
        }
        trans = _med(head, DEFAULT_METHOD, "trans_mm")
        targets["default_vs_umeyama"] = {
            "n": HEADLINE_N,
            "sigma_mm": HEADLINE_SIGMA_MM,
            "default_method": DEFAULT_METHOD,
            "median_ratio": ratios,
            "translation_median_mm": trans,
            "limit_ratio": DEFAULT_VS_UMEYAMA_MAX,
            "limit_translation_mm": TRANSLATION_MEDIAN_MAX_MM,
            "met": bool(
                max(ratios.values()) <= DEFAULT_VS_UMEYAMA_MAX and trans <= TRANSLATION_MEDIAN_MAX_MM
            ),
        }
    if "umeyama-ransac" in methods:
        rows = []
        for c in cells:
            if c["case"] != "outliers" or c["sigma_mm"] == 0.0:
                continue  # at sigma = 0 both errors are rounding, their ratio is noise
            clean = _cell(cells, "clean", c["n"], c["sigma_mm"])
            row = {"n": c["n"], "sigma_mm": c["sigma_mm"]}
            for f in ("rot_deg", "trans_mm"):
                row[f] = _med(c, "umeyama-ransac", f) / _med(clean, "umeyama-ransac", f)
                if ORACLE in methods:
                    row[f + "_oracle"] = _med(c, ORACLE, f) / _med(clean, "umeyama", f)
            rows.append(row)
        if rows:
            worst_ratio = max(max(r["rot_deg"], r["trans_mm"]) for r in rows)
            headline = [r for r in rows if r["n"] == HEADLINE_N and r["sigma_mm"] == HEADLINE_SIGMA_MM]
            targets["ransac_outliers"] = {
                "limit_ratio": RANSAC_OUTLIER_RATIO_MAX,
                "ratios": rows,
                "worst_ratio": worst_ratio,
                "headline": headline[0] if headline else None,
                "cells_over_limit": [
                    (r["n"], r["sigma_mm"])
                    for r in rows
                    if max(r["rot_deg"], r["trans_mm"]) > RANSAC_OUTLIER_RATIO_MAX
                ],
                "met": worst_ratio <= RANSAC_OUTLIER_RATIO_MAX,
            }
    return targets


def machine_info() -> dict:
    info = {
        "date_utc": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
    }
    for mod in ("cv2", "open3d"):
        try:
            info[mod] = __import__(mod).__version__
        except Exception as exc:  # version of an optional reference
            info[mod] = f"unavailable ({type(exc).__name__})"
    return info


# --- reporting -------------------------------------------------------------------------------


def _fmt(x: float) -> str:
    if not np.isfinite(x):
        return "n/a"
    if x == 0.0:
        return "0"
    if abs(x) < 1e-3 or abs(x) >= 1e4:
        return f"{x:.1e}"
    return f"{x:.3g}"


def _label(m: str) -> str:
    return LABELS.get(m, m)


def headline_table(cells, methods, n=HEADLINE_N, sigma=HEADLINE_SIGMA_MM) -> str:
    lines = [
        f"N = {n}, sigma = {sigma:g} mm, median (p95) over the trials; held-out = median error at "
        f"{N_HELDOUT} held-out points; paper metric median; time = mean per call on this machine",
        "",
        "| method | case | rotation [deg] | translation [mm] | held-out [mm] | paper metric | time [us] |",
        "|---|---|---|---|---|---|---|",
    ]
    for case in CASES:
        cell = _cell(cells, case, n, sigma)
        if cell is None:
            continue
        for m in methods:
            s = cell["methods"][m]
            if not s.get("trials"):
                lines.append(f"| {_label(m)} | {case} | n/a | n/a | n/a | n/a | n/a |")
                continue
            lines.append(
                f"| {_label(m)} | {case} | {_fmt(s['rot_deg']['median'])} ({_fmt(s['rot_deg']['p95'])}) "
                f"| {_fmt(s['trans_mm']['median'])} ({_fmt(s['trans_mm']['p95'])}) "
                f"| {_fmt(s['heldout_mm']['median'])} | {_fmt(s['paper_metric']['median'])} "
                f"| {s['time_us']:.0f} |"
            )
    return "\n".join(lines)


def full_tables(cells, methods, sizes, noises) -> str:
    parts = []
    for case in CASES:
        for field, title in (("rot_deg", "rotation error [deg]"), ("trans_mm", "translation error [mm]")):
            parts.append(f"### {case}: {title}, median (p95)\n")
            parts.append("| N | method | " + " | ".join(f"σ={s:g} mm" for s in noises) + " |")
            parts.append("|---|---|" + "---|" * len(noises))
            for n in sizes:
                for m in methods:
                    row = []
                    for s in noises:
                        stats = _cell(cells, case, n, s)["methods"][m]
                        if not stats.get("trials"):
                            row.append("n/a")
                        else:
                            row.append(f"{_fmt(stats[field]['median'])} ({_fmt(stats[field]['p95'])})")
                    parts.append(f"| {n} | {_label(m)} | " + " | ".join(row) + " |")
            parts.append("")
    return "\n".join(parts)


def p0_table(study: dict) -> str:
    lines = [
        f"Noise (sigma = {study['sigma_mm']:g} mm per axis) on ONE camera point of N = {study['n']}, "
        "the rest exact; median (p95)",
        "",
        "| noisy point | method | rotation [deg] | translation [mm] | held-out [mm] |",
        "|---|---|---|---|---|",
    ]
    for where, rows in study["rows"].items():
        for m, s in rows.items():
            lines.append(
                f"| {'p0 (anchor)' if where == 'p0' else 'another point'} | {m} "
                f"| {_fmt(s['rot_deg']['median'])} ({_fmt(s['rot_deg']['p95'])}) "
                f"| {_fmt(s['trans_mm']['median'])} ({_fmt(s['trans_mm']['p95'])}) "
                f"| {_fmt(s['heldout_mm']['median'])} |"
            )
    return "\n".join(lines)


def targets_text(targets: dict) -> str:
    lines = []
    t = targets.get("noise_free_metric")
    if t:
        worst = ", ".join(f"{_label(m)} {v:.1e}" for m, v in t["max_per_method"].items())
        lines.append(
            f"- noise-free, paper metric <= {t['limit']:g} for every method: "
            f"{'met' if t['met'] else 'NOT met'} (max over all trials and N: {worst})"
        )
    t = targets.get("default_vs_umeyama")
    if t:
        r = t["median_ratio"]
        lines.append(
            f"- N={t['n']}, sigma={t['sigma_mm']:g} mm: default `{t['default_method']}` median / "
            "Umeyama median = "
            f"{r['rot_deg']:.3f} (rotation), {r['trans_mm']:.3f} (translation), limit {t['limit_ratio']}; "
            f"translation median {t['translation_median_mm']:.3f} mm (limit {t['limit_translation_mm']:g}): "
            f"{'met' if t['met'] else 'NOT met'}"
        )
    t = targets.get("ransac_outliers")
    if t:
        h = t["headline"]
        head = (
            f"at N={h['n']}, sigma={h['sigma_mm']:g} mm: {h['rot_deg']:.3f} (rotation), "
            f"{h['trans_mm']:.3f} (translation)"
            if h
            else ""
        )
        over = ", ".join(f"N={n} sigma={s:g}" for n, s in t["cells_over_limit"]) or "none"
        lines.append(
            f"- outliers: umeyama-ransac median error with / without outliers {head}; worst over all cells "
            f"{t['worst_ratio']:.3f} (limit {t['limit_ratio']}): {'met' if t['met'] else 'NOT met'}; "
            f"cells over the limit: {over}"
        )
        if over != "none" and h and "rot_deg_oracle" in h:
            small = [
                r for r in t["ratios"] if (r["n"], r["sigma_mm"]) in set(map(tuple, t["cells_over_limit"]))
            ]
            detail = "; ".join(
                f"N={r['n']} sigma={r['sigma_mm']:g}: ransac {max(r['rot_deg'], r['trans_mm']):.2f}, "
                f"oracle {max(r['rot_deg_oracle'], r['trans_mm_oracle']):.2f}"
                for r in small
            )
            lines.append(
                "  the oracle (Umeyama on the true inliers vs Umeyama without outliers) shows how much of "
                f"that is the lost pairs rather than the algorithm: {detail}"
            )
    return "\n".join(lines)


def write_plot(cells, methods, sizes, noises, path: Path, meta: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plotted = [m for m in methods if m != ORACLE]
    fig, axes = plt.subplots(3, 2, figsize=(11, 12))
    styles = {m: ("o-", "s--", "^-", "v-", "d-", "x:", "+:")[k % 7] for k, m in enumerate(plotted)}
    rows = [
        ("clean", "noise", f"no outliers, N = {HEADLINE_N} (sigma = 0: see the table)"),
        ("outliers", "noise", f"{OUTLIER_FRACTION:.0%} outliers at {OUTLIER_MM:g} mm, N = {HEADLINE_N}"),
        ("clean", "size", f"no outliers, sigma = {HEADLINE_SIGMA_MM:g} mm"),
    ]
    for r, (case, axis, title) in enumerate(rows):
        for c, (field, unit) in enumerate(
            (("rot_deg", "rotation error [deg]"), ("trans_mm", "translation error [mm]"))
        ):
            ax = axes[r, c]
            # sigma = 0 sits at rounding level (~1e-13) and would flatten the log axis; it is in the table.
            xs = ([x for x in noises if x > 0] or list(noises)) if axis == "noise" else sizes
            for m in plotted:
                ys = []
                for x in xs:
                    cell = (
                        _cell(cells, case, HEADLINE_N, x)
                        if axis == "noise"
                        else _cell(cells, case, x, HEADLINE_SIGMA_MM)
                    )
                    ys.append(_med(cell, m, field) if cell else np.nan)
                ax.plot(range(len(xs)), ys, styles[m], label=_label(m), alpha=0.85)
            ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
            ax.set_xlabel(
                "camera-point noise sigma per axis [mm]" if axis == "noise" else "number of pairs N"
            )
            ax.set_yscale("log")
            ax.set_ylabel(f"median {unit}")
            ax.set_title(title, fontsize=10)
            ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(
        f"graspdemo calib-bench: {meta['trials']} trials per cell, seed {meta['seed']} "
        f"({meta['date_utc'][:10]}, {meta['cpu_count']} CPUs)",
        fontsize=11,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def markdown(result: dict) -> str:
    meta = result["meta"]
    methods, sizes, noises = result["methods"], result["sizes"], result["noise_mm"]
    missing = "".join(f"\n- {m} unavailable: {why}" for m, why in meta["external_missing"].items())
    return f"""# Calibration benchmark

Generated by `graspdemo calib-bench --docs` on {meta["date_utc"]}
({meta["platform"]}, {meta["cpu_count"]} CPUs, Python {meta["python"]}, numpy {meta["numpy"]},
OpenCV {meta["cv2"]}, Open3D {meta["open3d"]}), {meta["trials"]} trials per cell, seed {meta["seed"]},
{meta["runtime_s"]:.0f} s. Setup: `pipelines/calib_bench.py` (docstring) and docs/calibration.md.{missing}

![calibration benchmark](calib_bench.png)

## Targets

{targets_text(result["targets"])}

## Headline cell

{headline_table(result["cells"], methods)}

## Dependence of the regression on p0

{p0_table(result["p0_study"])}

## All cells

{full_tables(result["cells"], methods, sizes, noises)}
"""


def run_bench(
    *,
    trials: int = TRIALS,
    seed: int = 0,
    sizes=SIZES,
    noises=NOISE_MM,
    out_dir=DEFAULT_OUT_DIR,
    docs_dir=None,
    external: bool = True,
    as_json: bool = False,
    quiet: bool = False,
) -> dict:
    """Run the benchmark, print the tables, write calib_bench.json/.md/.png under ``out_dir``
    (and .md/.png under ``docs_dir`` when given). Returns the result dict."""
    if trials < 1:
        raise ValueError(f"calib-bench: --trials must be >= 1, got {trials}")
    sizes = tuple(int(n) for n in sizes)
    noises = tuple(float(s) for s in noises)
    if any(n < 3 for n in sizes):
        raise ValueError(f"calib-bench: sizes must be >= 3 points, got {sizes}")
    if any(not np.isfinite(s) or s < 0 for s in noises):
        raise ValueError(f"calib-bench: noise levels must be finite and >= 0 mm, got {noises}")
    log = (lambda msg: None) if (quiet or as_json) else (lambda msg: print(msg, file=sys.stderr, flush=True))
    externals, missing = (
        external_estimators() if external else ({}, {m: "disabled (--no-external)" for m in EXTERNAL_METHODS})
    )
    methods = [*OWN_METHODS, *externals, ORACLE]
    start = time.perf_counter()
    log(
        f"calib-bench: {len(CASES) * len(sizes) * len(noises)} cells x {trials} trials, "
        f"methods: {', '.join(methods)}"
    )
    cells = run_cells(methods, externals, sizes, noises, trials, seed, log)
    study = run_p0_study(trials, seed)
    meta = machine_info() | {
        "trials": trials,
        "seed": seed,
        "runtime_s": time.perf_counter() - start,
        "external_missing": missing,
        "default_method": DEFAULT_METHOD,
        "setup": {
            "radius_m": RADIUS_M,
            "camera_distance_m": CAMERA_DISTANCE_M,
            "outlier_fraction": OUTLIER_FRACTION,
            "outlier_mm": OUTLIER_MM,
            "K": K_BENCH.tolist(),
            "n_heldout": N_HELDOUT,
            "noise": "isotropic Gaussian on camera points; DLT pixels get fx*sigma/z per axis",
        },
    }
    result = {
        "meta": meta,
        "methods": methods,
        "sizes": list(sizes),
        "noise_mm": list(noises),
        "cells": cells,
        "p0_study": study,
        "targets": evaluate_targets(cells, methods),
    }
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "calib_bench.json").write_text(json.dumps(result, indent=1) + "\n")
    md = markdown(result)
    (out_dir / "calib_bench.md").write_text(md)
    write_plot(cells, methods, sizes, noises, out_dir / "calib_bench.png", meta)
    if docs_dir is not None:
        docs_dir = Path(docs_dir)
        docs_dir.mkdir(parents=True, exist_ok=True)
        (docs_dir / "calib_bench.md").write_text(md)
        write_plot(cells, methods, sizes, noises, docs_dir / "calib_bench.png", meta)
    if as_json:
        print(json.dumps(result))
    else:
        print(headline_table(cells, methods) if _cell(cells, "clean", HEADLINE_N, HEADLINE_SIGMA_MM) else "")
        print()
        print(p0_table(study))
        print()
        print(full_tables(cells, methods, sizes, noises))
        print("Targets")
        print(targets_text(result["targets"]))
        written = ", ".join(str(out_dir / f"calib_bench.{ext}") for ext in ("json", "md", "png"))
        print(f"\nwrote {written}")
        if docs_dir is not None:
            shown = docs_dir.relative_to(REPO_ROOT) if docs_dir.is_relative_to(REPO_ROOT) else docs_dir
            print(f"wrote {shown / 'calib_bench.md'}, {shown / 'calib_bench.png'}")
    return result
