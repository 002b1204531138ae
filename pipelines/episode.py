"""One headless pick-and-place episode: calibrate, then the task, the controller and the recorder.

    metrics = run_episode(load_scenario("default"), seed=0, out_dir="out/episodes")

The roles, as dm_control separates them:

- the **task** (pipelines/belt_line.py): the belt line (feeder, belt, light barrier, bins) and
  the scorer, the only code that reads ground truth;
- the **controller** (pipelines/tracking_controller.py or pipelines/stop_and_go_controller.py, by
  ``belt.mode``; planning in pipelines/pick_planner.py and pipelines/belt_sync.py): the pick
  cycle, from the sensors of pipelines/cell_interface.py only;
- the **recorder** (pipelines/recorder.py): the metrics JSON after every pick, the video, the
  Rerun recording (``rerun=True``) and the summary PNG.

Calibration comes first (scenario ``[calibration]``): in the cell with the sphere tool, or from a
calibration file (pipelines/cell_setup.py). One seeded generator drives the episode.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from app.sim import pinhole
from app.sim.objects import SpawnSchedule, plan_spawns
from pipelines import interrupts
from pipelines.belt_line import BeltLine, StepsInterrupted
from pipelines.cell_interface import CellInterface, Encoder
from pipelines.cell_setup import extrinsic_errors, extrinsics, make_detector
from pipelines.faults import SpuriousDetections
from pipelines.metrics import write_json
from pipelines.recorder import EpisodeRecorder, output_paths
from pipelines.scenario import Scenario
from pipelines.stop_and_go_controller import StopAndGoController
from pipelines.tracking_controller import TrackingController

CONTROLLERS = {"tracking": TrackingController, "stop-and-go": StopAndGoController}
RELEASE_SETTLE_STEPS = 120  # after the last action, before the bins are read
# The encoder's noise seed (seed, ENCODER_STREAM); the faults' generator default_rng([seed, FAULT_STREAM]).
ENCODER_STREAM, FAULT_STREAM = 1, 2


def calibrate(scenario: Scenario, seed: int, calibration_file: str | None = None) -> tuple[np.ndarray, dict]:
    """(T_base_cam estimate (4, 4), report dict) per the scenario's [calibration] (or a file)."""
    start = time.perf_counter()
    c, cell = scenario.calibration, scenario.cell
    path = calibration_file or (c.file if c.mode == "file" else None)
    # The calibration's depth noise is [calibration] depth_noise_mm, not the camera's own.
    estimate = extrinsics(path, camera=replace(cell.camera, depth_noise_m_at_1m=0.0), seed=seed, poses=c.poses,
                          method=c.method, depth_noise_mm=c.depth_noise_mm, renderer=cell.camera.renderer, cell=cell)
    if estimate.source == "file":
        report = {"mode": "file", "file": str(path), "method": estimate.method}
    else:
        report = {"mode": "sim", "poses": estimate.poses, "method": c.method, "depth_noise_mm": c.depth_noise_mm}
    T_true = pinhole.look_at(cell.camera.eye_m, cell.camera.target_m, cell.camera.up)
    report.update(extrinsic_errors(estimate.T_base_cam, T_true))
    report["calibration_wall_s"] = time.perf_counter() - start
    return estimate.T_base_cam, report


