"""What an episode records: one row per pick, the episode's totals, and the merge over episodes.

Everything here is plain data (JSON-ready). Wall-clock fields are named ``*_wall*`` or
``wall_*`` / ``real_time_factor`` / ``render_fps``, so the determinism check can drop them.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from app.io_paths import atomic_write_text

WALL_KEYS = ("wall_s", "cycle_s_wall", "mean_cycle_s_wall", "real_time_factor", "render_fps", "wall_s_per_pick",
             "calibration_wall_s", "video_wall_s",
             "rss_mb", "rss_start_mb", "rss_end_mb", "rss_growth_mb")  # the machine's, not the episode's
WINDOW_S = 600.0  # placed rate per window of this much simulated time (by when the objects were fed)
PACE_WARMUP = 2  # the first releases, left out of the release pace (episode_totals)


@dataclass
class PickRecord:
    """One object handled (or not).

    body/true_class/model: the simulator's ground truth (evaluation only; model: the name of the
    file model it was built from, "" for a built-in class); class_name/score: what the
    detector said; outcome: "placed" (in the bin of ``placed_bin``), "dropped" (released
    outside every bin), "grasp_failed" (every attempt), "unreachable" (IK or motion), "not_detected",
    "missed" (passed the pick zone unhandled); correct: placed in the bin of its true class.
    """

    index: int
    body: int
    true_class: str
    model: str = ""
    class_name: str = ""
    score: float = float("nan")
    outcome: str = "missed"
    correct: bool = False
    placed_bin: str = ""
    attempts: int = 0
    grasp_T_base_tcp: list | None = None
    grasp_width_m: float = float("nan")
    grasp_error_m: float = float("nan")
    ik_iterations: int = 0
    ik_position_error_m: float = float("nan")
    ik_angle_error_rad: float = float("nan")
    reason: str = ""
    start_s_sim: float = float("nan")
    cycle_s_sim: float = float("nan")
    cycle_s_wall: float = float("nan")
    phases_s_sim: dict = field(default_factory=dict)
    released_s_sim: float = float("nan")
    fed_s_sim: float = float("nan")
    rss_mb: float = float("nan")


@dataclass
class Attempt:
    """One grasp attempt, as the controller saw it, and what the scorer found.

    track: the controller's track id; class_name/score: what the detector said; result:
    "released" (over the bin of ``class_name``), "empty" (the fingers closed on nothing),
    "lost" (the object left the fingers before the bin) or "unreachable" (no motion to it);
    reason: why not released; target_bin: the bin the carry went to. body/true_class: the
    scorer's ground truth (the object between the fingers when they closed, else the one nearest
    to where they closed; -1: none). failure: for an attempt at an object that was not released,
    "slipped" (lost from the fingers), "empty" (closed beside it), "collided" (closed beside it and
    the object fell off the belt) or "unreachable".
    """

    index: int
    track: int
    class_name: str
    score: float
    result: str = "unreachable"
    reason: str = ""
    grasp_T_base_tcp: list | None = None
    grasp_width_m: float = float("nan")
    grasp_family: str = ""  # the planned grasp's family (pipelines/grasp_planner.py), "" for the top-down one
    jaw_opening_m: float = float("nan")  # the planned grasp's finger opening on the way in [m]; NaN: top-down
    approach_opening_m: float = float("nan")  # each finger's opening the jaws went in with [m]
    ik_iterations: int = 0
    ik_position_error_m: float = float("nan")
    ik_angle_error_rad: float = float("nan")
    start_s_sim: float = float("nan")
    released_s_sim: float = float("nan")
    cycle_s_sim: float = float("nan")
    cycle_s_wall: float = float("nan")
    phases_s_sim: dict = field(default_factory=dict)
    closed: bool = False
    target_bin: str = ""
    body: int = -1
    true_class: str = ""
    failure: str = ""


FAILURES = {"lost": "slipped", "empty": "empty", "unreachable": "unreachable"}  # Attempt.result -> failure


def grasp_totals(attempts) -> dict:
    """Grasp success per attempt at a real object (``body`` >= 0; false attempts are counted
    apart): attempts, successes (held until released over a bin), the rate, failures by reason."""
    at_objects = [a for a in attempts if a.body >= 0]
    failures: dict[str, int] = {}
    for a in at_objects:
        if a.result != "released":
            failures[a.failure or a.result] = failures.get(a.failure or a.result, 0) + 1
    successes = sum(a.result == "released" for a in at_objects)
    return {"grasp_attempts": len(at_objects), "grasp_successes": successes,
            "grasp_success_rate": successes / len(at_objects) if at_objects else float("nan"),
            "grasp_failures": failures}


def _clean(value):
    """JSON-safe: NaN/inf -> None, numpy scalars -> Python numbers."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def pick_dict(record: PickRecord) -> dict:
    return _clean(asdict(record))


