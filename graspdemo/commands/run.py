"""`graspdemo run`: headless pick-and-place episodes of a scenario (docs/episodes.md)."""

from __future__ import annotations

import argparse
import json
import math
import sys

DESCRIPTION = """\
Calibrate, feed the belt, detect, grasp with the production IK and sort into bins, for one or more
seeds of a scenario; writes <scenario>_seed<S>.json/.mp4/.png (and .rrd with --rerun) under --out,
and the summary of the call as <scenario>_seed<S>_summary.json (one episode) or
<scenario>_seeds<FIRST>-<LAST>_summary.json, with its HTML report (_report.html) beside it.
The options, the scenario, the calibration file and --out are checked before any work."""

EPILOG = """\
exit status:
  0    the summary's success criterion is met (by every episode)
  1    it is not met; every file is still written and the summary printed
  2    bad input: one line on stderr naming the option, file or key; nothing run, nothing written
  130  SIGINT (Ctrl-C), 143 SIGTERM: the running episode ends at its next controller step; its JSON
       and PNG and the summary of the episodes so far are written, then one line on stderr says what
       finished; a second signal exits at once (docs/reliability.md)"""

PROGRAM = "graspdemo run"


def register(sub) -> None:
    p = sub.add_parser(
        "run", help="headless conveyor pick-and-place episodes: metrics JSON, MP4 and summary PNG per seed",
        description=DESCRIPTION, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="default", metavar="NAME|FILE",
                   help="a name in scenarios/ (NAME.toml) or a path to a TOML file (default: %(default)s)")
    p.add_argument("--episodes", type=int, default=1, help="number of episodes (seeds S, S+1, ...; default 1)")
    p.add_argument("--seed", type=int, default=0, help="first seed, >= 0 (default 0)")
    p.add_argument("--out", default="out/episodes", metavar="DIR", help="output folder (default: %(default)s)")
    p.add_argument("--video", action=argparse.BooleanOptionalAction, default=True,
                   help="record the MP4 (default: on)")
    p.add_argument("--rerun", action="store_true", help="also write each episode's Rerun recording, "
                   "<scenario>_seed<S>.rrd (open it with the rerun viewer of the pinned rerun-sdk)")
    p.add_argument("--detector", choices=("maskrcnn", "oracle"), help="override the scenario's detector")
    p.add_argument("--objects", type=int, help="override the scenario's object count (the time limit grows to "
                   "feed them all)")
    p.add_argument("--duration-s", type=float, metavar="S",
                   help="feed objects at the scenario's arrival rate for S simulated seconds (sets the object "
                   "count; the time limit is S plus 30 s for the last picks)")
    p.add_argument("--belt-mode", choices=("tracking", "stop-and-go"), help="override the scenario's belt.mode")
    p.add_argument("--calibration", metavar="FILE", help="read this calibration file instead of calibrating "
                   "(refused when implausible or when its camera does not see the pick zone)")
    p.add_argument("--workers", type=int, default=1, help="parallel processes, one episode each (default 1); "
                   "with --ray alone: the most CPUs of the local Ray instance")
    p.add_argument("--ray", nargs="?", const="local", metavar="ADDRESS",
                   help="one Ray task per episode: no value starts a private local Ray instance for this call "
                   "(all cores, or --workers N), 'auto' joins the cluster `ray start` runs on this machine, "
                   "HOST:PORT (6379) or ray://HOST:PORT (10001) a remote head node; see docs/episodes.md")
    p.add_argument("--json", action="store_true", help="print the merged summary as one JSON object")
    p.set_defaults(func=run)


