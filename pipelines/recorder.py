"""The episode's recorder: the metrics JSON (rewritten after a pick, at most every REWRITE_EVERY_S, so a
partial run keeps what it finished), the video (``video.fps`` frames per simulated second, pipelines/video.py), the
Rerun recording (pipelines/rerun_log.py) and the summary PNG at the end. It observes; it decides
nothing.

It sees what the controller sees through :meth:`EpisodeRecorder.watch` (each camera frame and its
detections, with the calibrated extrinsics), the world after every physics step, the controller's
attempts and the scorer's outcomes. Ground truth it reads (the camera's true pose, the arm's
joints) goes into the recordings only.

Names carry the scenario and seed: ``<scenario>_seed<S>.json`` / ``.mp4`` / ``.rrd`` / ``.png``.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from pipelines.camera_view import CameraView, WatchedDetector
from pipelines.health_plot import WINDOWS_FOR_A_PLOT
from pipelines.metrics import (
    FAILURES,
    WINDOW_S,
    Attempt,
    PickRecord,
    episode_totals,
    pick_dict,
    process_rss_mb,
    windows,
    write_json,
)

PANEL_ROWS = 24  # the video's panel lists the outcomes of the latest this many objects
# The metrics file is rewritten after an attempt at most this often [s wall] (and at the end, or
# when the run is stopped): an hour's records rewritten after every pick cost O(picks^2).
REWRITE_EVERY_S = 5.0


def output_paths(scenario, seed: int, out_dir: Path, video: bool, rerun: bool = False) -> dict[str, str]:
    stem = Path(out_dir) / f"{scenario.name}_seed{seed}"
    paths = {"metrics": f"{stem}.json", "summary_png": f"{stem}.png"}
    if video:
        paths["video"] = f"{stem}.mp4"
    if rerun:
        paths["rerun"] = f"{stem}.rrd"
    if scenario.time_limit_s >= WINDOWS_FOR_A_PLOT * WINDOW_S:  # long enough for a health plot
        paths["health_png"] = f"{stem}_health.png"
    return paths


class EpisodeRecorder:
    """What happened in one episode. The controller reports its attempts (:meth:`attempt`) and
    sets ``phase`` and ``overlay`` (the detections it acts on) as it goes; the task's scorer
    (``line``, bound with :meth:`bind`) says which object each attempt was about, and the recorder
    keeps one row per object (:class:`~pipelines.metrics.PickRecord`).

    ``progress(done, total)``, when given, is called whenever an object's row is added or an
    attempt ends: rows so far and the objects to feed."""

    def __init__(self, scenario, seed: int, paths: dict[str, str], detector_kind: str, progress=None):
        self.scenario = scenario
        self.seed = seed
        self.paths = paths
        self.detector_kind = detector_kind
        self.progress = progress
        self.phase = "start"
        self.overlay: list = []
        self.picks: list[PickRecord] = []
        self.attempts: list[Attempt] = []
        self.rows: dict[int, PickRecord] = {}  # the object's spawn serial -> its row in picks
        self.line = None
        self.belt_mode = ""
        self.video = None
        self.video_wall_s = 0.0
        self.rerun = None
        self.rerun_wall_s = 0.0
        self.detector_frames = 0  # camera frames the controller had detected
        self.arm_freed = 0  # times the controller found its arm held off its command and freed it
        self.carry_frames = 0  # frames the tracking cycle took during a carry (pipelines/arm_view.py)
        self.camera_view: CameraView | None = None  # the last frame the controller got
        self.T_base_cam = None  # the calibration perception uses
        self._tick = 0  # recording frames so far (video and Rerun share the clock)
        self._next_tick_step = 0
        self._changes = 0  # outcomes changed: the video's caption and panel are recomputed
        self._state_key = -1
        self._state = None
        self.wall_start = time.perf_counter()
        self.start_step = 0
        self.calibration_report: dict = {}
        self.bin_wait_s = 0.0  # the controller's waits for a bin to be ready
        self.rss_start_mb = float("nan")  # at the first attempt (the detector loaded and run)
        self._last_attempt: dict[int, Attempt] = {}  # object serial -> its latest attempt
        self._written_at = -math.inf  # when the metrics file was last rewritten (wall clock)

    def watch(self, detector, T_base_cam) -> WatchedDetector:
        """``detector`` as the controller will use it, its frames seen by the recorder;
        T_base_cam (4, 4): the calibration the controller perceives with."""
        self.T_base_cam = np.asarray(T_base_cam, dtype=float)
        return WatchedDetector(detector, self)

    def observed(self, frame, detections: list) -> None:
        """A camera frame the controller got, and its detections."""
        line = self.line
        self.detector_frames += 1
        self.camera_view = CameraView(self.sim_s(line), frame.rgb, frame.depth_m, frame.K, frame.T_base_cam,
                                      self.T_base_cam, line.camera.config.far_m, detections)
        if self.rerun is not None:
            start = time.perf_counter()
            self.rerun.camera_frame(self.camera_view)
            self.rerun_wall_s += time.perf_counter() - start

    def sim_s(self, world) -> float:
        """Simulated time since the episode's start [s]."""
        return (world.steps - self.start_step) * world.config.time_step_s

    def open_video(self, classes: tuple[str, ...], time_step_s: float) -> None:
        from pipelines.video import EpisodeVideo, VideoLayout

        v, c = self.scenario.video, self.line.camera.config
        layout = VideoLayout.for_frame(v.width_px, v.height_px, c.width_px / c.height_px)
        self.video = EpisodeVideo(Path(self.paths["video"]), layout, v.fps, classes, self.line)

    def close_video(self) -> None:
        if self.video is not None:
            self.video.close()

    def open_rerun(self) -> None:
        from pipelines.rerun_log import RerunLog

        self.rerun = RerunLog(Path(self.paths["rerun"]), self.scenario, self.seed, self.line, self.T_base_cam)

    def close_rerun(self) -> None:
        if self.rerun is not None:
            placed = sum(p.correct for p in self.picks)
            self.rerun.close(self.sim_s(self.line), f"episode over: {placed} of {self.scenario.objects.count} "
                                                    "placed in the right bin")
            self.rerun = None

    def frame_state(self, world):
        """The video's caption and panel now (outcomes and bin counts recomputed when they changed)."""
        from pipelines.video import FrameState

        if self._state_key != self._changes:
            counts: dict[str, int] = {}
            for p in self.picks:
                if p.outcome == "placed":
                    counts[p.placed_bin] = counts.get(p.placed_bin, 0) + 1
            outcomes = [(f"object {p.index + 1} ({p.true_class})",
                         "wrong bin" if p.outcome == "placed" and not p.correct else p.outcome.replace("_", " "))
                        for p in self.picks[-PANEL_ROWS:]]
            self._state = FrameState(self.scenario.name, self.seed, "", 0.0, sum(p.correct for p in self.picks),
                                     sum(p.outcome != "placed" for p in self.picks),
                                     self.scenario.objects.count, outcomes, counts)
            self._state_key = self._changes
        self._state.phase, self._state.time_s = self.phase, self.sim_s(world)
        return self._state

    def on_step(self, world) -> None:
        """After every physics step: at ``video.fps`` frames per simulated second, a video frame
        and the arm's state into the Rerun recording."""
        if world.steps < self._next_tick_step or (self.video is None and self.rerun is None):
            return
        if self.video is not None:
            start = time.perf_counter()
            self.video.capture(world, self.frame_state(world), self.camera_view)
            self.video_wall_s += time.perf_counter() - start
        if self.rerun is not None:
            start = time.perf_counter()
            self.rerun.arm_state(self.sim_s(world), world)
            self.rerun_wall_s += time.perf_counter() - start
        self._tick += 1
        # The first physics step at or after frame k's time: k / fps simulated seconds in.
        steps = self._tick / (self.scenario.video.fps * world.config.time_step_s)
        self._next_tick_step = self.start_step + math.ceil(steps - 1e-9)

    def bind(self, line) -> None:
        self.line = line
        self.belt_mode = line.mode

    def row(self, body: int) -> PickRecord:
        """The row of the object that is ``body`` now, created on first use."""
        return self.row_of_serial(self.line.serial(body), body)

    def row_of_serial(self, serial: int, body: int | None = None) -> PickRecord:
        """The row of the object of spawn ``serial``, created on first use."""
        if serial not in self.rows:
            self.rows[serial] = self.line.record(len(self.picks), body, serial=serial)
            self.picks.append(self.rows[serial])
        return self.rows[serial]

    def attempt(self, att: Attempt) -> None:
        """An attempt the controller finished: annotated by the scorer, folded into its object's
        row, the metrics file rewritten."""
        line = self.line
        # The object between the fingers when they closed, else the one they closed nearest to; the
        # one between them at the release only when the close found none (it was picked up late).
        body = line.grasped if att.closed and line.grasped is not None else (
            line.aimed if att.closed else None)
        if body is None and att.result in ("released", "lost"):
            body = line.released
        att.body = -1 if body is None else int(body)
        att.true_class = "" if body is None else line.true_class(body)
        if body is not None:
            self._last_attempt[line.serial(body)] = att
            if att.result != "released":
                att.failure = FAILURES.get(att.result, att.result)
        aim_error_m = line.aim_error_m
        line.grasped = line.aimed = line.released = None
        line.aim_error_m = float("nan")
        self.attempts.append(att)
        if body is not None:
            rec = self.row(body)
            rec.attempts += 1
            rec.class_name, rec.score, rec.reason = att.class_name, att.score, att.reason
            rec.grasp_T_base_tcp, rec.grasp_width_m = att.grasp_T_base_tcp, att.grasp_width_m
            rec.ik_iterations += att.ik_iterations
            rec.ik_position_error_m, rec.ik_angle_error_rad = att.ik_position_error_m, att.ik_angle_error_rad
            if rec.attempts == 1:
                rec.start_s_sim = att.start_s_sim
                rec.cycle_s_sim = rec.cycle_s_wall = 0.0
            rec.cycle_s_sim += att.cycle_s_sim
            rec.cycle_s_wall += att.cycle_s_wall
            for k, v in att.phases_s_sim.items():
                rec.phases_s_sim[k] = rec.phases_s_sim.get(k, 0.0) + v
            rec.grasp_error_m = aim_error_m if att.closed else float("nan")
            rec.rss_mb = process_rss_mb()
            if not self.attempts[:-1]:
                self.rss_start_mb = rec.rss_mb
            if att.result == "released":
                rec.released_s_sim = att.released_s_sim
                line.score_placement(rec, body, falling=True)
            else:
                rec.outcome = {"empty": "grasp_failed", "lost": "dropped"}.get(att.result, att.result)
        if time.perf_counter() - self._written_at >= REWRITE_EVERY_S:
            self.write(line)
        if self.rerun is not None:
            self.rerun.attempt(self.sim_s(line), att, self.rows.get(line.serial(body)) if body is not None else None)
        self._report_progress()

    def _report_progress(self) -> None:
        self._changes += 1
        if self.progress is not None:
            self.progress(len(self.picks), self.scenario.objects.count)

    def fell(self, body: int) -> None:
        """An object that fell to the floor outside the bins (off the belt, or dropped)."""
        rec = self.row(body)
        last = self._last_attempt.get(self.line.serial(body))
        if last is not None and last.failure == "empty":
            last.failure = "collided"  # the fingers closed beside it and it went off the belt
        if rec.outcome not in ("dropped",):
            rec.outcome, rec.reason = ("dropped", rec.reason or "fell to the floor") if rec.attempts else \
                ("knocked_off", "fell off the belt")
            if self.rerun is not None:
                self.rerun.outcome(self.sim_s(self.line), rec)
        self._report_progress()

    def lifted_along(self, serial: int) -> None:
        """The object of spawn ``serial``, found in a bin with no attempt of its own (lifted with
        another object in one grasp, or knocked in): placed, in whichever bin the scorer finds it
        (or carried it away in by a bin change)."""
        rec = self.row_of_serial(serial)
        rec.outcome, rec.reason = "placed", "in a bin without an attempt of its own"
        self._report_progress()

    def missed(self, body: int, reason: str) -> None:
        """An object the line saw leave the reachable window (or left on the belt at the end)."""
        rec = self.row(body)
        if rec.attempts == 0:
            rec.outcome, rec.reason = "missed", reason
            if self.rerun is not None:
                self.rerun.outcome(self.sim_s(self.line), rec)
        self._report_progress()

    def snapshot(self, world, final: bool = False) -> dict:
        wall = time.perf_counter() - self.wall_start
        sim_s = (world.steps - self.start_step) * world.config.time_step_s
        line = self.line
        entered = min(line.entered_view_s.values()) if line is not None and line.entered_view_s else None
        totals = episode_totals(self.picks, self.scenario.objects.count, sim_s, wall, self.attempts, entered)
        s = self.scenario.success
        met = (totals["placed_correct_rate"] >= s.min_placed_correct_rate
               and not (totals["mean_cycle_s_sim"] > s.max_mean_cycle_s_sim)
               and totals["missed"] <= s.max_missed)
        return {
            "scenario": self.scenario.name, "seed": self.seed, "detector": self.detector_kind, "finished": final,
            "belt_mode": self.belt_mode,
            "belt_stops": line.belt_stops if line is not None else 0,
            "arm_freed": self.arm_freed,
            "carry_frames": self.carry_frames,
            "feed": line.feed if line is not None else "",
            "feed_late_s_max": max(line.feed_late_s.values(), default=0.0) if line is not None else 0.0,
            **totals,
            "bin_changes": len(line.bin_changes) if line is not None else 0,
            "bin_wait_s": self.bin_wait_s,
            "bin_change_log": list(line.bin_changes) if line is not None else [],
            "windows": windows(self.picks),
            "rss_start_mb": self.rss_start_mb, "rss_end_mb": process_rss_mb(),
            "success": {"met": bool(met), "min_placed_correct_rate": s.min_placed_correct_rate,
                        "max_mean_cycle_s_sim": s.max_mean_cycle_s_sim, "max_missed": s.max_missed},
            "calibration": self.calibration_report,
            "render_fps": world.camera.fps,
            "video_frames": self.video.frames if self.video is not None else 0,
            "detector_frames": self.detector_frames,
            "video_wall_s": self.video_wall_s,
            "rerun_wall_s": self.rerun_wall_s,
            "renderer": world.renderer,
            "picks": [pick_dict(p) for p in self.picks],
            "attempts": [pick_dict(a) for a in self.attempts],
            "outputs": self.paths,
        }

    def write(self, world, final: bool = False) -> dict:
        data = self.snapshot(world, final)
        write_json(Path(self.paths["metrics"]), data)
        self._written_at = time.perf_counter()
        return data

    def write_summary_png(self, data: dict) -> None:
        from pipelines.episode_report import write_summary_png

        write_summary_png(Path(self.paths["summary_png"]), data)
        if "health_png" in self.paths:
            from pipelines.health_plot import write_health_png

            write_health_png(Path(self.paths["health_png"]), data)
