"""The episode runner: determinism (same scenario and seed twice), outputs (video that browsers
play, metrics fields), the CLI's --json summary and a parallel sweep."""

import json
import subprocess

import numpy as np
import pytest

from graspdemo.cli import main
from pipelines.episode import run_episode
from pipelines.metrics import without_wall_clock
from pipelines.scenario import load_scenario


@pytest.fixture(scope="module")
def short():
    return load_scenario("default").replace(objects={"count": 2}, detector="oracle")


def test_same_seed_twice_gives_identical_metrics(short, tmp_path):
    a = run_episode(short, seed=3, out_dir=tmp_path / "a", video=False)
    b = run_episode(short, seed=3, out_dir=tmp_path / "b", video=False)
    assert without_wall_clock(a) == without_wall_clock(b)
    assert a["picks"] and a["picks"][0]["grasp_T_base_tcp"] is not None


def test_episode_writes_metrics_video_and_summary(short, tmp_path):
    from imageio_ffmpeg import get_ffmpeg_exe

    scenario = short.replace(objects={"count": 1}, video={"fps": 5.0, "width_px": 640, "height_px": 352})
    m = run_episode(scenario, seed=0, out_dir=tmp_path, video=True)
    for key in ("placed_correct_rate", "picks_per_hour_sim", "wall_s", "real_time_factor", "render_fps"):
        assert key in m
    pick = m["picks"][0]
    for key in ("class_name", "score", "grasp_T_base_tcp", "ik_iterations", "ik_position_error_m", "outcome",
                "cycle_s_sim", "cycle_s_wall"):
        assert key in pick
    video = tmp_path / "default_seed0.mp4"
    assert video.stat().st_size > 1000 and m["video_frames"] > 5
    probe = subprocess.run([get_ffmpeg_exe(), "-i", str(video)], capture_output=True, text=True)
    assert "h264" in probe.stderr and "yuv420p" in probe.stderr


def test_cli_json_summary_and_workers(tmp_path, capsys):
    rc = main(["run", "--scenario", "default", "--objects", "1", "--episodes", "2", "--seed", "5", "--workers", "2",
               "--no-video", "--out", str(tmp_path), "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert rc == (0 if summary["success"] else 1)  # the exit status follows the success criterion
    for key in ("episodes", "objects", "placed_correct_rate", "mean_cycle_s_sim", "wall_s_per_pick", "outputs"):
        assert key in summary
    assert summary["episodes"] == 2 and summary["objects"] == 2 and summary["seeds"] == [5, 6]
    assert all((tmp_path / f"default_seed{s}.json").is_file() for s in (5, 6))
    assert np.isfinite(summary["wall_s_per_pick"])


def test_cli_rejects_a_bad_scenario(capsys):
    assert main(["run", "--scenario", "nope", "--no-video"]) == 2
    assert "unknown name 'nope'" in capsys.readouterr().err
