"""Many episodes: seeds one after another, in parallel processes (spawn context) or as tasks on a
Ray cluster, merged into one summary.

Each worker runs whole episodes (its own PyBullet client, its own generator from its seed), so
results do not depend on the number of workers or on where an episode ran.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import socket
from pathlib import Path

from pipelines import interrupts
from pipelines.metrics import merge, write_json
from pipelines.report_html import report_name, write_report
from pipelines.scenario import Scenario

RAY_CONNECT_TIMEOUT_S = 5.0
RAY_POLL_S = 0.2  # how often the wait for Ray tasks looks for an interrupt [s]
_RAY_EXPECTED = ("expected no value or 'local' (a private Ray instance on this machine), 'auto' (the cluster "
                 "`ray start` runs on this machine), HOST:PORT of a head node (GCS, 6379 by default) or "
                 "ray://HOST:PORT (Ray Client, 10001 by default)")


def _one(job: tuple, progress=None) -> dict:
    scenario, seed, out_dir, video, detector_kind, calibration_file, rerun = job
    from pipelines.episode import run_episode

    return run_episode(scenario, seed, out_dir, video=video, detector_kind=detector_kind,
                       calibration_file=calibration_file, progress=progress, rerun=rerun)


def summary_name(scenario_name: str, seeds: list[int]) -> str:
    """The sweep summary's file name, keyed by the run's seeds so that runs into one folder do not
    overwrite each other: ``<scenario>_seed<S>_summary.json`` for one seed,
    ``<scenario>_seeds<FIRST>-<LAST>_summary.json`` for consecutive seeds, else every seed joined
    by ``_`` (``<scenario>_seeds0_3_7_summary.json``)."""
    seeds = [int(s) for s in seeds]
    if len(seeds) == 1:
        return f"{scenario_name}_seed{seeds[0]}_summary.json"
    if seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{scenario_name}_seeds{seeds[0]}-{seeds[-1]}_summary.json"
    return f"{scenario_name}_seeds{'_'.join(map(str, seeds))}_summary.json"


def run_sweep(scenario: Scenario, seeds: list[int], out_dir, video: bool = True, detector_kind: str | None = None,
              calibration_file: str | None = None, workers: int = 1, on_episode=None,
              ray_address: str | None = None, rerun: bool = False, on_pick=None) -> dict:
    """Run every seed; ``on_episode(metrics)`` after each; returns the merged summary (also
    written to ``<out_dir>/`` :func:`summary_name`, and as the HTML report beside it,
    pipelines/report_html.py). ``rerun``: each episode also writes its Rerun recording;
    ``on_pick(done, total)``: an in-process episode's objects handled so far, of those it feeds.

    ``ray_address``: None runs here (``workers`` processes); otherwise one Ray task per seed, on
    "local" (a private instance, at most ``workers`` CPUs when ``workers`` > 1, else all cores),
    "auto", "HOST:PORT" or "ray://HOST:PORT". The episodes are merged in the order of ``seeds``
    whatever order they finish in.

    Under pipelines.interrupts.handling (``graspdemo run``) a SIGINT or SIGTERM stops the sweep:
    in-process, the running episode ends at its next controller step and is kept (its metrics
    carry ``interrupted``); worker processes and Ray tasks are stopped and only the episodes they
    had returned are kept. The summary of what was kept is written, with ``interrupted`` set to
    the signal's name, unless no episode was kept.
    """
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers: got {workers!r}; expected an integer >= 1")
    jobs = [(scenario, int(s), str(out_dir), video, detector_kind, calibration_file, rerun) for s in seeds]
    episodes: list[dict] = []
    try:
        if ray_address is not None:
            _run_on_ray(jobs, ray_address, workers, _collect(episodes, on_episode))
        elif workers == 1 or len(jobs) == 1:
            _run_here(jobs, _collect(episodes, on_episode), on_pick)
        else:
            _run_in_pool(jobs, workers, _collect(episodes, on_episode))
    except interrupts.Interrupted:
        pass  # the episodes returned so far are summarised below
    position = {int(s): i for i, s in reversed(list(enumerate(seeds)))}
    episodes.sort(key=lambda e: position[e["seed"]])
    summary = merge(episodes)
    if interrupts.requested():
        summary["interrupted"] = interrupts.requested()
        if not episodes:
            summary["outputs"] = []
            return summary
    path = Path(out_dir) / summary_name(scenario.name, seeds)
    report = path.with_name(report_name(path.name))
    summary["outputs"] = [*summary["outputs"], str(path), str(report)]
    with interrupts.deferred():
        write_json(path, {**summary, "per_episode": [{k: e[k] for k in ("seed", "objects", "placed_correct",
                                                                       "placed_correct_rate", "mean_cycle_s_sim",
                                                                       "wall_s", "success")} for e in episodes]})
        write_report(report, summary, episodes)
    return summary


def _collect(episodes: list[dict], on_episode):
    """A callback that keeps an episode's metrics, then calls ``on_episode``."""
    def keep(metrics: dict) -> None:
        episodes.append(metrics)
        if on_episode is not None:
            on_episode(metrics)
    return keep