def write_json(path: Path, data: dict) -> Path:
    """Write atomically: a unique temporary file beside ``path``, then a rename (app.io_paths), so a
    partial file never replaces a finished one and concurrent writers never share a temporary."""
    return atomic_write_text(path, json.dumps(_clean(data), indent=1))


def episode_totals(picks: list[PickRecord], objects: int, sim_s: float, wall_s: float, attempts=(),
                   first_seen_s: float | None = None) -> dict:
    """Per-episode figures from the pick rows: rates over all ``objects`` fed onto the belt.

    missed: objects that left the reachable window (or stayed on the belt) without an attempt;
    false_attempts: attempts whose fingers closed where no object was; picks_per_hour_sim: objects
    placed in the right bin per hour of simulated time from ``first_seen_s`` (the first object
    entering the camera's view) to the last such placement (``span_s_sim``); release_pace_per_hour:
    the steady pace of those placements, one fewer than their count over the time from the first
    release to the last (``release_span_s_sim``): the rate at which the cell placed, free of the
    first object's wait to be seen and picked, counted from the PACE_WARMUP + 1-th release on (the
    first releases carry the cell's start: an empty belt, no belt stops before them yet)."""
    placed = [p for p in picks if p.outcome == "placed"]
    correct = [p for p in placed if p.correct]
    cycles = [p.cycle_s_sim for p in picks if p.outcome in ("placed", "dropped") and np.isfinite(p.cycle_s_sim)]
    walls = [p.cycle_s_wall for p in picks if p.outcome in ("placed", "dropped") and np.isfinite(p.cycle_s_wall)]
    outcomes: dict[str, int] = {}
    for p in picks:
        outcomes[p.outcome] = outcomes.get(p.outcome, 0) + 1
    unhandled = objects - len(picks)
    if unhandled:
        outcomes["not_reached"] = unhandled
    releases = [p.released_s_sim for p in correct if np.isfinite(p.released_s_sim)]
    span = max(releases) - first_seen_s if releases and first_seen_s is not None else float("nan")
    ordered = sorted(releases)
    paced = ordered[PACE_WARMUP:] if len(ordered) > PACE_WARMUP + 2 else ordered
    release_span = paced[-1] - paced[0] if len(paced) >= 2 else None  # None, not NaN: JSON null, comparable
    return {
        "objects": objects,
        "placed": len(placed),
        "placed_correct": len(correct),
        "placed_correct_rate": len(correct) / objects if objects else float("nan"),
        "missed": outcomes.get("missed", 0) + unhandled,
        "not_placed": objects - len(placed),
        "false_attempts": sum(1 for a in attempts if a.closed and a.body < 0),
        "attempts": len(attempts),
        **grasp_totals(attempts),
        "outcomes": outcomes,
        "mean_cycle_s_sim": float(np.mean(cycles)) if cycles else float("nan"),
        "mean_cycle_s_wall": float(np.mean(walls)) if walls else float("nan"),
        "picks_per_hour_sim": 3600.0 * len(correct) / span if span > 0 else float("nan"),
        "span_s_sim": span,
        "release_pace_per_hour": 3600.0 * (len(paced) - 1) / release_span if release_span else None,
        "release_span_s_sim": release_span,
        "release_paced": len(paced),
        "sim_s": sim_s,
        "wall_s": wall_s,
        "wall_s_per_pick": wall_s / max(len(picks), 1),
        "real_time_factor": sim_s / wall_s if wall_s > 0 else float("nan"),
    }


def process_rss_mb() -> float:
    """This process' resident set size [MB]."""
    import psutil

    return psutil.Process().memory_info().rss / 1e6


