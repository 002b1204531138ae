"""A long episode's health over time (PNG): the share placed in the right bin per window of
feeding time, and the process' memory after each pick."""

from __future__ import annotations

from pathlib import Path

WINDOWS_FOR_A_PLOT = 2  # episodes that span at least this many windows get the plot


def write_health_png(path, data: dict) -> Path:
    """Two panels from an episode's metrics ``data``: ``windows`` (placed rate per window, with
    the number fed) and the picks' ``rss_mb`` against when they were fed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    windows = data["windows"]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.0, 5.0), dpi=110, sharex=True)
    starts = [w["from_s"] / 60 for w in windows]
    width = (windows[0]["to_s"] - windows[0]["from_s"]) / 60 if windows else 10.0
    rates = [100 * w["placed_correct_rate"] for w in windows]
    top.bar(starts, rates, width=0.9 * width, align="edge", color="tab:green")
    for x, w, r in zip(starts, windows, rates):
        top.text(x + width / 2, r + 0.05, f"{w['placed_correct']}/{w['fed']}", ha="center", va="bottom", fontsize=7)
    low = min(rates + [98.0])
    top.set_ylim(max(0.0, low - 1.0), 100.6)
    top.axhline(98.0, color="grey", lw=0.8, ls="--")
    top.set_ylabel("placed in the right bin [%]")
    top.set_title(f"{data['scenario']} seed {data['seed']}: {data['placed_correct']}/{data['objects']} placed, "
                  f"{data.get('bin_changes', 0)} bin changes", fontsize=9)
    picks = [(p["fed_s_sim"] / 60, p["rss_mb"]) for p in data["picks"]
             if p.get("fed_s_sim") is not None and p.get("rss_mb") is not None]
    if picks:
        xs, ys = zip(*sorted(picks))
        bottom.plot(xs, ys, lw=1.0, color="tab:blue")
    bottom.set_ylabel("process RSS [MB]")
    bottom.set_xlabel("fed at [min, simulated]")
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
