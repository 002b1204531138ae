"""The sweep report: one HTML page per ``graspdemo run`` call, beside its summary JSON.

It holds the summary table, one row per episode (with links to its files), two plots (the
outcomes of every episode, and the simulated cycle time of every pick split by phase) as inline
PNG images, and each episode's video in a ``<video>`` element whose ``src`` is the MP4's path
relative to the page: the page needs nothing but those videos, and opens from the file system.
"""

from __future__ import annotations

import base64
import html
import io
import math
import os
from pathlib import Path

OUTCOME_ORDER = ("placed", "dropped", "grasp_failed", "unreachable", "not_detected", "missed", "knocked_off",
                 "not_reached")
OUTCOME_COLOURS = {"right bin": "#2e9e4f", "wrong bin": "#f0a030"}  # every other outcome: a red
PHASE_ORDER = ("intercept", "approach", "descend", "close", "lift", "retry", "carry", "release", "retreat")
VIDEO_WIDTH_PX = 600
MAX_PICK_TICKS = 60  # more picks than this: the cycle-time plot has no tick per pick

STYLE = """
body { font-family: system-ui, sans-serif; margin: 24px; color: #1d1f22; background: #fafafa; }
h1 { font-size: 22px; } h2 { font-size: 18px; margin-top: 28px; }
table { border-collapse: collapse; margin: 8px 0; font-size: 14px; background: #fff; }
th, td { border: 1px solid #d5d8dc; padding: 4px 10px; text-align: left; }
th { background: #eef0f3; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.met { color: #1d7a3a; font-weight: 600; } .not-met { color: #b3261e; font-weight: 600; }
.videos { display: flex; flex-wrap: wrap; gap: 16px; }
figure { margin: 0; } figcaption { font-size: 13px; color: #555; }
img.plot { max-width: 100%; background: #fff; border: 1px solid #d5d8dc; }
"""


def report_name(summary_name: str) -> str:
    """The report's file name for a summary's (``..._summary.json`` -> ``..._report.html``)."""
    return summary_name.removesuffix("_summary.json") + "_report.html"


