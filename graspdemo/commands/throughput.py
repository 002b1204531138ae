"""`graspdemo throughput`: the highest sustainable arrival rate of a scenario, per belt mode."""

from __future__ import annotations

import json
import sys


def register(sub) -> None:
    p = sub.add_parser(
        "throughput", help="raise the arrival rate until the placed share drops, in both belt modes (table + PNG)",
        description="Episodes of the scenario at rising arrival rates, in each belt mode, the objects supplied on "
        "time and queued while the belt stands, until the share placed in the right bin falls below --min-placed "
        "or the cell places slower than 98 % of the arrivals; prints per mode the highest sustainable arrival rate "
        "and its placed-per-hour pace, and writes a plot (docs/episodes.md, Throughput).")
    p.add_argument("--scenario", default="default", metavar="NAME|FILE", help="(default %(default)s)")
    p.add_argument("--objects", type=int, default=30,
                   help="objects per episode (default %(default)s; with fewer, one late pick and the "
                        "first and last objects' waits weigh more on the pace: 60 measures the steady state)")
    p.add_argument("--seeds", type=int, default=1, help="episodes per rate, seeds 0.. (default %(default)s)")
    p.add_argument("--rates", metavar="R,R,...", help="arrival rates to try, objects/h, ascending "
                   "(default 400,600,800,1000,1100,...,2000)")
    p.add_argument("--modes", default="tracking,stop-and-go", help="belt modes (default %(default)s)")
    p.add_argument("--min-placed", type=float, default=0.99, help="sustainable: at least this share placed "
                   "(default %(default)s)")
    p.add_argument("--detector", choices=("maskrcnn", "oracle"), help="override the scenario's detector")
    p.add_argument("--out", default="out/throughput", metavar="DIR", help="episodes and the PNG (default %(default)s)")
    p.add_argument("--png", metavar="FILE", help="the plot (default DIR/<scenario>_throughput.png)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=run)


def _rates(text: str | None) -> tuple[float, ...]:
    from pipelines.throughput import DEFAULT_RATES_PER_H

    if text is None:
        return DEFAULT_RATES_PER_H
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--rates: got {text!r}; expected comma-separated numbers (objects/h)") from None


def run(args) -> int:
    from pathlib import Path

    from pipelines.scenario import load_scenario
    from pipelines.throughput import ThroughputConfig, sweep, write_plot

    scenario = load_scenario(args.scenario)
    config = ThroughputConfig(objects=args.objects, seeds=args.seeds, rates_per_h=_rates(args.rates),
                              min_placed_rate=args.min_placed, modes=tuple(args.modes.split(",")),
                              detector=args.detector)
    png = Path(args.png) if args.png else Path(args.out) / f"{scenario.name}_throughput.png"

    def show(mode: str, point: dict) -> None:
        placed = 100 * (point["placed_rate"] or 0)
        print(f"{mode:>12} arrival {point['arrival_per_hour']:6.0f}/h: placed {placed:5.1f} %, "
              f"pace {point['release_pace_per_hour'] or 0:6.0f}/h, missed {point['missed']}, longest wait at the entry "
              f"{point['feed_late_s_max']:.1f} s{'' if point['sustained'] else ' (not sustained)'}", file=sys.stderr)

    result = sweep(scenario, config, args.out, progress=None if args.json else show)
    write_plot(result, png, f"{scenario.name}: {config.objects} objects x {config.seeds} seed(s) per rate",
               config.min_placed_rate)
    if args.json:
        print(json.dumps({**{m: {k: v for k, v in r.items() if k != "points"} for m, r in result.items()},
                          "points": {m: r["points"] for m, r in result.items()}, "png": str(png)}))
        return 0
    for mode, r in result.items():
        if r["arrival_per_hour"] is None:
            print(f"{mode}: no rate tried was sustained "
                  f"({100 * config.min_placed_rate:.0f} % placed at the arrival pace)")
        else:
            print(f"{mode}: sustains {r['arrival_per_hour']:.0f} arrivals/h, {r['max_placed_per_hour']:.0f} placed/h")
    print(f"wrote {png}")
    return 0
