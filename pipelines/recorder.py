"""The episode's recorder: the metrics JSON (rewritten after every pick, so a partial run keeps
what it finished), the video (a frame every ``video.every_steps`` physics steps) and the summary
PNG at the end. It observes; it decides nothing.

Names carry the scenario and seed: ``<scenario>_seed<S>.json`` / ``.mp4`` / ``.png``.
"""

from __future__ import annotations

import time
from pathlib import Path

from pipelines.metrics import PickRecord, episode_totals, pick_dict, write_json


def output_paths(scenario, seed: int, out_dir: Path, video: bool) -> dict[str, str]:
    stem = Path(out_dir) / f"{scenario.name}_seed{seed}"
    paths = {"metrics": f"{stem}.json", "summary_png": f"{stem}.png"}
    if video:
        paths["video"] = f"{stem}.mp4"
    return paths


class EpisodeRecorder:
    """What happened in one episode. The controller appends pick rows (:meth:`add`) and sets
    ``phase`` and ``overlay`` (the detections shown in the video) as it goes."""

    def __init__(self, scenario, seed: int, paths: dict[str, str], detector_kind: str, progress=None):
        self.scenario = scenario
        self.seed = seed
        self.paths = paths
        self.detector_kind = detector_kind
        self.progress = progress
        self.phase = "start"
        self.overlay: list = []
        self.picks: list[PickRecord] = []
        self.video = None
        self.video_wall_s = 0.0
        self.wall_start = time.perf_counter()
        self.start_step = 0
        self.calibration_report: dict = {}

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

    def add(self, world, rec: PickRecord, announce: bool = False) -> None:
        """Append a pick row and rewrite the metrics file; ``announce``: also report it to ``progress``."""
        self.picks.append(rec)
        self.write(world)
        if announce and self.progress is not None:
            self.progress(rec)

    def snapshot(self, world, final: bool = False) -> dict:
        wall = time.perf_counter() - self.wall_start
        sim_s = (world.steps - self.start_step) * world.config.time_step_s
        totals = episode_totals(self.picks, self.scenario.objects.count, sim_s, wall)
        s = self.scenario.success
        met = (totals["placed_correct_rate"] >= s.min_placed_correct_rate
               and not (totals["mean_cycle_s_sim"] > s.max_mean_cycle_s_sim)
               and totals["missed"] <= s.max_missed)
        return {
            "scenario": self.scenario.name, "seed": self.seed, "detector": self.detector_kind, "finished": final,
            **totals,
            "success": {"met": bool(met), "min_placed_correct_rate": s.min_placed_correct_rate,
                        "max_mean_cycle_s_sim": s.max_mean_cycle_s_sim, "max_missed": s.max_missed},
            "calibration": self.calibration_report,
            "render_fps": world.camera.fps,
            "video_frames": self.video.frames if self.video is not None else 0,
            "video_wall_s": self.video_wall_s,
            "renderer": world.renderer,
            "picks": [pick_dict(p) for p in self.picks],
            "outputs": self.paths,
        }

    def write(self, world, final: bool = False) -> dict:
        data = self.snapshot(world, final)
        write_json(Path(self.paths["metrics"]), data)
        return data

    def write_summary_png(self, data: dict) -> None:
        from pipelines.episode_report import write_summary_png

        write_summary_png(Path(self.paths["summary_png"]), data)
