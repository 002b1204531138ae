"""graspdemo eval-grasp: the horizontal grasp-point error of the perception pipeline, with the oracle."""

import json

import numpy as np

from graspdemo.cli import main
from pipelines.eval_grasp import EvalGraspConfig, evaluate_grasps, match_by_iou

OBJECTS = 20
HARNESS_MEDIAN_MM = 2.0  # exact masks: what the measurement itself adds


def test_match_by_iou_pairs_best_overlaps():
    a = np.zeros((10, 10), bool)
    a[:4, :4] = True
    b = np.zeros((10, 10), bool)
    b[6:, 6:] = True
    shifted = np.roll(a, 1, axis=1)  # IoU 12/20
    assert match_by_iou([a, b], [b, shifted]) == [(0, 1, 0.6), (1, 0, 1.0)]
    assert match_by_iou([a], [np.roll(a, 3, axis=1)]) == []  # IoU 4/28
    assert match_by_iou([], [a]) == [] and match_by_iou([a], []) == []


def test_oracle_measurement_is_exact_and_within_the_limit():
    r = evaluate_grasps(EvalGraspConfig(objects=OBJECTS, detector="oracle", seed=1))
    assert r["objects"] == r["objects_spawned"] == OBJECTS
    assert r["misses"] == r["false_positives"] == r["class_errors"] == 0
    assert r["median_horizontal_error_mm"] <= HARNESS_MEDIAN_MM
    assert set(r["per_class"]) == {"box", "cylinder", "sphere"}
    assert r["calibration"]["source"].startswith("sim") and r["calibration"]["translation_error_mm"] < 0.5


def test_cli_json_with_a_calibration_file(tmp_path, capsys):
    calibration = tmp_path / "calibration.json"
    assert main(["calibrate", "--sim", "--out", str(calibration), "--png", str(tmp_path / "c.png"), "--json"]) == 0
    capsys.readouterr()
    assert main(["eval-grasp", "--detector", "oracle", "--objects", "6", "--calibration", str(calibration),
                 "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    for key in ("median_horizontal_error_mm", "p95_horizontal_error_mm", "objects", "misses", "false_positives",
                "per_class"):
        assert key in r
    assert r["objects"] == 6 and r["calibration"]["source"] == str(calibration)


def test_missing_weights_name_the_file(tmp_path, capsys):
    missing = tmp_path / "none.safetensors"
    assert main(["eval-grasp", "--weights", str(missing), "--objects", "1"]) == 2
    err = capsys.readouterr().err
    assert str(missing) in err and "graspdemo train" in err
    assert main(["eval-grasp", "--objects", "0", "--detector", "oracle"]) == 2