class Episode:
    """Runs one scenario with one seed; see the module docstring. ``detector``: a callable frame
    detector, ``detect(frame) -> detections`` (default: the scenario's kind, pipelines.cell_setup);
    ``guard``: the world's ground truth raises when read outside the task (the firewall test);
    ``rerun``: also write the Rerun recording (pipelines/rerun_log.py)."""

    def __init__(self, scenario: Scenario, seed: int, out_dir, video: bool = True, detector=None,
                 detector_kind: str | None = None, calibration_file: str | None = None, progress=None,
                 guard: bool = False, rerun: bool = False):
        self.scenario = scenario
        self.guard = guard
        self.seed = int(seed)
        self.out_dir = Path(out_dir)
        self.paths = output_paths(scenario, self.seed, self.out_dir, video, rerun)
        self.video_on = video
        self.rerun_on = rerun
        self.detector = detector
        self.detector_kind = detector_kind or scenario.detector
        self.calibration_file = calibration_file
        self.progress = progress

    def run(self) -> dict:
        s = self.scenario
        log = EpisodeRecorder(s, self.seed, self.paths, self.detector_kind, self.progress)
        cell = s.cell
        rng = np.random.default_rng(self.seed)
        T_base_cam, log.calibration_report = calibrate(s, self.seed, self.calibration_file)
        schedule = SpawnSchedule(count=s.objects.count, spacing_m=s.objects.spacing_m, classes=s.objects.classes,
                                 lateral_jitter_m=s.objects.lateral_jitter_m, group_size=s.objects.group_size)
        events = plan_spawns(schedule, cell.classes, s.belt.speed_mps, cell.time_step_s, rng, models=cell.models,
                             belt=cell.belt)
        # From here a first signal only sets interrupts' flag; _loop ends the episode at its next step.
        with interrupts.deferred(), BeltLine(cell, rng, events, s.objects.spacing_m, s.belt.mode, log.on_step,
                                             guard=self.guard, feed=s.belt.feed) as line:
            log.bind(line)
            log.start_step = line.steps
            detector = self.detector if self.detector is not None else make_detector(self.detector_kind, line,
                                                                                   scoring=s.detector_scoring)
            if s.faults.spurious_detections_per_frame > 0:
                detector = SpuriousDetections(detector, s.faults.spurious_detections_per_frame,
                                              np.random.default_rng([self.seed, FAULT_STREAM]))
            detector = log.watch(detector, T_base_cam)  # the recorder sees every frame and its detections
            encoder = Encoder(line, s.belt.encoder_noise_m, (self.seed, ENCODER_STREAM))
            interface = CellInterface(line, detector, T_base_cam, encoder)
            controller = CONTROLLERS[s.belt.mode](s, interface, log)
            if self.video_on:
                log.open_video(cell.classes, cell.time_step_s)
            if self.rerun_on:
                log.open_rerun()
            try:
                data = self._loop(line, controller, log)
            finally:
                log.close_video()
                log.close_rerun()
        with interrupts.deferred():
            log.write_summary_png(data)
        return data

    def _loop(self, line: BeltLine, controller, log: EpisodeRecorder) -> dict:
        limit = line.steps + int(round(self.scenario.time_limit_s / line.config.time_step_s))
        log.phase = "belt running"
        line.start_belt()
        line.interruptible = True  # a stop request ends the pick in progress at the next physics step
        try:
            while line.steps < limit and not line.done and not interrupts.requested():
                controller.act()
                self._record_passed(line, log)
        except StepsInterrupted:
            pass
        line.interruptible = False
        stopped = interrupts.requested()  # SIGINT/SIGTERM under `graspdemo run`: keep what finished
        self._record_passed(line, log)
        line.step(RELEASE_SETTLE_STEPS)
        if not stopped:
            for body in line.on_belt():  # still on the belt at the time limit
                log.missed(body, "time limit")
        for serial in line.in_bins_unrecorded(log.rows):
            log.lifted_along(serial)
        line.score_bins(log.rows)
        if stopped:
            data = {**log.snapshot(line, final=True), "interrupted": stopped}
            write_json(Path(log.paths["metrics"]), data)
            return data
        return log.write(line, final=True)

    @staticmethod
    def _record_passed(line: BeltLine, log: EpisodeRecorder) -> None:
        for body in line.passed:
            log.missed(body, "passed the pick zone")
        for body in line.fell:
            log.fell(body)
        line.remove_passed()
        line.fell.clear()


def run_episode(scenario: Scenario, seed: int = 0, out_dir="out/episodes", video: bool = True, detector=None,
                detector_kind: str | None = None, calibration_file: str | None = None, progress=None,
                rerun: bool = False) -> dict:
    """Run one episode and write its outputs; returns the metrics dict (also in the JSON file)."""
    return Episode(scenario, seed, out_dir, video, detector, detector_kind, calibration_file, progress,
                   rerun=rerun).run()
