"""Pair files (JSON/CSV) and the calibration file: round trips and errors that name the culprit."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.calibration import estimate, read_calibration, read_pairs, write_calibration
from app.calibration.calibration_file import REQUIRED_KEYS
from app.paths import EXAMPLES

EXAMPLE_JSON = EXAMPLES / "calib_points.json"
EXAMPLE_CSV = EXAMPLES / "calib_points.csv"
EXAMPLE_DLT = EXAMPLES / "calib_points_dlt.json"
HEADER = "robot_x,robot_y,robot_z,camera_x,camera_y,camera_z\n"


def write_json(tmp_path, data, name="pairs.json"):
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def write_text(tmp_path, text, name="pairs.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_example_files_agree():
    from_json, from_csv = read_pairs(EXAMPLE_JSON), read_pairs(EXAMPLE_CSV)
    assert len(from_json) == len(from_csv) >= 6
    np.testing.assert_array_equal(from_json.points_base, from_csv.points_base)
    np.testing.assert_array_equal(from_json.points_cam, from_csv.points_cam)
    assert from_json.pixels is None
    dlt = read_pairs(EXAMPLE_DLT)
    assert dlt.points_cam is None and dlt.pixels.shape == (len(dlt), 2)
    np.testing.assert_array_equal(dlt.points_base, from_json.points_base)


def test_csv_with_pixels_and_label(tmp_path):
    path = write_text(tmp_path, "label,robot_x,robot_y,robot_z,u,v\na,0,0,1,320,240\n\nb,1,0,1,400,240\n")
    pairs = read_pairs(path)
    assert pairs.points_cam is None
    np.testing.assert_array_equal(pairs.pixels, [[320, 240], [400, 240]])


@pytest.mark.parametrize(
    ("pairs", "message"),
    [
        ([{"camera": [0, 0, 1]}], r"pairs\[0\]: missing 'robot'"),
        ([{"robot": [0, 0], "camera": [0, 0, 1]}], r"pairs\[0\]\.robot: expected a list of 3 numbers"),
        ([{"robot": [0, "x", 0], "camera": [0, 0, 1]}], r"robot\[1\]: expected a number, got 'x'"),
        ([{"robot": [0, 0, 0], "camera": [0, 0, float("nan")]}], r"pairs\[0\]\.camera\[2\]: non-finite"),
        ([{"robot": [0, 0, 0], "cam": [0, 0, 1]}], r"unknown key\(s\) 'cam'; valid keys: robot, camera, pixel"),
        ([{"robot": [0, 0, 0], "camera": [0, 0, 1]}, {"robot": [1, 0, 0]}], r"pair 1 has no 'camera'"),
        ([{"robot": [0, 0, 0]}], r"need 'camera' \[x, y, z\] and/or 'pixel'"),
        ([], "no point pairs"),
    ],
)
def test_json_errors_name_the_entry(tmp_path, pairs, message):
    with pytest.raises(ValueError, match=message):
        read_pairs(write_json(tmp_path, {"pairs": pairs}))


def test_json_structure_errors(tmp_path):
    with pytest.raises(ValueError, match="expected an object with a 'pairs' list"):
        read_pairs(write_json(tmp_path, [1, 2]))
    with pytest.raises(ValueError, match="not valid JSON"):
        read_pairs(write_text(tmp_path, "{pairs:", name="bad.json"))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (HEADER + "0,0,0,1,abc,2\n", r"line 2, column camera_y: 'abc'"),
        (HEADER + "0,0,0,1,2\n", "line 2 has 5 fields, the header has 6"),
        ("robot_x,robot_y,robot_z,camera_x,camera_y\n0,0,0,1,2\n", "lacks camera_z"),
        ("robot_x,robot_y,robot_z,camera_x,camera_y,camera_z,w\n", r"unknown column\(s\) 'w'"),
        (HEADER + "0,0,0,1,inf,2\n", "column camera_y: non-finite"),
        ("", "empty file"),
    ],
)
def test_csv_errors_name_line_and_column(tmp_path, text, message):
    with pytest.raises(ValueError, match=message):
        read_pairs(write_text(tmp_path, text))


def test_file_type_and_existence(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        read_pairs(tmp_path / "missing.json")
    with pytest.raises(ValueError, match=r"expected \.json or \.csv"):
        read_pairs(write_text(tmp_path, "x", name="pairs.txt"))


def test_calibration_file_round_trip(tmp_path):
    pairs = read_pairs(EXAMPLE_JSON)
    cal = estimate(pairs.points_base, pairs.points_cam, method="umeyama")
    path = write_calibration(tmp_path / "sub" / "cal.json", cal, pairs, options={"note": "x"})
    data = json.loads(path.read_text())
    assert set(REQUIRED_KEYS) <= set(data)
    assert data["created_utc"].endswith("Z") and len(data["points"]) == len(pairs)
    record = read_calibration(path)
    np.testing.assert_array_equal(record.T_cam_base, cal.T_cam_base)
    np.testing.assert_array_equal(record.T_base_cam, cal.T_base_cam)
    np.testing.assert_array_equal(record.residuals_mm, cal.residuals_mm)
    assert record.method == "umeyama" and record.rigid


def test_calibration_file_errors(tmp_path):
    pairs = read_pairs(EXAMPLE_JSON)
    cal = estimate(pairs.points_base, pairs.points_cam, method="umeyama")
    path = write_calibration(tmp_path / "cal.json", cal, pairs)
    data = json.loads(path.read_text())
    broken = dict(data)
    del broken["T_base_cam"]
    with pytest.raises(ValueError, match="missing key.*T_base_cam"):
        read_calibration(write_json(tmp_path, broken, "a.json"))
    broken = dict(data, T_base_cam=np.eye(4).tolist())
    with pytest.raises(ValueError, match="not the inverse"):
        read_calibration(write_json(tmp_path, broken, "b.json"))
    broken = dict(data, T_cam_base=[[1, 0, 0], [0, 1, 0]])
    with pytest.raises(ValueError, match="must be a 4x4 matrix, got shape"):
        read_calibration(write_json(tmp_path, broken, "c.json"))
    with pytest.raises(ValueError, match="no calibration file"):
        read_calibration(tmp_path / "none.json")