def check_numbers(args) -> None:
    """The counts and numbers of the options, before anything is read."""
    if args.episodes < 1:
        raise ValueError(f"--episodes: got {args.episodes}; expected an integer >= 1")
    if args.seed < 0:
        raise ValueError(f"--seed: got {args.seed}; expected an integer >= 0 (the first episode's seed)")
    if args.objects is not None and args.objects < 1:
        raise ValueError(f"--objects: got {args.objects}; expected an integer >= 1")
    if args.duration_s is not None:
        if args.objects is not None:
            raise ValueError("--duration-s: given with --objects; expected one of the two (the duration sets "
                             "the count)")
        if not (math.isfinite(args.duration_s) and args.duration_s > 0):
            raise ValueError(f"--duration-s: got {args.duration_s:g}; expected a positive number of simulated seconds")
    if args.workers < 1:
        raise ValueError(f"--workers: got {args.workers}; expected an integer >= 1")


def load(name: str):
    """The scenario NAME or FILE; errors name --scenario (and the file and key)."""
    from pipelines.scenario import load_scenario

    try:
        return load_scenario(name)
    except UnicodeDecodeError as exc:
        raise ValueError(f"--scenario {name}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise ValueError(f"--scenario {name}: cannot read the file ({exc.strerror or exc})") from None
    except ValueError as exc:
        message = str(exc)
        raise ValueError(f"--{message}" if message.startswith("scenario") else f"--scenario {name}: {message}") \
            from None


def scenario_for(args):
    """The scenario with the command line's overrides applied; errors name the option."""
    scenario = load(args.scenario)
    if args.objects is not None:
        try:
            scenario = scenario.with_objects(args.objects)
        except ValueError as exc:
            raise ValueError(f"--objects {args.objects}: {exc}") from None
    if args.duration_s is not None:
        try:
            scenario = scenario.with_duration(args.duration_s)
        except ValueError as exc:
            raise ValueError(f"--duration-s {args.duration_s:g}: {exc}") from None
    if args.belt_mode is not None:
        scenario = scenario.replace(belt={"mode": args.belt_mode})
    from pipelines.cell_setup import check_cell_camera

    check_cell_camera(scenario.cell, f"--scenario {args.scenario}")
    return scenario


def check_calibration(args, scenario) -> None:
    """The calibration file the episodes will read (--calibration, or the scenario's calibration.file):
    refused as pipelines.cell_setup.read_checked_calibration says; its warnings go to stderr."""
    from pipelines.cell_setup import read_checked_calibration

    if args.calibration is not None:
        path, option = args.calibration, "--calibration"
    elif scenario.calibration.mode == "file":
        path, option = scenario.calibration.file, f"--scenario {args.scenario}: calibration.file"
    else:
        return
    _, warnings = read_checked_calibration(path, cell=scenario.cell, option=option)
    for message in warnings:
        print(f"{PROGRAM}: warning: {option} {path}: {message}", file=sys.stderr)


def check_detector(args, scenario) -> None:
    """The learned detector's weights file exists (it is loaded only in the episodes)."""
    if (args.detector or scenario.detector) != "maskrcnn":
        return
    from detectors import DEFAULT_WEIGHTS

    if not DEFAULT_WEIGHTS.is_file():
        raise ValueError(f"--detector maskrcnn: weights file {DEFAULT_WEIGHTS} not found; expected the trained "
                         "model (docs/detector.md), or use --detector oracle")


class Progress:
    """The progress bar, and the metrics of every episode returned: one bar over the episodes, or
    for a single episode over its objects (handled so far of those it feeds, with an ETA)."""

    def __init__(self):
        self.bar = None
        self.seeds: list[int] = []
        self.returned: list[dict] = []
        self.per_object = False

    def start(self, name: str, seeds: list[int], quiet: bool, objects: int = 0) -> None:
        from tqdm import tqdm

        self.seeds = seeds
        self.per_object = len(seeds) == 1 and objects > 0
        total, unit = (objects, "object") if self.per_object else (len(seeds), "episode")
        self.bar = tqdm(total=total, desc=name, unit=unit, file=sys.stderr,
                        disable=not sys.stderr.isatty() and quiet)

    def pick(self, done: int, total: int) -> None:
        """An in-process episode's objects handled so far, of ``total``."""
        if self.per_object:
            self.bar.update(max(0, done - self.bar.n))
        else:
            self.bar.set_postfix_str(f"episode {len(self.returned) + 1}: {done}/{total} objects")

    def episode(self, m: dict) -> None:
        self.returned.append(m)
        self.bar.update(max(0, self.bar.total - self.bar.n) if self.per_object else 1)
        self.bar.set_postfix_str(f"seed {m['seed']}: {m['placed_correct']}/{m['objects']} placed")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def sweep(args, progress: Progress) -> dict:
    """Check every input, then run the episodes; returns the sweep summary."""
    from app.io_paths import check_output_dir
    from pipelines.sweep import check_ray_address, run_sweep

    check_numbers(args)
    check_output_dir(args.out, "--out")
    scenario = scenario_for(args)
    check_calibration(args, scenario)
    check_detector(args, scenario)
    if args.ray is not None:
        check_ray_address(args.ray)  # before the progress bar: a bad address is one clear line
    progress.start(scenario.name, list(range(args.seed, args.seed + args.episodes)), args.json,
                   scenario.objects.count)
    return run_sweep(scenario, progress.seeds, args.out, video=args.video, detector_kind=args.detector,
                     calibration_file=args.calibration, workers=args.workers, on_episode=progress.episode,
                     ray_address=args.ray, rerun=args.rerun, on_pick=progress.pick)


def run(args) -> int:
    from pipelines import interrupts

    progress = Progress()
    with interrupts.handling(PROGRAM):
        summary = None
        try:
            summary = sweep(args, progress)
        except interrupts.Interrupted:
            pass  # before the sweep, or outside its own handling: nothing to summarise
        finally:
            progress.close()
        if interrupts.requested():
            line = interrupted_line(interrupts.requested(), progress.seeds, progress.returned, summary)
            print(f"{PROGRAM}: {line}", file=sys.stderr)
            return interrupts.exit_code()
    return report(summary, args.json)


def interrupted_line(name: str, seeds: list[int], returned: list[dict], summary: dict | None) -> str:
    """One line: the signal, what finished, the files written."""
    if not seeds:
        return f"interrupted ({name}) before the first episode; nothing written"
    whole = [m for m in returned if not m.get("interrupted")]
    text = f"interrupted ({name}) after {len(whole)} of {len(seeds)} episode(s)"
    partial = [m for m in returned if m.get("interrupted")]
    if partial:
        m = partial[0]
        text += f", seed {m['seed']} stopped with {len(m['picks'])} of {m['objects']} objects handled"
    outputs = summary["outputs"] if summary else []
    return text + ("; wrote " + ", ".join(outputs) if outputs else "; no episode finished, nothing written")


def report(summary: dict, as_json: bool) -> int:
    """Print the summary; 0 when its success criterion is met, else 1."""
    code = 0 if summary["success"] else 1
    if as_json:
        print(json.dumps(summary))
        return code
    s = summary
    print(f"{s['scenario']}: {s['episodes']} episode(s), {s['objects']} objects, placed in the right bin "
          f"{s['placed_correct']} ({100 * (s['placed_correct_rate'] or 0):.1f} %), outcomes {s['outcomes']}")
    print(f"belt mode {s['belt_mode']}: missed {s['missed']}, false attempts {s['false_attempts']}")
    failures = ", ".join(f"{k} {v}" for k, v in sorted(s["grasp_failures"].items())) or "none"
    print(f"grasps: {s['grasp_successes']} of {s['grasp_attempts']} attempts at objects held to a bin "
          f"(failures: {failures})")
    print(f"mean cycle {s['mean_cycle_s_sim']} s simulated, {s['picks_per_hour_sim']} picks/h simulated, "
          f"wall {s['wall_s']:.1f} s ({s['wall_s_per_pick']:.2f} s per pick), success criterion "
          f"{'met' if s['success'] else 'NOT met'}")
    print("wrote " + ", ".join(s["outputs"]))
    return code
