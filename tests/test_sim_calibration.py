"""The paper's calibration in the simulated cell, against the documented accuracy limits (TARGETS)."""

import json

import numpy as np
import pytest

from app.calibration import read_calibration
from app.paper import PAPER_REPORTED_METRIC
from graspdemo.cli import main
from pipelines.sim_calibration import TARGETS, SimCalibrationConfig, calibrate_in_sim

EXACT_CENTRES_MM = 1e-3  # with the simulator's own sphere centres only FK round-off is left


@pytest.mark.parametrize(("poses", "noise_mm"), sorted(TARGETS))
def test_calibration_meets_the_targets(poses, noise_mm):
    max_mm, max_deg = TARGETS[(poses, noise_mm)]
    report, frames, pairs, _ = calibrate_in_sim(SimCalibrationConfig(poses=poses, depth_noise_mm=noise_mm))
    assert report["poses_used"] == poses and len(pairs) == poses
    assert report["translation_error_mm"] <= max_mm
    assert report["rotation_error_deg"] <= max_deg
    exact = report["exact_centres"]
    assert exact["translation_error_mm"] < EXACT_CENTRES_MM
    assert exact["paper_metric"] < PAPER_REPORTED_METRIC
    # The chosen sphere centres span a volume (the estimator needs non-coplanar points).
    centred = pairs.points_base - pairs.points_base.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    assert sv[-1] > 0.1 * sv[0]
    for row in report["per_pose"]:
        assert row["settled"] and row["visible_fraction"] > 0.6 and row["fk_error_mm"] < 1e-3


def test_calibrate_sim_cli_json_and_files(tmp_path, capsys):
    out, png = tmp_path / "cal.json", tmp_path / "frames.png"
    argv = ["calibrate", "--sim", "--poses", "5", "--method", "umeyama", "--out", str(out), "--png", str(png),
            "--json"]
    assert main(argv) == 0
    data = json.loads(capsys.readouterr().out)
    for key in ("T_cam_base", "T_cam_base_true", "translation_error_mm", "rotation_error_deg", "paper_metric",
                "poses", "renderer", "fps", "exact_centres"):
        assert key in data
    assert data["poses"] == 5 and data["method"] == "umeyama"
    assert np.array(data["T_cam_base"]).shape == (4, 4)
    assert data["translation_error_mm"] < TARGETS[(4, 0.0)][0]
    record = read_calibration(out)
    assert record.method == "umeyama" and len(record.points) == 5
    assert np.allclose(record.T_cam_base, data["T_cam_base"])
    assert png.stat().st_size > 10_000


def test_calibrate_sim_rejects_too_few_poses(tmp_path, capsys):
    assert main(["calibrate", "--sim", "--poses", "3", "--out", str(tmp_path / "c.json")]) == 2
    assert "expected an integer >= 4" in capsys.readouterr().err
