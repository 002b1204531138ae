"""A soak: many short episodes in one process, the process' memory (RSS) after each, and the last
episode run again in a fresh process to show that nothing carried over from the ones before.

    result = soak(load_scenario("default").with_objects(2), episodes=200, out_dir="out/soak")
"""

from __future__ import annotations

import multiprocessing
from pathlib import Path

from pipelines.metrics import process_rss_mb, without_wall_clock, write_json

BASELINE_EPISODE = 1  # growth is measured from after this episode (the first loads models and compiles kernels)


def soak(scenario, episodes: int, out_dir, detector_kind: str | None = None, calibration_file: str | None = None,
         on_episode=None) -> dict:
    """Run seeds 0..episodes-1 one after another here; returns (and writes to
    ``<out_dir>/<scenario>_soak.json``, after every episode) the RSS after each episode [MB], its
    growth from after episode BASELINE_EPISODE to the end, the episodes that could not run (their
    ValueError), and whether the last episode's metrics (wall-clock fields aside) equal a fresh
    process' run of the same seed."""
    from pipelines.episode import run_episode
    from pipelines.sweep import _one

    if not isinstance(episodes, int) or episodes < BASELINE_EPISODE + 1:
        raise ValueError(f"episodes: got {episodes!r}; expected an integer >= {BASELINE_EPISODE + 1}")
    out_dir = Path(out_dir)
    path = out_dir / f"{scenario.name}_soak.json"
    rss = [process_rss_mb()]
    placed, errors = [], []
    last = None
    for seed in range(episodes):
        try:
            last = run_episode(scenario, seed, out_dir / "episodes", video=False, detector_kind=detector_kind,
                               calibration_file=calibration_file)
            placed.append(last["placed_correct_rate"])
        except ValueError as exc:  # an episode that cannot run (e.g. its calibration): noted, the soak goes on
            errors.append({"seed": seed, "error": str(exc)})
        rss.append(process_rss_mb())
        write_json(path, {"scenario": scenario.name, "episodes_done": seed + 1, "rss_mb": rss, "errors": errors})
        if on_episode is not None:
            on_episode(seed, rss[-1])
    job = (scenario, episodes - 1, str(out_dir / "fresh"), False, detector_kind, calibration_file, False)
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        fresh = pool.apply(_one, (job,))
    result = {
        "scenario": scenario.name, "episodes": episodes, "objects_per_episode": scenario.objects.count,
        "detector": detector_kind or scenario.detector, "calibration": "file" if calibration_file else "sim",
        "rss_mb": rss, "rss_baseline_mb": rss[BASELINE_EPISODE + 1], "rss_end_mb": rss[-1],
        "rss_growth_mb": rss[-1] - rss[BASELINE_EPISODE + 1],
        "placed_correct_rate_mean": sum(placed) / len(placed) if placed else float("nan"),
        "errors": errors,
        "last_episode_identical_to_fresh_process": last is not None and without_wall_clock(_comparable(last)) ==
        without_wall_clock(_comparable(fresh)),
    }
    write_json(path, result)
    return result


def _comparable(metrics: dict) -> dict:
    """The episode's metrics without what names its output folder or the process' memory."""
    return {k: v for k, v in metrics.items() if k not in ("outputs", "rss_start_mb", "rss_end_mb")}


def write_plot(result: dict, path) -> Path:
    """RSS against episode (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.2), dpi=110)
    ax.plot(range(len(result["rss_mb"])), result["rss_mb"], lw=1.2)
    ax.set_xlabel("episodes finished")
    ax.set_ylabel("RSS [MB]")
    ax.set_title(f"{result['scenario']}: {result['episodes']} episodes in one process, "
                 f"growth {result['rss_growth_mb']:+.1f} MB after episode {BASELINE_EPISODE + 1}", fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
