"""`graspdemo throughput`: the highest arrival rate a scenario's cell sustains, in each belt mode.

For each belt mode, episodes of the scenario run at rising arrival rates (objects supplied per
hour: the belt's speed over the spacing). The objects come as an upstream line supplies them
(``belt.feed = "supply"``): on time whatever the belt does, queued at its entry while it stands,
so a cell's own belt stops do not slow its arrivals. A rate is sustained when the share placed
in the right bin is at least ``min_placed_rate`` and the cell placed at the arrival rate: its
release pace (placements per hour after the first ones, which carry its start: metrics.py) at
least PACE_SHARE of it.
The sweep of a mode stops after FAILURES_TO_STOP rates in a row that are not sustained (one
failure can be a single dropped object, not the cell's limit). The highest sustained rate is the
mode's sustainable arrival rate, and its release pace the sustained throughput. A PNG plots
placed share and placed per hour against the arrival rate, both modes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pipelines.scenario import BELT_MODES, Scenario

DEFAULT_RATES_PER_H = (400, 600, 800, 1000, 1100, 1200, 1300, 1400, 1500, 1600, 1800, 2000)
MIN_PLACED_RATE = 0.99
# A cell that keeps up places at the arrival rate; over a short episode the release times jitter
# by part of a cycle, so the pace may read up to this much below it (20 objects: 2 %).
PACE_SHARE = 0.98
FAILURES_TO_STOP = 2


@dataclass(frozen=True)
class ThroughputConfig:
    """objects: fed per episode; seeds: episodes per rate (seed 0, 1, ...); rates_per_h: the
    arrival rates tried, ascending [objects/h]; detector: None for the scenario's."""

    objects: int = 30
    seeds: int = 1
    rates_per_h: tuple[float, ...] = DEFAULT_RATES_PER_H
    min_placed_rate: float = MIN_PLACED_RATE
    modes: tuple[str, ...] = BELT_MODES
    detector: str | None = None

    def __post_init__(self):
        if not isinstance(self.objects, int) or self.objects < 1:
            raise ValueError(f"objects: got {self.objects!r}; expected an integer >= 1")
        if not isinstance(self.seeds, int) or self.seeds < 1:
            raise ValueError(f"seeds: got {self.seeds!r}; expected an integer >= 1")
        rates = tuple(float(r) for r in self.rates_per_h)
        if not rates or any(r <= 0 for r in rates) or list(rates) != sorted(rates):
            raise ValueError(f"rates: got {list(self.rates_per_h)}; expected ascending arrival rates > 0 [objects/h]")
        for mode in self.modes:
            if mode not in BELT_MODES:
                raise ValueError(f"modes: got {mode!r}; expected one of {', '.join(BELT_MODES)}")


def at_rate(scenario: Scenario, mode: str, rate_per_h: float, objects: int) -> Scenario:
    """The scenario in ``mode`` feeding ``objects`` at ``rate_per_h`` (spacing = speed x 3600 / rate)."""
    spacing = scenario.belt.speed_mps * 3600.0 / rate_per_h
    return scenario.replace(belt={"mode": mode, "feed": "supply"}, objects={"spacing_m": spacing}).with_objects(objects)


def sustained(point: dict, min_placed_rate: float) -> bool:
    """Whether a sweep point kept its arrival rate (module docstring)."""
    pace = point["release_pace_per_hour"]
    return bool(point["placed_rate"] >= min_placed_rate and pace is not None
                and pace >= PACE_SHARE * point["arrival_per_hour"])


def sweep(scenario: Scenario, config: ThroughputConfig, out_dir, progress=None) -> dict:
    """Every mode's sweep; returns ``{mode: {"arrival_per_hour", "max_placed_per_hour", "points"}}``."""
    from pipelines.sweep import run_sweep

    result = {}
    for mode in config.modes:
        points, best, failures = [], None, 0
        for rate in config.rates_per_h:
            s = at_rate(scenario, mode, rate, config.objects)
            summary = run_sweep(s, list(range(config.seeds)), Path(out_dir) / f"{mode}_{int(rate)}", video=False,
                                detector_kind=config.detector)
            point = {"arrival_per_hour": rate, "placed_rate": summary["placed_correct_rate"],
                     "placed_per_hour": summary["picks_per_hour_sim"], "missed": summary["missed"],
                     "false_attempts": summary["false_attempts"], "mean_cycle_s_sim": summary["mean_cycle_s_sim"],
                     "belt_stops": summary["belt_stops"], "feed_late_s_max": summary["feed_late_s_max"],
                     "release_pace_per_hour": summary.get("release_pace_per_hour")}
            point["sustained"] = sustained(point, config.min_placed_rate)
            points.append(point)
            if progress is not None:
                progress(mode, point)
            if point["sustained"]:
                best, failures = point, 0
            else:
                failures += 1
                if failures >= FAILURES_TO_STOP:
                    break
        result[mode] = {"arrival_per_hour": None if best is None else best["arrival_per_hour"],
                        "max_placed_per_hour": None if best is None else best["release_pace_per_hour"],
                        "points": points}
    return result


def write_plot(result: dict, path: Path, title: str, min_placed_rate: float = MIN_PLACED_RATE) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for mode, r in result.items():
        x = [p["arrival_per_hour"] for p in r["points"]]
        ax1.plot(x, [100 * (p["placed_rate"] or 0) for p in r["points"]], "o-", label=mode)
        line, = ax2.plot(x, [p["release_pace_per_hour"] or 0 for p in r["points"]], "o-", label=mode)
        late = [p for p in r["points"] if not p.get("sustained", True)]
        ax2.plot([p["arrival_per_hour"] for p in late], [p["release_pace_per_hour"] or 0 for p in late], "x",
                 color=line.get_color(), ms=10, mew=2, label=f"{mode}: not sustained")
    ax1.axhline(100 * min_placed_rate, color="grey", ls="--", lw=1)
    ax1.set(xlabel="arrival rate [objects/h]", ylabel="placed in the right bin [%]", title="placed share")
    ax2.plot(ax2.get_xlim(), ax2.get_xlim(), color="grey", ls=":", lw=1, label="placed = arrived")
    ax2.set(xlabel="arrival rate [objects/h]", ylabel="placed per hour (release pace, simulated)", title="throughput")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
