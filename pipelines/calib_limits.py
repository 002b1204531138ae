"""The documented accuracy limits `graspdemo calib-bench` checks the methods against.

* noise-free: the paper's metric at most NOISE_FREE_METRIC_MAX for every method, every N;
* the headline cell (N = 20, sigma = 1 mm, no outliers): the default method's median errors at most
  DEFAULT_VS_UMEYAMA_MAX times Umeyama's, and its median translation error at most
  TRANSLATION_MEDIAN_MAX_MM;
* outliers: umeyama-ransac's median error with outliers at most RANSAC_OUTLIER_RATIO_MAX times its
  median without, in every cell with sigma > 0.
"""

from __future__ import annotations

from app.calibration import DEFAULT_METHOD
from pipelines.calib_cells import HEADLINE_N, HEADLINE_SIGMA_MM, cell_median, find_cell
from pipelines.calib_methods import ORACLE

NOISE_FREE_METRIC_MAX = 1e-9
DEFAULT_VS_UMEYAMA_MAX = 1.05
TRANSLATION_MEDIAN_MAX_MM = 1.0
RANSAC_OUTLIER_RATIO_MAX = 1.2
ERROR_FIELDS = ("rot_deg", "trans_mm")


def check_limits(cells: list[dict], methods) -> dict:
    """Each limit with the measured numbers and whether it is met (limits whose cells or methods
    were not run are left out)."""
    checks = {}
    noise_free = _noise_free_metric(cells, methods)
    if noise_free:
        checks["noise_free_metric"] = noise_free
    head = find_cell(cells, "clean", HEADLINE_N, HEADLINE_SIGMA_MM)
    if head and "umeyama" in methods:
        checks["default_vs_umeyama"] = _default_vs_umeyama(head)
    if "umeyama-ransac" in methods:
        ransac = _ransac_outliers(cells, methods)
        if ransac:
            checks["ransac_outliers"] = ransac
    return checks


def _noise_free_metric(cells, methods) -> dict | None:
    worst = {}
    for m in methods:
        vals = [
            c["methods"][m]["paper_metric"]["max"]
            for c in cells
            if c["case"] == "clean" and c["sigma_mm"] == 0.0 and c["methods"][m].get("trials")
        ]
        if vals:
            worst[m] = max(vals)
    if not worst:
        return None
    return {
        "limit": NOISE_FREE_METRIC_MAX,
        "max_per_method": worst,
        "met": all(v <= NOISE_FREE_METRIC_MAX for v in worst.values()),
    }


def _default_vs_umeyama(head: dict) -> dict:
    ratios = {f: cell_median(head, DEFAULT_METHOD, f) / cell_median(head, "umeyama", f) for f in ERROR_FIELDS}
    trans = cell_median(head, DEFAULT_METHOD, "trans_mm")
    return {
        "n": HEADLINE_N,
        "sigma_mm": HEADLINE_SIGMA_MM,
        "default_method": DEFAULT_METHOD,
        "median_ratio": ratios,
        "translation_median_mm": trans,
        "limit_ratio": DEFAULT_VS_UMEYAMA_MAX,
        "limit_translation_mm": TRANSLATION_MEDIAN_MAX_MM,
        "met": bool(max(ratios.values()) <= DEFAULT_VS_UMEYAMA_MAX and trans <= TRANSLATION_MEDIAN_MAX_MM),
    }


def _ransac_outliers(cells, methods) -> dict | None:
    rows = []
    for c in cells:
        if c["case"] != "outliers" or c["sigma_mm"] == 0.0:
            continue  # at sigma = 0 both errors are rounding, their ratio is noise
        clean = find_cell(cells, "clean", c["n"], c["sigma_mm"])
        row = {"n": c["n"], "sigma_mm": c["sigma_mm"]}
        for f in ERROR_FIELDS:
            row[f] = cell_median(c, "umeyama-ransac", f) / cell_median(clean, "umeyama-ransac", f)
            if ORACLE in methods:
                row[f + "_oracle"] = cell_median(c, ORACLE, f) / cell_median(clean, "umeyama", f)
        rows.append(row)
    if not rows:
        return None
    worst_ratio = max(max(r["rot_deg"], r["trans_mm"]) for r in rows)
    headline = [r for r in rows if r["n"] == HEADLINE_N and r["sigma_mm"] == HEADLINE_SIGMA_MM]
    return {
        "limit_ratio": RANSAC_OUTLIER_RATIO_MAX,
        "ratios": rows,
        "worst_ratio": worst_ratio,
        "headline": headline[0] if headline else None,
        "cells_over_limit": [
            (r["n"], r["sigma_mm"]) for r in rows if max(r["rot_deg"], r["trans_mm"]) > RANSAC_OUTLIER_RATIO_MAX
        ],
        "met": worst_ratio <= RANSAC_OUTLIER_RATIO_MAX,
    }