def _run_here(jobs: list[tuple], keep, on_pick=None) -> None:
    """The episodes one after another in this process; stops after one that was interrupted."""
    for job in jobs:
        keep(_one(job, on_pick))
        if interrupts.requested():
            return


def _run_in_pool(jobs: list[tuple], workers: int, keep) -> None:
    """The episodes in ``workers`` spawned processes, kept in job order; an interrupt terminates the
    pool (leaving the workers' episode files as they were last written)."""
    with multiprocessing.get_context("spawn").Pool(min(workers, len(jobs)), initializer=interrupts.ignore_sigint) \
            as pool:
        for metrics in pool.imap(_one, jobs):
            keep(metrics)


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


def _run_on_ray(jobs: list[tuple], address: str, workers: int, keep) -> None:
    """One Ray task (1 CPU) per job; ``keep(metrics)`` as each returns, in the order they finish.
    A failed episode or an interrupt (seen within RAY_POLL_S, or once Ray has started) cancels the
    tasks not returned yet; a Ray instance started here is shut down in every case."""
    check_ray_address(address)
    import ray

    started = not ray.is_initialized()  # a caller's own Ray session is used as it is, and left open
    pending = []
    # Ray's own calls check for signals and cannot pass an exception raised by a handler on, so a
    # signal here only sets interrupts' flag, which the loop polls every RAY_POLL_S.
    with interrupts.deferred():
        try:
            if started and not interrupts.requested():
                _ray_init(ray, address, workers)
            if not interrupts.requested():
                pending = _submit(ray, jobs)
            while pending and not interrupts.requested():
                done, pending = ray.wait(pending, num_returns=1, timeout=RAY_POLL_S)
                if done:
                    keep(ray.get(done[0]))
        finally:
            for ref in pending:  # do not leave the rest running on a cluster
                ray.cancel(ref)
            if started:
                ray.shutdown()


def _submit(ray, jobs: list[tuple]) -> list:
    """One Ray task per job, with the same absolute paths on every node (one folder on a shared
    file system, else each node's own disk); returns their object refs."""
    jobs = [(scenario, seed, str(Path(out_dir).resolve()), video, detector_kind,
             calibration_file and str(Path(calibration_file).resolve()), rerun)
            for scenario, seed, out_dir, video, detector_kind, calibration_file, rerun in jobs]
    remote_one = ray.remote(num_cpus=1)(_one)
    return [remote_one.remote(job) for job in jobs]


def _ray_init(ray, address: str, workers: int) -> None:
    """Start a private instance ("local") or connect; ValueError naming --ray when that fails.

    ``ray.init`` replaces the SIGTERM handler with one that calls ``sys.exit(15)``: such an exit
    counts as a SIGTERM for pipelines.interrupts, whose handlers are set again afterwards."""
    quiet = {"logging_level": logging.ERROR, "log_to_driver": False}
    try:
        if address == "local":
            ray.init(address="local", num_cpus=workers if workers > 1 else None, include_dashboard=False, **quiet)
        else:
            ray.init(address=address, **quiet)
    except SystemExit as exc:
        if exc.code != signal.SIGTERM:
            raise
        interrupts.note("SIGTERM")
    except (ConnectionError, RuntimeError) as exc:
        hint = ""
        if address not in ("auto", "local") and "RAY_AUTH_MODE" not in os.environ:
            # Ray sends its token to an explicit address only when told to.
            hint = ("; a cluster with token authentication (Ray's default) also needs RAY_AUTH_MODE=token "
                    "and its token here (~/.ray/auth_token or RAY_AUTH_TOKEN)")
        raise ValueError(f"--ray: cannot connect to a Ray cluster at {address!r} ({exc}); "
                         f"{_RAY_EXPECTED}{hint}") from None
    finally:
        interrupts.reinstall()
