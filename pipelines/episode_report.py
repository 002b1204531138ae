"""The one-page summary PNG of an episode: outcomes, cycle times per pick, calibration error."""

from __future__ import annotations

from pathlib import Path

OUTCOME_ORDER = ("placed", "dropped", "grasp_failed", "unreachable", "not_detected", "missed", "not_reached")


def write_summary_png(path: Path, data: dict) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2), gridspec_kw={"width_ratios": [1, 1.6, 1.1]})
    outcomes = data["outcomes"]
    names = [k for k in OUTCOME_ORDER if outcomes.get(k)] + [k for k in outcomes if k not in OUTCOME_ORDER]
    correct = data["placed_correct"]
    labels, counts, colours = [], [], []
    if correct:
        labels.append("right bin"), counts.append(correct), colours.append("tab:green")
    wrong = outcomes.get("placed", 0) - correct
    if wrong:
        labels.append("wrong bin"), counts.append(wrong), colours.append("tab:orange")
    for k in names:
        if k != "placed":
            labels.append(k.replace("_", " ")), counts.append(outcomes[k]), colours.append("tab:red")
    axes[0].barh(labels[::-1], counts[::-1], color=colours[::-1])
    axes[0].set_title(f"outcomes ({data['objects']} objects)")
    axes[0].set_xlabel("objects")

    picks = [p for p in data["picks"] if p.get("cycle_s_sim") is not None and p["outcome"] in ("placed", "dropped")]
    phases = sorted({k for p in picks for k in p["phases_s_sim"]},
                    key=lambda k: ["approach", "descend", "close", "lift", "retry", "carry", "release",
                                   "retreat"].index(k) if k in ("approach", "descend", "close", "lift", "retry",
                                                                 "carry", "release", "retreat") else 99)
    bottom = [0.0] * len(picks)
    x = list(range(len(picks)))
    for name in phases:
        values = [p["phases_s_sim"].get(name, 0.0) for p in picks]
        axes[1].bar(x, values, bottom=bottom, label=name)
        bottom = [b + v for b, v in zip(bottom, values)]
    axes[1].set_title(f"cycle time per pick, simulated (mean {_fmt(data['mean_cycle_s_sim'])} s)")
    axes[1].set_xlabel("pick")
    axes[1].set_ylabel("s")
    if phases:
        axes[1].legend(fontsize=7, ncol=2)

    c = data["calibration"]
    lines = [
        f"scenario {data['scenario']}, seed {data['seed']}",
        f"detector {data['detector']}, renderer {data['renderer']}",
        f"placed in the right bin: {correct}/{data['objects']} ({100 * (data['placed_correct_rate'] or 0):.1f} %)",
        f"picks per hour (simulated): {_fmt(data['picks_per_hour_sim'], 0)}",
        f"simulated {data['sim_s']:.1f} s, wall {data['wall_s']:.1f} s (x{_fmt(data['real_time_factor'])})",
        f"wall per pick {_fmt(data['wall_s_per_pick'])} s, render {_fmt(data['render_fps'])} frames/s",
        f"calibration ({c.get('mode')}): {_fmt(c.get('translation_error_mm'), 3)} mm, "
        f"{_fmt(c.get('rotation_error_deg'), 4)} deg",
        f"success criterion: {'met' if data['success']['met'] else 'NOT met'}",
    ]
    axes[2].axis("off")
    axes[2].text(0.0, 1.0, "\n".join(lines), va="top", family="monospace", fontsize=8.5)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _fmt(value, digits: int = 2) -> str:
    return "n/a" if value is None or value != value else f"{value:.{digits}f}"
