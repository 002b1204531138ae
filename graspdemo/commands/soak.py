"""`graspdemo soak`: many short episodes in one process, its memory after each (docs/reliability.md)."""

from __future__ import annotations

import json
import sys


def register(sub) -> None:
    p = sub.add_parser(
        "soak", help="many short episodes in one process: RSS after each, the last one re-run in a fresh process",
        description="Runs seeds 0..N-1 of a scenario one after another in this process (no video) and records the "
        "process' resident memory after each; then runs the last seed in a fresh process and compares the "
        "metrics. Writes <scenario>_soak.json and <scenario>_soak.png under --out.")
    p.add_argument("--scenario", default="default", metavar="NAME|FILE", help="(default %(default)s)")
    p.add_argument("--episodes", type=int, default=200, help="(default %(default)s)")
    p.add_argument("--objects", type=int, default=2, help="objects per episode (default %(default)s)")
    p.add_argument("--detector", choices=("maskrcnn", "oracle"), help="override the scenario's detector")
    p.add_argument("--calibration", metavar="FILE", help="read this calibration file instead of calibrating")
    p.add_argument("--out", default="out/soak", metavar="DIR", help="(default %(default)s)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=run)


def run(args) -> int:
    from app.io_paths import check_output_dir
    from pipelines.scenario import load_scenario
    from pipelines.soak import BASELINE_EPISODE, soak, write_plot

    if args.episodes < BASELINE_EPISODE + 1:
        raise ValueError(f"--episodes: got {args.episodes}; expected an integer >= {BASELINE_EPISODE + 1}")
    if args.objects < 1:
        raise ValueError(f"--objects: got {args.objects}; expected an integer >= 1")
    out = check_output_dir(args.out, "--out")
    scenario = load_scenario(args.scenario).with_objects(args.objects)
    if args.calibration:
        from pipelines.cell_setup import read_checked_calibration

        read_checked_calibration(args.calibration, cell=scenario.cell, option="--calibration")
    from tqdm import tqdm

    bar = tqdm(total=args.episodes, desc=f"soak {scenario.name}", unit="episode", file=sys.stderr,
               disable=not sys.stderr.isatty())
    result = soak(scenario, args.episodes, out, detector_kind=args.detector, calibration_file=args.calibration,
                  on_episode=lambda seed, rss: (bar.update(1), bar.set_postfix_str(f"RSS {rss:.0f} MB")))
    bar.close()
    png = write_plot(result, out / f"{scenario.name}_soak.png")
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"{scenario.name}: {result['episodes']} episodes of {result['objects_per_episode']} objects in one process; "
          f"RSS {result['rss_baseline_mb']:.0f} MB after episode {BASELINE_EPISODE + 1}, {result['rss_end_mb']:.0f} MB "
          f"at the end ({result['rss_growth_mb']:+.1f} MB); last episode identical to a fresh process: "
          f"{result['last_episode_identical_to_fresh_process']}")
    print(f"wrote {out / (scenario.name + '_soak.json')}, {png}")
    return 0
