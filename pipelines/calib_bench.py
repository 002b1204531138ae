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

The data sets are made in pipelines/calib_trials.py, the estimators run and measured in
calib_methods.py, the cells in calib_cells.py, checked against calib_limits.py, written up by
calib_report.py and drawn by calib_plot.py; this module runs them and writes the files.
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

from app.calibration import DEFAULT_METHOD
from app.paths import REPO_ROOT
from pipelines.calib_cells import CASES, HEADLINE_N, HEADLINE_SIGMA_MM, find_cell, run_cells, run_p0_study
from pipelines.calib_limits import check_limits
from pipelines.calib_methods import EXTERNAL_METHODS, ORACLE, OWN_METHODS, external_estimators
from pipelines.calib_plot import write_plot
from pipelines.calib_report import full_tables, headline_table, limits_text, markdown, p0_table
from pipelines.calib_trials import CAMERA_DISTANCE_M, K_BENCH, N_HELDOUT, OUTLIER_FRACTION, OUTLIER_MM, RADIUS_M

SIZES = (4, 6, 10, 20, 50)
NOISE_MM = (0.0, 0.1, 0.5, 1.0, 2.0)
TRIALS = 200
MIN_POINTS = 3  # no method fits a rigid transform to fewer pairs
DEFAULT_OUT_DIR = Path("out/calib_bench")
DOCS_DIR = REPO_ROOT / "docs"
OPTIONAL_REFERENCES = ("cv2", "open3d")  # the modules behind EXTERNAL_METHODS, versions in the meta data


def machine_info() -> dict:
    """Date, platform, CPU count and library versions, for the report's first line."""
    info = {
        "date_utc": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
    }
    for mod in OPTIONAL_REFERENCES:
        try:
            info[mod] = __import__(mod).__version__
        except Exception as exc:  # version of an optional reference
            info[mod] = f"unavailable ({type(exc).__name__})"
    return info


def _setup() -> dict:
    return {
        "radius_m": RADIUS_M,
        "camera_distance_m": CAMERA_DISTANCE_M,
        "outlier_fraction": OUTLIER_FRACTION,
        "outlier_mm": OUTLIER_MM,
        "K": K_BENCH.tolist(),
        "n_heldout": N_HELDOUT,
        "noise": "isotropic Gaussian on camera points; DLT pixels get fx*sigma/z per axis",
    }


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
    if any(n < MIN_POINTS for n in sizes):
        raise ValueError(f"calib-bench: sizes must be >= {MIN_POINTS} points, got {sizes}")
    if any(not np.isfinite(s) or s < 0 for s in noises):
        raise ValueError(f"calib-bench: noise levels must be finite and >= 0 mm, got {noises}")
    log = (lambda msg: None) if (quiet or as_json) else (lambda msg: print(msg, file=sys.stderr, flush=True))
    externals, missing = (
        external_estimators() if external else ({}, {m: "disabled (--no-external)" for m in EXTERNAL_METHODS})
    )
    methods = [*OWN_METHODS, *externals, ORACLE]
    start = time.perf_counter()
    log(f"calib-bench: {len(CASES) * len(sizes) * len(noises)} cells x {trials} trials, methods: {', '.join(methods)}")
    cells = run_cells(methods, externals, sizes, noises, trials, seed, log)
    study = run_p0_study(trials, seed)
    meta = machine_info() | {
        "trials": trials,
        "seed": seed,
        "runtime_s": time.perf_counter() - start,
        "external_missing": missing,
        "default_method": DEFAULT_METHOD,
        "setup": _setup(),
    }
    result = {
        "meta": meta,
        "methods": methods,
        "sizes": list(sizes),
        "noise_mm": list(noises),
        "cells": cells,
        "p0_study": study,
        "targets": check_limits(cells, methods),
    }
    _write(result, Path(out_dir), docs_dir)
    if as_json:
        print(json.dumps(result))
    else:
        _print(result, Path(out_dir), docs_dir)
    return result


def _write(result: dict, out_dir: Path, docs_dir) -> None:
    """calib_bench.json/.md/.png under ``out_dir``; .md/.png under ``docs_dir`` when given."""
    cells, methods, sizes, noises = result["cells"], result["methods"], result["sizes"], result["noise_mm"]
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "calib_bench.json").write_text(json.dumps(result, indent=1) + "\n")
    md = markdown(result)
    (out_dir / "calib_bench.md").write_text(md)
    write_plot(cells, methods, sizes, noises, out_dir / "calib_bench.png", result["meta"])
    if docs_dir is not None:
        docs_dir = Path(docs_dir)
        docs_dir.mkdir(parents=True, exist_ok=True)
        (docs_dir / "calib_bench.md").write_text(md)
        write_plot(cells, methods, sizes, noises, docs_dir / "calib_bench.png", result["meta"])


def _print(result: dict, out_dir: Path, docs_dir) -> None:
    """The tables and the limit checks on stdout, then the files written."""
    cells, methods, sizes, noises = result["cells"], result["methods"], result["sizes"], result["noise_mm"]
    print(headline_table(cells, methods) if find_cell(cells, "clean", HEADLINE_N, HEADLINE_SIGMA_MM) else "")
    print()
    print(p0_table(result["p0_study"]))
    print()
    print(full_tables(cells, methods, sizes, noises))
    print("Targets")
    print(limits_text(result["targets"]))
    written = ", ".join(str(out_dir / f"calib_bench.{ext}") for ext in ("json", "md", "png"))
    print(f"\nwrote {written}")
    if docs_dir is not None:
        docs_dir = Path(docs_dir)
        shown = docs_dir.relative_to(REPO_ROOT) if docs_dir.is_relative_to(REPO_ROOT) else docs_dir
        print(f"wrote {shown / 'calib_bench.md'}, {shown / 'calib_bench.png'}")
