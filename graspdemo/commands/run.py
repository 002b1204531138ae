"""`graspdemo run`: headless pick-and-place episodes of a scenario (docs/episodes.md)."""

from __future__ import annotations

import argparse
import json
import sys


def register(sub) -> None:
    p = sub.add_parser(
        "run", help="headless conveyor pick-and-place episodes: metrics JSON, MP4 and summary PNG per seed",
        description="Calibrate, feed the belt, detect, grasp with the production IK and sort into bins, for "
        "one or more seeds of a scenario; writes <scenario>_seed<S>.json/.mp4/.png under --out.")
    p.add_argument("--scenario", default="default", metavar="NAME|FILE",
                   help="a name in scenarios/ (NAME.toml) or a path to a TOML file (default: %(default)s)")
    p.add_argument("--episodes", type=int, default=1, help="number of episodes (seeds S, S+1, ...; default 1)")
    p.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--out", default="out/episodes", metavar="DIR", help="output folder (default: %(default)s)")
    p.add_argument("--video", action=argparse.BooleanOptionalAction, default=True,
                   help="record the MP4 (default: on)")
    p.add_argument("--detector", choices=("maskrcnn", "oracle"), help="override the scenario's detector")
    p.add_argument("--objects", type=int, help="override the scenario's object count (the time limit grows to "
                   "feed them all)")
    p.add_argument("--belt-mode", choices=("tracking", "stop-and-go"), help="override the scenario's belt.mode")
    p.add_argument("--calibration", metavar="FILE", help="read this calibration file instead of calibrating")
    p.add_argument("--workers", type=int, default=1, help="parallel processes, one episode each (default 1); "
                   "with --ray alone: the most CPUs of the local Ray instance")
    p.add_argument("--ray", nargs="?", const="local", metavar="ADDRESS",
                   help="one Ray task per episode: no value starts a private local Ray instance for this call "
                   "(all cores, or --workers N), 'auto' joins the cluster `ray start` runs on this machine, "
                   "HOST:PORT (6379) or ray://HOST:PORT (10001) a remote head node; see docs/episodes.md")
    p.add_argument("--json", action="store_true", help="print the merged summary as one JSON object")
    p.set_defaults(func=run)


def run(args) -> int:
    from pipelines.scenario import load_scenario
    from pipelines.sweep import check_ray_address, run_sweep

    if args.episodes < 1:
        raise ValueError(f"--episodes: got {args.episodes}; expected an integer >= 1")
    scenario = load_scenario(args.scenario)
    if args.objects is not None:
        if args.objects < 1:
            raise ValueError(f"--objects: got {args.objects}; expected an integer >= 1")
        scenario = scenario.with_objects(args.objects)
    if args.belt_mode is not None:
        scenario = scenario.replace(belt={"mode": args.belt_mode})
    if args.ray is not None:
        check_ray_address(args.ray)  # before the progress bar: a bad address is one clear line
    seeds = list(range(args.seed, args.seed + args.episodes))
    from tqdm import tqdm

    bar = tqdm(total=len(seeds), desc=f"{scenario.name}", unit="episode", file=sys.stderr,
               disable=not sys.stderr.isatty() and args.json)

    def done(m: dict) -> None:
        bar.update(1)
        bar.set_postfix_str(f"seed {m['seed']}: {m['placed_correct']}/{m['objects']} placed")

    summary = run_sweep(scenario, seeds, args.out, video=args.video, detector_kind=args.detector,
                        calibration_file=args.calibration, workers=args.workers, on_episode=done,
                        ray_address=args.ray)
    bar.close()
    if args.json:
        print(json.dumps(summary))
        return 0
    s = summary
    print(f"{s['scenario']}: {s['episodes']} episode(s), {s['objects']} objects, placed in the right bin "
          f"{s['placed_correct']} ({100 * (s['placed_correct_rate'] or 0):.1f} %), outcomes {s['outcomes']}")
    print(f"belt mode {s['belt_mode']}: missed {s['missed']}, false attempts {s['false_attempts']}")
    print(f"mean cycle {s['mean_cycle_s_sim']} s simulated, {s['picks_per_hour_sim']} picks/h simulated, "
          f"wall {s['wall_s']:.1f} s ({s['wall_s_per_pick']:.2f} s per pick), success criterion "
          f"{'met' if s['success'] else 'NOT met'}")
    print("wrote " + ", ".join(s["outputs"]))
    return 0