def write_report(path: Path, summary: dict, episodes: list[dict]) -> Path:
    """Write the report of ``summary`` (pipelines.metrics.merge) over ``episodes`` (their metrics,
    in seed order) to ``path``; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    title = f"{summary.get('scenario', '')}: {len(episodes)} episode(s)"
    parts = [f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{_e(title)}</title>",
             f"<style>{STYLE}</style></head><body>", f"<h1>{_e(title)}</h1>"]
    if summary.get("interrupted"):
        parts.append(f"<p class=\"not-met\">interrupted ({_e(summary['interrupted'])}): the episodes that finished "
                     "before the signal</p>")
    parts += ["<h2>Summary</h2>", _summary_table(summary), "<h2>Episodes</h2>", _episode_table(episodes, path.parent)]
    if episodes:
        parts += ["<h2>Outcomes</h2>", _img(_outcome_plot(episodes), "outcomes per episode"),
                  "<h2>Cycle time per pick</h2>", _img(_cycle_plot(episodes), "simulated cycle time per pick")]
    videos = [(e, e.get("outputs", {}).get("video")) for e in episodes]
    videos = [(e, v) for e, v in videos if v]
    if videos:
        parts.append("<h2>Videos</h2><div class=\"videos\">")
        for e, video in videos:
            src = _relative(video, path.parent)
            parts.append(f"<figure><video controls muted preload=\"metadata\" width=\"{VIDEO_WIDTH_PX}\" "
                         f"src=\"{_e(src)}\" data-seed=\"{e['seed']}\"></video>"
                         f"<figcaption>seed {e['seed']}: {e['placed_correct']}/{e['objects']} placed in the right "
                         f"bin (<a href=\"{_e(src)}\">{_e(Path(src).name)}</a>)</figcaption></figure>")
        parts.append("</div>")
    parts.append("</body></html>\n")
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("\n".join(parts), encoding="utf-8")
    os.replace(tmp, path)
    return path


def _summary_table(s: dict) -> str:
    rate = s.get("placed_correct_rate")
    rows = [
        ("scenario", s.get("scenario")), ("belt mode", s.get("belt_mode")), ("episodes", s.get("episodes")),
        ("seeds", ", ".join(map(str, s.get("seeds", [])))), ("objects", s.get("objects")),
        ("placed in the right bin", f"{s.get('placed_correct')} ({_pct(rate)})"),
        ("outcomes", _outcome_text(s.get("outcomes", {}))),
        ("missed", s.get("missed")), ("false attempts", s.get("false_attempts")),
        ("grasps held to a bin", f"{s.get('grasp_successes')} of {s.get('grasp_attempts')}"),
        ("belt stops", s.get("belt_stops")), ("mean cycle [s, simulated]", _num(s.get("mean_cycle_s_sim"))),
        ("placed per hour (simulated)", _num(s.get("picks_per_hour_sim"), 0)),
        ("wall time [s]", _num(s.get("wall_s"), 1)), ("wall time per pick [s]", _num(s.get("wall_s_per_pick"))),
        ("simulated / wall time", _num(s.get("real_time_factor"))),
        ("largest calibration error [mm]", _num(s.get("calibration_error_mm_max"), 3)),
    ]
    body = "".join(f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in rows)
    met = s.get("success")
    body += (f"<tr><th>success criterion</th><td class=\"{'met' if met else 'not-met'}\">"
             f"{'met' if met else 'not met'}</td></tr>")
    return f"<table class=\"summary\">{body}</table>"


def _episode_table(episodes: list[dict], folder: Path) -> str:
    head = ("seed", "objects", "placed in the right bin", "outcomes", "mean cycle [s sim]", "simulated [s]",
            "wall [s]", "success", "files")
    rows = []
    for e in episodes:
        met = e.get("success", {}).get("met")
        files = []
        for key, label in (("metrics", "metrics"), ("summary_png", "summary"), ("video", "video"),
                           ("rerun", "Rerun"), ("health_png", "health")):
            if e.get("outputs", {}).get(key):
                files.append(f"<a href=\"{_e(_relative(e['outputs'][key], folder))}\">{label}</a>")
        cells = [f"<td class=\"num\">{e['seed']}</td>", f"<td class=\"num\">{e['objects']}</td>",
                 f"<td class=\"num\">{e['placed_correct']} ({_pct(e.get('placed_correct_rate'))})</td>",
                 f"<td>{_e(_outcome_text(e['outcomes']))}</td>",
                 f"<td class=\"num\">{_num(e.get('mean_cycle_s_sim'))}</td>",
                 f"<td class=\"num\">{_num(e.get('sim_s'), 1)}</td>",
                 f"<td class=\"num\">{_num(e.get('wall_s'), 1)}</td>",
                 f"<td class=\"{'met' if met else 'not-met'}\">{'met' if met else 'not met'}"
                 f"{' (interrupted)' if e.get('interrupted') else ''}</td>", f"<td>{' '.join(files)}</td>"]
        rows.append(f"<tr>{''.join(cells)}</tr>")
    header = "".join(f"<th>{_e(h)}</th>" for h in head)
    return f"<table class=\"episodes\"><tr>{header}</tr>{''.join(rows)}</table>"


def _outcome_plot(episodes: list[dict]) -> bytes:
    """Stacked bars, one per episode: right bin, wrong bin, then every other outcome."""
    plt = _pyplot()
    labels = [f"seed {e['seed']}" for e in episodes]
    series: dict[str, list[int]] = {}
    for i, e in enumerate(episodes):
        counts = {"right bin": e["placed_correct"], "wrong bin": e["outcomes"].get("placed", 0) - e["placed_correct"]}
        counts.update({k.replace("_", " "): v for k, v in _ordered(e["outcomes"]) if k != "placed"})
        for k, v in counts.items():
            series.setdefault(k, [0] * len(episodes))[i] = v
    fig, ax = plt.subplots(figsize=(8, 0.5 + 0.35 * len(episodes) + 1.2))
    left = [0] * len(episodes)
    reds = iter(["#c62828", "#e57373", "#8e2424", "#ff8a65", "#ad1457", "#6d4c41"])
    for name, values in series.items():
        if not any(values):
            continue
        colour = OUTCOME_COLOURS.get(name) or next(reds, "#999999")
        ax.barh(labels, values, left=left, color=colour, label=name)
        left = [a + b for a, b in zip(left, values)]
    ax.invert_yaxis()
    ax.set_xlabel("objects")
    ax.legend(loc="lower right", fontsize=8)
    return _png(plt, fig)


def _cycle_plot(episodes: list[dict]) -> bytes:
    """The simulated cycle time of every pick that ended in a release or a drop, its phases stacked,
    picks of all episodes in order, episodes separated by a gap."""
    plt = _pyplot()
    picks = [(e["seed"], p) for e in episodes for p in e["picks"]
             if p.get("outcome") in ("placed", "dropped") and _finite(p.get("cycle_s_sim"))]
    phases = sorted({k for _, p in picks for k in p.get("phases_s_sim", {})},
                    key=lambda k: PHASE_ORDER.index(k) if k in PHASE_ORDER else len(PHASE_ORDER))
    fig, ax = plt.subplots(figsize=(9, 3.6))
    x, seed_of, position, last = [], [], 0, None
    for seed, _ in picks:
        if last is not None and seed != last:
            position += 1
        x.append(position)
        seed_of.append(seed)
        position, last = position + 1, seed
    bottom = [0.0] * len(picks)
    for name in phases:
        values = [p.get("phases_s_sim", {}).get(name, 0.0) for _, p in picks]
        ax.bar(x, values, bottom=bottom, label=name, width=0.85)
        bottom = [b + v for b, v in zip(bottom, values)]
    if len(picks) <= MAX_PICK_TICKS:
        ax.set_xticks(x, [f"{seed}" for seed in seed_of], fontsize=7)
        ax.set_xlabel("picks, labelled by their episode's seed")
    else:
        ax.set_xticks([])
        ax.set_xlabel("picks (episodes in seed order)")
    ax.set_ylabel("s, simulated")
    if phases:
        ax.legend(fontsize=7, ncol=min(len(phases), 5))
    if not picks:
        ax.text(0.5, 0.5, "no pick reached a release", ha="center", va="center", transform=ax.transAxes)
    return _png(plt, fig)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _png(plt, fig) -> bytes:
    buffer = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buffer, format="png", dpi=90)
    plt.close(fig)
    return buffer.getvalue()


def _img(png: bytes, alt: str) -> str:
    return f"<img class=\"plot\" alt=\"{_e(alt)}\" src=\"data:image/png;base64,{base64.b64encode(png).decode()}\">"


def _relative(file: str, folder: Path) -> str:
    """``file``'s path from ``folder``, with forward slashes (a URL path)."""
    return Path(os.path.relpath(Path(file).resolve(), Path(folder).resolve())).as_posix()


def _ordered(outcomes: dict) -> list[tuple[str, int]]:
    keys = [k for k in OUTCOME_ORDER if outcomes.get(k)] + sorted(k for k in outcomes if k not in OUTCOME_ORDER
                                                                 and outcomes[k])
    return [(k, outcomes[k]) for k in keys]


def _outcome_text(outcomes: dict) -> str:
    return ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in _ordered(outcomes))


def _finite(value) -> bool:
    return isinstance(value, int | float) and math.isfinite(value)


def _num(value, digits: int = 2) -> str:
    return f"{value:.{digits}f}" if _finite(value) else "n/a"


def _pct(value) -> str:
    return f"{100 * value:.1f} %" if _finite(value) else "n/a"


def _e(value) -> str:
    return html.escape("" if value is None else str(value))