def windows(picks: list[PickRecord], window_s: float = WINDOW_S) -> list[dict]:
    """Objects grouped by when they were fed, ``window_s`` [s] at a time: per window its start
    and end [s], how many were fed, and how many (and what fraction) ended in the right bin."""
    grouped: dict[int, list[PickRecord]] = {}
    for p in picks:
        if np.isfinite(p.fed_s_sim):
            grouped.setdefault(int(p.fed_s_sim // window_s), []).append(p)
    return [{"from_s": k * window_s, "to_s": (k + 1) * window_s, "fed": len(rows),
             "placed_correct": sum(p.correct for p in rows),
             "placed_correct_rate": sum(p.correct for p in rows) / len(rows)} for k, rows in sorted(grouped.items())]


def without_wall_clock(data):
    """A copy with every wall-clock field removed (for determinism checks)."""
    if isinstance(data, dict):
        return {k: without_wall_clock(v) for k, v in data.items() if k not in WALL_KEYS and k != "outputs"}
    if isinstance(data, list):
        return [without_wall_clock(v) for v in data]
    return data


def merge(episodes: list[dict]) -> dict:
    """One summary over episodes: totals, rates over all objects, means over all picks."""
    objects = sum(e["objects"] for e in episodes)
    correct = sum(e["placed_correct"] for e in episodes)
    cycles = [p["cycle_s_sim"] for e in episodes for p in e["picks"]
              if p["outcome"] in ("placed", "dropped") and p["cycle_s_sim"] is not None]
    picks = sum(len(e["picks"]) for e in episodes)
    wall = sum(e["wall_s"] for e in episodes)
    span = sum(e["span_s_sim"] or 0.0 for e in episodes)
    paced_episodes = [e for e in episodes if e.get("release_span_s_sim")]
    paced = sum(e["release_paced"] - 1 for e in paced_episodes)
    release_span = sum(e["release_span_s_sim"] for e in paced_episodes)
    outcomes: dict[str, int] = {}
    failures: dict[str, int] = {}
    for e in episodes:
        for k, v in e["outcomes"].items():
            outcomes[k] = outcomes.get(k, 0) + v
        for k, v in e.get("grasp_failures", {}).items():
            failures[k] = failures.get(k, 0) + v
    grasps = sum(e.get("grasp_attempts", 0) for e in episodes)
    held = sum(e.get("grasp_successes", 0) for e in episodes)
    return _clean({
        "scenario": episodes[0]["scenario"] if episodes else "",
        "belt_mode": episodes[0].get("belt_mode", "") if episodes else "",
        "episodes": len(episodes),
        "seeds": [e["seed"] for e in episodes],
        "objects": objects,
        "placed_correct": correct,
        "placed_correct_rate": correct / objects if objects else float("nan"),
        "outcomes": outcomes,
        "missed": sum(e["missed"] for e in episodes),
        "false_attempts": sum(e.get("false_attempts", 0) for e in episodes),
        "grasp_attempts": grasps, "grasp_successes": held,
        "grasp_success_rate": held / grasps if grasps else float("nan"), "grasp_failures": failures,
        "belt_stops": sum(e.get("belt_stops", 0) for e in episodes),
        "arm_freed": sum(e.get("arm_freed", 0) for e in episodes),
        "carry_frames": sum(e.get("carry_frames", 0) for e in episodes),
        "feed_late_s_max": max((e.get("feed_late_s_max", 0.0) for e in episodes), default=0.0),
        "mean_cycle_s_sim": float(np.mean(cycles)) if cycles else float("nan"),
        "picks_per_hour_sim": 3600.0 * correct / span if span > 0 else float("nan"),
        "release_pace_per_hour": 3600.0 * paced / release_span if release_span > 0 else None,
        "wall_s": wall,
        "wall_s_per_pick": wall / max(picks, 1),
        "real_time_factor": sum(e["sim_s"] for e in episodes) / wall if wall > 0 else float("nan"),
        "success": all(e["success"]["met"] for e in episodes),
        "calibration_error_mm_max": max((e["calibration"].get("translation_error_mm") or 0.0) for e in episodes)
        if episodes else None,
        "outputs": [path for e in episodes for path in e["outputs"].values()],
    })
