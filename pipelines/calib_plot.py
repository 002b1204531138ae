"""The figure of `graspdemo calib-bench`: median errors against noise (clean, with outliers) and
against the number of pairs, one line per method (the oracle is left to the tables)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipelines.calib_cells import HEADLINE_N, HEADLINE_SIGMA_MM, cell_median, find_cell
from pipelines.calib_methods import ORACLE, label
from pipelines.calib_trials import OUTLIER_FRACTION, OUTLIER_MM

FIGSIZE_IN = (11, 12)
DPI = 110
LINE_STYLES = ("o-", "s--", "^-", "v-", "d-", "x:", "+:")
PANEL_FIELDS = (("rot_deg", "rotation error [deg]"), ("trans_mm", "translation error [mm]"))


def write_plot(cells, methods, sizes, noises, path: Path, meta: dict) -> None:
    """Three rows of panels (noise without outliers, noise with outliers, number of pairs),
    rotation on the left and translation on the right, log scale; written as a PNG at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plotted = [m for m in methods if m != ORACLE]
    fig, axes = plt.subplots(3, 2, figsize=FIGSIZE_IN)
    styles = {m: LINE_STYLES[k % len(LINE_STYLES)] for k, m in enumerate(plotted)}
    rows = [
        ("clean", "noise", f"no outliers, N = {HEADLINE_N} (sigma = 0: see the table)"),
        ("outliers", "noise", f"{OUTLIER_FRACTION:.0%} outliers at {OUTLIER_MM:g} mm, N = {HEADLINE_N}"),
        ("clean", "size", f"no outliers, sigma = {HEADLINE_SIGMA_MM:g} mm"),
    ]
    for r, (case, axis, title) in enumerate(rows):
        for c, (field, unit) in enumerate(PANEL_FIELDS):
            ax = axes[r, c]
            # sigma = 0 sits at rounding level (~1e-13) and would flatten the log axis; it is in the table.
            xs = ([x for x in noises if x > 0] or list(noises)) if axis == "noise" else sizes
            for m in plotted:
                ys = []
                for x in xs:
                    cell = (
                        find_cell(cells, case, HEADLINE_N, x)
                        if axis == "noise"
                        else find_cell(cells, case, x, HEADLINE_SIGMA_MM)
                    )
                    ys.append(cell_median(cell, m, field) if cell else np.nan)
                ax.plot(range(len(xs)), ys, styles[m], label=label(m), alpha=0.85)
            ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
            ax.set_xlabel("camera-point noise sigma per axis [mm]" if axis == "noise" else "number of pairs N")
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
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
