"""Many episodes: seeds one after another or in parallel processes (spawn context), merged.

Each worker runs whole episodes (its own PyBullet client, its own generator from its seed), so
results do not depend on the number of workers.
"""

from __future__ import annotations

import multiprocessing
from pathlib import Path

from pipelines.metrics import merge, write_json
from pipelines.scenario import Scenario


def _one(job: tuple) -> dict:
    scenario, seed, out_dir, video, detector_kind, calibration_file = job
    from pipelines.episode import run_episode

    return run_episode(scenario, seed, out_dir, video=video, detector_kind=detector_kind,
                       calibration_file=calibration_file)


def run_sweep(scenario: Scenario, seeds: list[int], out_dir, video: bool = True, detector_kind: str | None = None,
              calibration_file: str | None = None, workers: int = 1, on_episode=None) -> dict:
    """Run every seed; ``on_episode(metrics)`` after each; returns the merged summary (also
    written to ``<out_dir>/<scenario>_summary.json``)."""
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers: got {workers!r}; expected an integer >= 1")
    jobs = [(scenario, int(s), str(out_dir), video, detector_kind, calibration_file) for s in seeds]
    episodes = []
    if workers == 1 or len(jobs) == 1:
        for job in jobs:
            episodes.append(_one(job))
            if on_episode is not None:
                on_episode(episodes[-1])
    else:
        with multiprocessing.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
            for metrics in pool.imap(_one, jobs):
                episodes.append(metrics)
                if on_episode is not None:
                    on_episode(metrics)
    summary = merge(episodes)
    path = Path(out_dir) / f"{scenario.name}_summary.json"
    summary["outputs"] = [*summary["outputs"], str(path)]
    write_json(path, {**summary, "per_episode": [{k: e[k] for k in ("seed", "objects", "placed_correct",
                                                                   "placed_correct_rate", "mean_cycle_s_sim",
                                                                   "wall_s", "success")} for e in episodes]})
    return summary
