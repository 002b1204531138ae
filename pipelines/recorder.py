"""The episode's recorder: the metrics JSON (rewritten after every pick, so a partial run keeps
what it finished), the video (a frame every ``video.every_steps`` physics steps) and the summary
PNG at the end. It observes; it decides nothing.

Names carry the scenario and seed: ``<scenario>_seed<S>.json`` / ``.mp4`` / ``.png``.
"""

from __future__ import annotations

import time
from pathlib import Path

from pipelines.metrics import Attempt, PickRecord, episode_totals, pick_dict, process_rss_mb, windows, write_json


def output_paths(scenario, seed: int, out_dir: Path, video: bool) -> dict[str, str]:
    stem = Path(out_dir) / f"{scenario.name}_seed{seed}"
    paths = {"metrics": f"{stem}.json", "summary_png": f"{stem}.png"}
    if video:
        paths["video"] = f"{stem}.mp4"
    return paths


class EpisodeRecorder:
    """What happened in one episode. The controller reports its attempts (:meth:`attempt`) and
    sets ``phase`` and ``overlay`` (the detections shown in the video) as it goes; the task's
    scorer (``line``, bound with :meth:`bind`) says which object each attempt was about, and the
    recorder keeps one row per object (:class:`~pipelines.metrics.PickRecord`)."""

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
        self.wall_start = time.perf_counter()
        self.start_step = 0
        self.calibration_report: dict = {}
        self.bin_wait_s = 0.0  # the controller's waits for a bin to be ready
        self.rss_start_mb = float("nan")  # at the first attempt (the detector loaded and run)

    def open_video(self, classes: tuple[str, ...], time_step_s: float) -> None:
        from pipelines.video import EpisodeVideo

        v = self.scenario.video
        self.video = EpisodeVideo(Path(self.paths["video"]), v.width_px, v.height_px,
                                  1.0 / (v.every_steps * time_step_s), classes)

    def close_video(self) -> None:
        if self.video is not None:
            self.video.close()

    def caption(self, world) -> str:
        placed = sum(p.correct for p in self.picks)
        return (f"{self.scenario.name} seed {self.seed}  t={world.time_s:6.1f} s  placed {placed}/"
                f"{self.scenario.objects.count}  missed {sum(p.outcome != 'placed' for p in self.picks)}")

    def on_step(self, world) -> None:
        """After every physics step: a video frame every ``video.every_steps``."""
        if self.video is not None and world.steps % self.scenario.video.every_steps == 0:
            start = time.perf_counter()
            self.video.capture(world, self.phase, self.overlay, self.caption(world))
            self.video_wall_s += time.perf_counter() - start

    def bind(self, line) -> None:
        self.line = line
        self.belt_mode = line.mode

    def row(self, body: int) -> PickRecord:
        """The row of the object that is ``body`` now, created on first use."""
        key = self.line.serial(body)
        if key not in self.rows:
            self.rows[key] = self.line.record(len(self.picks), body)
            self.picks.append(self.rows[key])
        return self.rows[key]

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
                line.score_placement(rec, body)
            else:
                rec.outcome = {"empty": "grasp_failed", "lost": "dropped"}.get(att.result, att.result)
        self.write(line)
        if self.progress is not None:
            self.progress(att)

    def fell(self, body: int) -> None:
        """An object that fell to the floor outside the bins (off the belt, or dropped)."""
        rec = self.row(body)
        if rec.outcome not in ("dropped",):
            rec.outcome, rec.reason = ("dropped", rec.reason or "fell to the floor") if rec.attempts else \
                ("knocked_off", "fell off the belt")

    def missed(self, body: int, reason: str) -> None:
        """An object the line saw leave the reachable window (or left on the belt at the end)."""
        rec = self.row(body)
        if rec.attempts == 0:
            rec.outcome, rec.reason = "missed", reason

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
            "video_wall_s": self.video_wall_s,
            "renderer": world.renderer,
            "picks": [pick_dict(p) for p in self.picks],
            "attempts": [pick_dict(a) for a in self.attempts],
            "outputs": self.paths,
        }

    def write(self, world, final: bool = False) -> dict:
        data = self.snapshot(world, final)
        write_json(Path(self.paths["metrics"]), data)
        return data

    def write_summary_png(self, data: dict) -> None:
        from pipelines.episode_report import write_summary_png

        write_summary_png(Path(self.paths["summary_png"]), data)
