"""The text of `graspdemo calib-bench`: markdown tables, the limit checks in words, the report page."""

from __future__ import annotations

import numpy as np

from pipelines.calib_cells import CASES, HEADLINE_N, HEADLINE_SIGMA_MM, find_cell
from pipelines.calib_methods import label
from pipelines.calib_trials import N_HELDOUT

SMALL, LARGE = 1e-3, 1e4  # magnitudes outside [SMALL, LARGE) are printed in scientific notation


def _fmt(x: float) -> str:
    if not np.isfinite(x):
        return "n/a"
    if x == 0.0:
        return "0"
    if abs(x) < SMALL or abs(x) >= LARGE:
        return f"{x:.1e}"
    return f"{x:.3g}"


def _median_p95(stats: dict, field: str) -> str:
    return f"{_fmt(stats[field]['median'])} ({_fmt(stats[field]['p95'])})"


def headline_table(cells, methods, n=HEADLINE_N, sigma=HEADLINE_SIGMA_MM) -> str:
    lines = [
        f"N = {n}, sigma = {sigma:g} mm, median (p95) over the trials; held-out = median error at "
        f"{N_HELDOUT} held-out points; paper metric median; time = mean per call on this machine",
        "",
        "| method | case | rotation [deg] | translation [mm] | held-out [mm] | paper metric | time [us] |",
        "|---|---|---|---|---|---|---|",
    ]
    for case in CASES:
        cell = find_cell(cells, case, n, sigma)
        if cell is None:
            continue
        for m in methods:
            s = cell["methods"][m]
            if not s.get("trials"):
                lines.append(f"| {label(m)} | {case} | n/a | n/a | n/a | n/a | n/a |")
                continue
            lines.append(
                f"| {label(m)} | {case} | {_median_p95(s, 'rot_deg')} | {_median_p95(s, 'trans_mm')} "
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
                        stats = find_cell(cells, case, n, s)["methods"][m]
                        row.append(_median_p95(stats, field) if stats.get("trials") else "n/a")
                    parts.append(f"| {n} | {label(m)} | " + " | ".join(row) + " |")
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
                f"| {_median_p95(s, 'rot_deg')} | {_median_p95(s, 'trans_mm')} "
                f"| {_fmt(s['heldout_mm']['median'])} |"
            )
    return "\n".join(lines)


def _met(check: dict) -> str:
    return "met" if check["met"] else "NOT met"


def limits_text(checks: dict) -> str:
    """One bullet per limit of pipelines/calib_limits.py that was checked."""
    lines = []
    t = checks.get("noise_free_metric")
    if t:
        worst = ", ".join(f"{label(m)} {v:.1e}" for m, v in t["max_per_method"].items())
        lines.append(
            f"- noise-free, paper metric <= {t['limit']:g} for every method: "
            f"{_met(t)} (max over all trials and N: {worst})"
        )
    t = checks.get("default_vs_umeyama")
    if t:
        r = t["median_ratio"]
        lines.append(
            f"- N={t['n']}, sigma={t['sigma_mm']:g} mm: default `{t['default_method']}` median / "
            "Umeyama median = "
            f"{r['rot_deg']:.3f} (rotation), {r['trans_mm']:.3f} (translation), limit {t['limit_ratio']}; "
            f"translation median {t['translation_median_mm']:.3f} mm (limit {t['limit_translation_mm']:g}): "
            f"{_met(t)}"
        )
    t = checks.get("ransac_outliers")
    if t:
        lines.extend(_ransac_lines(t))
    return "\n".join(lines)


def _ransac_lines(t: dict) -> list[str]:
    h = t["headline"]
    head = (
        f"at N={h['n']}, sigma={h['sigma_mm']:g} mm: {h['rot_deg']:.3f} (rotation), {h['trans_mm']:.3f} (translation)"
        if h
        else ""
    )
    over = ", ".join(f"N={n} sigma={s:g}" for n, s in t["cells_over_limit"]) or "none"
    lines = [
        f"- outliers: umeyama-ransac median error with / without outliers {head}; worst over all cells "
        f"{t['worst_ratio']:.3f} (limit {t['limit_ratio']}): {_met(t)}; "
        f"cells over the limit: {over}"
    ]
    if over != "none" and h and "rot_deg_oracle" in h:
        over_cells = set(map(tuple, t["cells_over_limit"]))
        small = [r for r in t["ratios"] if (r["n"], r["sigma_mm"]) in over_cells]
        detail = "; ".join(
            f"N={r['n']} sigma={r['sigma_mm']:g}: ransac {max(r['rot_deg'], r['trans_mm']):.2f}, "
            f"oracle {max(r['rot_deg_oracle'], r['trans_mm_oracle']):.2f}"
            for r in small
        )
        lines.append(
            "  the oracle (Umeyama on the true inliers vs Umeyama without outliers) shows how much of "
            f"that is the lost pairs rather than the algorithm: {detail}"
        )
    return lines


def markdown(result: dict) -> str:
    """docs/calib_bench.md: set-up line, plot, limit checks, headline cell, p0 study, all cells."""
    meta = result["meta"]
    methods, sizes, noises = result["methods"], result["sizes"], result["noise_mm"]
    missing = "".join(f"\n- {m} unavailable: {why}" for m, why in meta["external_missing"].items())
    return f"""# Calibration benchmark

Generated by `graspdemo calib-bench --docs` on {meta["date_utc"]}
({meta["platform"]}, {meta["cpu_count"]} CPUs, Python {meta["python"]}, numpy {meta["numpy"]},
OpenCV {meta["cv2"]}, Open3D {meta["open3d"]}), {meta["trials"]} trials per cell, seed {meta["seed"]},
{meta["runtime_s"]:.0f} s. Setup: `pipelines/calib_bench.py` (docstring) and docs/calibration.md.{missing}

![calibration benchmark](calib_bench.png)

## Checks against the limits

{limits_text(result["targets"])}

## Headline cell

{headline_table(result["cells"], methods)}

## Dependence of the regression on p0

{p0_table(result["p0_study"])}

## All cells

{full_tables(result["cells"], methods, sizes, noises)}
"""
