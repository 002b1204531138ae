"""Many episodes: seeds one after another, in parallel processes (spawn context) or as tasks on a
Ray cluster, merged into one summary.

Each worker runs whole episodes (its own PyBullet client, its own generator from its seed), so
results do not depend on the number of workers or on where an episode ran.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import socket
from pathlib import Path

from pipelines.metrics import merge, write_json
from pipelines.scenario import Scenario

RAY_CONNECT_TIMEOUT_S = 5.0
_RAY_EXPECTED = ("expected no value or 'local' (a private Ray instance on this machine), 'auto' (the cluster "
                 "`ray start` runs on this machine), HOST:PORT of a head node (GCS, 6379 by default) or "
                 "ray://HOST:PORT (Ray Client, 10001 by default)")


def _one(job: tuple) -> dict:
    scenario, seed, out_dir, video, detector_kind, calibration_file = job
    from pipelines.episode import run_episode

    return run_episode(scenario, seed, out_dir, video=video, detector_kind=detector_kind,
                       calibration_file=calibration_file)


def run_sweep(scenario: Scenario, seeds: list[int], out_dir, video: bool = True, detector_kind: str | None = None,
              calibration_file: str | None = None, workers: int = 1, on_episode=None,
              ray_address: str | None = None) -> dict:
    """Run every seed; ``on_episode(metrics)`` after each; returns the merged summary (also
    written to ``<out_dir>/<scenario>_summary.json``).

    ``ray_address``: None runs here (``workers`` processes); otherwise one Ray task per seed, on
    "local" (a private instance, at most ``workers`` CPUs when ``workers`` > 1, else all cores),
    "auto", "HOST:PORT" or "ray://HOST:PORT". The episodes are merged in the order of ``seeds``
    whatever order they finish in.
    """
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers: got {workers!r}; expected an integer >= 1")
    jobs = [(scenario, int(s), str(out_dir), video, detector_kind, calibration_file) for s in seeds]
    if ray_address is not None:
        episodes = _run_on_ray(jobs, ray_address, workers, on_episode)
    elif workers == 1 or len(jobs) == 1:
        episodes = []
        for job in jobs:
            episodes.append(_one(job))
            if on_episode is not None:
                on_episode(episodes[-1])
    else:
        episodes = []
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


def check_ray_address(address: str) -> None:
    """Raise ValueError, naming ``--ray``, unless ``address`` is "local", "auto" or a HOST:PORT
    (optionally ray://) that accepts a TCP connection within RAY_CONNECT_TIMEOUT_S [s].

    The probe fails fast where ``ray.init`` would retry the GCS for minutes.
    """
    if address in ("local", "auto"):
        return
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--ray: got {address!r}; {_RAY_EXPECTED}")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=RAY_CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise ValueError(f"--ray: cannot reach a Ray cluster at {address!r} ({exc}); {_RAY_EXPECTED}") from None


def _run_on_ray(jobs: list[tuple], address: str, workers: int, on_episode) -> list[dict]:
    """One Ray task (1 CPU) per job; returns the metrics in job order."""
    check_ray_address(address)
    import ray

    started = not ray.is_initialized()  # a caller's own Ray session is used as it is, and left open
    if started:
        quiet = {"logging_level": logging.ERROR, "log_to_driver": False}
        try:
            if address == "local":
                ray.init(address="local", num_cpus=workers if workers > 1 else None, include_dashboard=False,
                         **quiet)
            else:
                ray.init(address=address, **quiet)
        except (ConnectionError, RuntimeError) as exc:
            hint = ""
            if address not in ("auto", "local") and "RAY_AUTH_MODE" not in os.environ:
                # Ray sends its token to an explicit address only when told to.
                hint = ("; a cluster with token authentication (Ray's default) also needs RAY_AUTH_MODE=token "
                        "and its token here (~/.ray/auth_token or RAY_AUTH_TOKEN)")
            raise ValueError(f"--ray: cannot connect to a Ray cluster at {address!r} ({exc}); "
                             f"{_RAY_EXPECTED}{hint}") from None
    # Same absolute paths on every node: one folder on a shared file system, else each node's own disk.
    jobs = [(scenario, seed, str(Path(out_dir).resolve()), video, detector_kind,
             calibration_file and str(Path(calibration_file).resolve()))
            for scenario, seed, out_dir, video, detector_kind, calibration_file in jobs]
    remote_one = ray.remote(num_cpus=1)(_one)
    index = {remote_one.remote(job): i for i, job in enumerate(jobs)}
    pending = list(index)
    episodes: list[dict | None] = [None] * len(jobs)
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            metrics = ray.get(done[0])
            episodes[index[done[0]]] = metrics
            if on_episode is not None:
                on_episode(metrics)
    finally:
        for ref in pending:  # after a failed episode: do not leave the rest running on a cluster
            ray.cancel(ref)
        if started:
            ray.shutdown()
    return episodes
