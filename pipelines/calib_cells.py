"""The runs of `graspdemo calib-bench`: every (N, sigma) cell, clean and with outliers, and the
regression's p0 study; and the look-ups the checks, tables and plot make into their results.

A cell result is ``{"case", "n", "sigma_mm", "methods": {method: summary}}`` with the summaries
of pipelines/calib_methods.py plus ``time_us``, the mean wall time per call on this machine.
"""

from __future__ import annotations

import time

import numpy as np

from pipelines.calib_methods import FIELDS, measure, run_method, summarise
from pipelines.calib_trials import make_trial, with_outliers

CASES = ("clean", "outliers")
HEADLINE_N = 20
HEADLINE_SIGMA_MM = 1.0
P0_STUDY_N = 20
P0_STUDY_SIGMA_MM = 1.0
P0_STUDY_METHODS = ("regression", "regression-orthonormal", "umeyama")
P0_STUDY_STREAM = 99  # the p0 study's generators are (seed, P0_STUDY_STREAM, where), apart from the cells'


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
    out = {"n": P0_STUDY_N, "sigma_mm": P0_STUDY_SIGMA_MM, "rows": {}}
    for wi, where in enumerate(("p0", "other")):
        rng = np.random.default_rng([seed, P0_STUDY_STREAM, wi])
        samples = {m: np.full((trials, len(FIELDS)), np.nan) for m in P0_STUDY_METHODS}
        for t in range(trials):
            trial = make_trial(rng, P0_STUDY_N, 0.0)
            k = 0 if where == "p0" else int(rng.integers(1, P0_STUDY_N))
            trial["points_cam"][k] += rng.normal(0.0, P0_STUDY_SIGMA_MM / 1000.0, 3)
            for m in P0_STUDY_METHODS:
                samples[m][t] = measure(run_method(m, trial, {}, rng), trial)
        out["rows"][where] = {m: summarise(samples[m]) for m in P0_STUDY_METHODS}
    return out


def find_cell(cells: list[dict], case: str, n: int, sigma_mm: float) -> dict | None:
    """The cell of ``case`` at N = n and sigma = sigma_mm, or None when it was not run."""
    for c in cells:
        if c["case"] == case and c["n"] == n and c["sigma_mm"] == sigma_mm:
            return c
    return None


def cell_median(cell: dict | None, method: str, field: str) -> float:
    """The median of ``field`` for ``method`` in ``cell``; NaN when the method has no trials there."""
    m = cell["methods"].get(method, {}) if cell else {}
    return m[field]["median"] if m.get("trials") else np.nan
