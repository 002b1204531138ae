"""`graspdemo calibrate` and `graspdemo calib-bench`, run in-process through graspdemo.cli.main."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.calibration import METHODS, read_calibration, rotation_error_deg, translation_error_mm
from app.paths import EXAMPLES
from graspdemo.cli import main

EXAMPLE_JSON = EXAMPLES / "calib_points.json"
EXAMPLE_CSV = EXAMPLES / "calib_points.csv"
EXAMPLE_DLT = EXAMPLES / "calib_points_dlt.json"
# The examples carry 0.5 mm (points) / 0.3 px (pixels) noise over 10 pairs.
EXAMPLE_TRANSLATION_MM = 3.0
EXAMPLE_ROTATION_DEG = 0.2
DLT_TRANSLATION_MM = 60.0  # the DLT also estimates K: its depth is far less certain
DLT_ROTATION_DEG = 1.0


def true_transform(path):
    return np.array(json.loads(path.read_text())["T_cam_base_true"])


@pytest.mark.parametrize("method", [m for m in METHODS if m != "dlt"])
@pytest.mark.parametrize("points", [EXAMPLE_JSON, EXAMPLE_CSV])
def test_calibrate_writes_a_file_close_to_the_truth(tmp_path, capsys, method, points):
    out = tmp_path / "cal.json"
    assert main(["calibrate", "--points", str(points), "--method", method, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "T_cam_base" in text and "T_base_cam" in text and "rms" in text
    record = read_calibration(out)
    assert record.method == method
    T_true = true_transform(EXAMPLE_JSON)
    assert translation_error_mm(record.T_cam_base, T_true) < EXAMPLE_TRANSLATION_MM
    assert rotation_error_deg(record.T_cam_base, T_true) < EXAMPLE_ROTATION_DEG


def test_calibrate_json_output(tmp_path, capsys):
    out = tmp_path / "cal.json"
    assert main(["calibrate", "--points", str(EXAMPLE_JSON), "--json", "--out", str(out)]) == 0
    data = json.loads(capsys.readouterr().out)
    for key in ("method", "T_cam_base", "T_base_cam", "residuals_mm"):
        assert key in data
    T = np.array(data["T_cam_base"])
    assert T.shape == (4, 4)
    np.testing.assert_allclose(np.array(data["T_base_cam"]) @ T, np.eye(4), atol=1e-12)
    assert len(data["residuals_mm"]) == data["n_points"] == 10
    np.testing.assert_array_equal(read_calibration(out).T_cam_base, T)


def test_calibrate_dlt(tmp_path, capsys):
    out = tmp_path / "cal.json"
    argv = ["calibrate", "--points", str(EXAMPLE_DLT), "--method", "dlt", "--out", str(out), "--json"]
    assert main(argv) == 0
    data = json.loads(capsys.readouterr().out)
    assert np.array(data["dlt"]["K"]).shape == (3, 3)
    assert data["dlt"]["rms_reprojection_px"] < 1.0
    T_true = true_transform(EXAMPLE_DLT)
    assert translation_error_mm(np.array(data["T_cam_base"]), T_true) < DLT_TRANSLATION_MM
    assert rotation_error_deg(np.array(data["T_cam_base"]), T_true) < DLT_ROTATION_DEG


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["calibrate", "--points", str(EXAMPLE_JSON), "--method", "svd"], "valid methods: regression"),
        (["calibrate"], "--points FILE is required"),
        (["calibrate", "--sim", "--poses", "3"], "expected an integer >= 4"),
        (["calibrate", "--points", str(EXAMPLE_DLT), "--method", "umeyama"], "needs camera-frame points"),
        (["calibrate", "--points", str(EXAMPLE_JSON), "--method", "dlt"], "dlt: needs pixel"),
    ],
)
def test_calibrate_bad_input_exits_2_with_one_line(tmp_path, capsys, argv, message):
    assert main([*argv, "--out", str(tmp_path / "cal.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "cal.json").exists()


def test_calib_bench_tiny_run(tmp_path, capsys):
    out_dir = tmp_path / "bench"
    argv = [*"calib-bench --trials 3 --sizes 6 20 --noise 0 1 --out-dir".split(), str(out_dir)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "Targets" in text and "umeyama-ransac" in text
    for ext in ("json", "md", "png"):
        assert (out_dir / f"calib_bench.{ext}").stat().st_size > 0
    result = json.loads((out_dir / "calib_bench.json").read_text())
    assert result["meta"]["cpu_count"] >= 1 and result["meta"]["date_utc"]
    assert {c["case"] for c in result["cells"]} == {"clean", "outliers"}
    clean = [c for c in result["cells"] if c["case"] == "clean" and c["sigma_mm"] == 0.0]
    for cell in clean:
        for method, stats in cell["methods"].items():
            if stats["trials"]:
                assert stats["paper_metric"]["max"] < 1e-9, method
    assert result["targets"]["noise_free_metric"]["met"]
