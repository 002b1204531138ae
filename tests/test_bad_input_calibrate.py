"""Bad input to `calibrate` and to the calibration-file reader: every refusal is exit 2 (or a
ValueError) with one line naming the option, file, key or pair, no traceback, and no file left
behind; implausible fits (millimetres, a far camera, large residuals) are refused or warned about."""

import json
from pathlib import Path

import numpy as np
import pytest
from refusals import assert_one_refusal_line

from app.calibration import check_record, read_calibration
from app.calibration.sanity import CAMERA_REFUSE_DISTANCE_M, CAMERA_WARN_DISTANCE_M, check_calibration
from app.paths import EXAMPLES
from app.spatial import pose_to_transform
from graspdemo.cli import main

EXAMPLE_JSON = EXAMPLES / "calib_points.json"
EXAMPLE_CSV = EXAMPLES / "calib_points.csv"
EXAMPLE_DLT = EXAMPLES / "calib_points_dlt.json"
PAIRS = json.loads(EXAMPLE_JSON.read_text())["pairs"]
ROBOT = np.array([p["robot"] for p in PAIRS])
CAMERA = np.array([p["camera"] for p in PAIRS])


def pairs_json(robot, camera) -> str:
    return json.dumps({"pairs": [{"robot": list(r), "camera": list(c)} for r, c in zip(robot, camera)]})


def camera_at(distance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(T_cam_base, camera points): the example's robot points seen, noise-free, by a camera
    ``distance_m`` from their centroid."""
    T = pose_to_transform([0.0, 0.0, 0.0, 0.3, -0.2, 0.1])
    T[:3, 3] = [0.0, 0.0, distance_m] - T[:3, :3] @ ROBOT.mean(axis=0)
    return T, ROBOT @ T[:3, :3].T + T[:3, 3]


def seen_from(distance_m: float) -> str:
    return pairs_json(ROBOT, camera_at(distance_m)[1])


CSV_HEAD = "robot_x,robot_y,robot_z,camera_x,camera_y,camera_z\n"
CSV_ROWS = EXAMPLE_CSV.read_text().split("\n", 1)[1]
rng = np.random.default_rng(7)

# File name -> contents (str or bytes) of the pair files the table refers to as {name}.
FILES = {
    "mm.json": pairs_json(ROBOT * 1000, CAMERA * 1000),
    "cam_mm.json": pairs_json(ROBOT, CAMERA * 1000),
    "far.json": seen_from(1.2 * CAMERA_REFUSE_DISTANCE_M),
    "noisy.json": pairs_json(ROBOT, CAMERA + rng.normal(0, 0.02, CAMERA.shape)),
    "collinear.json": pairs_json([[k, 0, 0] for k in range(5)], [[0, k, 1] for k in range(5)]),
    "bad.json": '{"pairs": [',
    "latin1.json": '{"pairs": [], "note": "caf\xe9"}'.encode("latin-1"),
    "list.json": "[1, 2]",
    "pairs_dict.json": '{"pairs": {"robot": [0, 0, 0]}}',
    "no_robot.json": '{"pairs": [{"camera": [0, 0, 1]}]}',
    "extra_key.json": '{"pairs": [{"robot": [0, 0, 0], "camera": [0, 0, 1], "colour": "red"}]}',
    "short.json": '{"pairs": [{"robot": [0, 0], "camera": [0, 0, 1]}]}',
    "text_value.json": '{"pairs": [{"robot": [0, "a", 0], "camera": [0, 0, 1]}]}',
    "bool_value.json": '{"pairs": [{"robot": [0, true, 0], "camera": [0, 0, 1]}]}',
    "huge.json": '{"pairs": [{"robot": [0, 1' + "0" * 400 + ', 0], "camera": [0, 0, 1]}]}',
    "nan.json": '{"pairs": [{"robot": [0, NaN, 0], "camera": [0, 0, 1]}]}',
    "deep.json": '{"pairs": ' + "[" * 100_000 + "]" * 100_000 + "}",
    "mixed.json": '{"pairs": [{"robot": [0, 0, 0], "camera": [0, 0, 1]}, {"robot": [1, 0, 0], "pixel": [1, 2]}]}',
    "empty_pairs.json": '{"pairs": []}',
    "empty.csv": "",
    "unknown_col.csv": "robot_x,robot_y,robot_z,camera_x,camera_y,camera_z,colour\n",
    "partial.csv": "robot_x,robot_y,camera_x,camera_y,camera_z\n",
    "word.csv": CSV_HEAD + "0,0,zero,0,0,1\n",
    "fields.csv": CSV_HEAD + "0,0,0,0,0\n",
    "huge_field.csv": CSV_HEAD + "0,0,0,0,0," + "1" * 200_000 + "\n",
    "repeated.csv": "robot_x,robot_y,robot_z,robot_z,camera_x,camera_y,camera_z\n",
    "inf.csv": CSV_HEAD + "0,0,inf,0,0,1\n",
    "points.txt": "robot 0 0 0",
}

OUT = ["--out", "{tmp}/cal.json"]
# (argv after "calibrate", text the one error line must contain)
CALIBRATE_REFUSALS = [
    (["--points", "{tmp}/missing.json", *OUT], "--points {tmp}/missing.json: no such file"),
    (["--points", "{tmp}", *OUT], "not a file"),
    (["--points", "{points_txt}", *OUT], "unknown pair-file type '.txt'"),
    (["--points", "{bad_json}", *OUT], "{bad_json}: not valid JSON"),
    (["--points", "{latin1_json}", *OUT], "{latin1_json}: not UTF-8 text"),
    (["--points", "{list_json}", *OUT], "expected an object with a 'pairs' list"),
    (["--points", "{pairs_dict_json}", *OUT], "'pairs' must be a list"),
    (["--points", "{no_robot_json}", *OUT], "pairs[0]: missing 'robot'"),
    (["--points", "{extra_key_json}", *OUT], "pairs[0]: unknown key(s) 'colour'"),
    (["--points", "{short_json}", *OUT], "pairs[0].robot: expected a list of 3 numbers"),
    (["--points", "{text_value_json}", *OUT], "pairs[0].robot[1]: expected a number"),
    (["--points", "{bool_value_json}", *OUT], "pairs[0].robot[1]: expected a number, got True"),
    (["--points", "{huge_json}", *OUT], "pairs[0].robot[1]: number out of range"),
    (["--points", "{nan_json}", *OUT], "pairs[0].robot[1]: non-finite"),
    (["--points", "{deep_json}", *OUT], "{deep_json}: not valid JSON (nested too deeply)"),
    (["--points", "{mixed_json}", *OUT], "pair 1 has no 'camera'"),
    (["--points", "{empty_pairs_json}", *OUT], "no point pairs found"),
    (["--points", "{empty_csv}", *OUT], "{empty_csv}: empty file"),
    (["--points", "{unknown_col_csv}", *OUT], "unknown column(s) 'colour'"),
    (["--points", "{partial_csv}", *OUT], "header has part of robot but lacks robot_z"),
    (["--points", "{word_csv}", *OUT], "line 2, column robot_z: 'zero' is not a number"),
    (["--points", "{fields_csv}", *OUT], "line 2 has 5 fields, the header has 6"),
    (["--points", "{huge_field_csv}", *OUT], "{huge_field_csv}: not a readable CSV file"),
    (["--points", "{repeated_csv}", *OUT], "column(s) robot_z appear more than once"),
    (["--points", "{inf_csv}", *OUT], "line 2, column robot_z: non-finite"),
    (["--points", "{collinear_json}", "--method", "umeyama", *OUT], "collinear"),
    (["--points", str(EXAMPLE_DLT), "--method", "umeyama", *OUT], "needs camera-frame points"),
    (["--points", "{mm_json}", "--method", "umeyama", *OUT], "look like millimetres"),
    (["--points", "{mm_json}", "--method", "umeyama", *OUT], "divide every coordinate by 1000"),
    (["--points", "{cam_mm_json}", "--method", "umeyama", *OUT], "camera points look like millimetres"),
    (["--points", "{far_json}", "--method", "umeyama", *OUT], "camera is 12 m from the centroid"),
    (["--points", "{noisy_json}", "--method", "umeyama", *OUT], "above the inlier threshold 10 mm"),
    (["--points", str(EXAMPLE_JSON), "--method", "umeyama", "--threshold-mm", "0.7", *OUT],
     "residual rms 0.76"),
    (["--points", str(EXAMPLE_JSON), "--method", "regression", "--anchor", "-1", *OUT],
     "--anchor: expected a pair index >= 0, got -1"),
    (["--points", str(EXAMPLE_JSON), "--method", "regression", "--anchor", "10", *OUT],
     "--anchor: pair index 10 is out of range for 10 pairs (0..9)"),
    (["--points", str(EXAMPLE_JSON), "--threshold-mm", "0", *OUT], "--threshold-mm: expected a positive"),
    (["--points", str(EXAMPLE_JSON), "--threshold-mm", "nan", *OUT], "--threshold-mm: expected a positive"),
    (["--points", str(EXAMPLE_JSON), "--threshold-mm", "-5", *OUT], "--threshold-mm: expected a positive"),
    (["--points", str(EXAMPLE_JSON), "--seed", "-1", *OUT], "--seed: expected an integer >= 0, got -1"),
    (["--points", str(EXAMPLE_JSON), "--method", "magic", *OUT], "--method: unknown 'magic'"),
    (["--points", str(EXAMPLE_JSON), "--out", "{tmp}"], "--out {tmp}: is a folder"),
    (["--points", str(EXAMPLE_JSON), "--out", "{tmp}/a_file/cal.json"], "a_file is a file, not a folder"),
    ([*OUT], "--points FILE is required"),
    (["--sim", "--points", str(EXAMPLE_JSON), *OUT], "--sim collects its own pairs"),
    (["--sim", "--png", "{tmp}", *OUT], "--png {tmp}: is a folder"),
]


@pytest.fixture
def files(tmp_path):
    paths = {"tmp": str(tmp_path)}
    for name, text in FILES.items():
        path = tmp_path / name
        (path.write_bytes if isinstance(text, bytes) else path.write_text)(text)
        paths[name.replace(".", "_")] = str(path)
    (tmp_path / "a_file").write_text("x")
    return paths


def listing(folder) -> set[str]:
    return {str(p.relative_to(folder)) for p in Path(folder).rglob("*")}


@pytest.mark.parametrize("argv, message", CALIBRATE_REFUSALS)
def test_calibrate_refusals(argv, message, files, capsys):
    before = listing(files["tmp"])
    captured = assert_one_refusal_line("calibrate", argv, message, files, capsys)
    assert listing(files["tmp"]) == before  # no calibration file, no temporary file
    assert captured.out == ""


# --- inputs that work, and warnings ------------------------------------------------------------

def calibrate(argv, tmp_path, capsys):
    out = tmp_path / "cal.json"
    code = main(["calibrate", *argv, "--out", str(out)])
    captured = capsys.readouterr()
    return code, out, captured.err


def test_excel_bom_csv_is_read_like_the_plain_one(tmp_path, capsys):
    bom = tmp_path / "excel.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + EXAMPLE_CSV.read_bytes())
    code, out, _ = calibrate(["--points", str(bom), "--method", "umeyama"], tmp_path, capsys)
    assert code == 0
    T_bom = read_calibration(out).T_cam_base
    code, out, _ = calibrate(["--points", str(EXAMPLE_CSV), "--method", "umeyama"], tmp_path, capsys)
    np.testing.assert_array_equal(read_calibration(out).T_cam_base, T_bom)


def test_bom_json_pairs_are_read(tmp_path, capsys):
    bom = tmp_path / "bom.json"
    bom.write_bytes(b"\xef\xbb\xbf" + EXAMPLE_JSON.read_bytes())
    code, out, err = calibrate(["--points", str(bom)], tmp_path, capsys)
    assert code == 0 and out.is_file() and err == ""


def test_a_camera_further_than_the_warning_distance_is_written_with_a_warning(tmp_path, capsys):
    pairs = tmp_path / "warn.json"
    pairs.write_text(seen_from(0.5 * (CAMERA_WARN_DISTANCE_M + CAMERA_REFUSE_DISTANCE_M)))
    code, out, err = calibrate(["--points", str(pairs), "--method", "umeyama"], tmp_path, capsys)
    assert code == 0 and out.is_file()
    assert "warning: the camera is 7.5 m from the centroid" in err


def test_force_writes_a_refused_calibration_and_says_so(tmp_path, capsys):
    pairs = tmp_path / "mm.json"
    pairs.write_text(FILES["mm.json"])
    code, out, err = calibrate(["--points", str(pairs), "--method", "umeyama", "--force"], tmp_path, capsys)
    assert code == 0 and out.is_file()
    assert "refused, written with --force: robot points look like millimetres" in err
    report = check_record(read_calibration(out))  # what a reader of the file calls
    assert not report.ok and {i.check for i in report.refusals} >= {"units", "camera_distance"}
    with pytest.raises(ValueError, match="implausible calibration: robot points look like millimetres"):
        report.raise_if_refused(str(out))


def test_the_example_calibration_is_sane(tmp_path, capsys):
    code, out, err = calibrate(["--points", str(EXAMPLE_JSON)], tmp_path, capsys)
    assert code == 0 and err == ""
    report = check_record(read_calibration(out))
    assert report.ok and not report.issues
    assert 2.0 < report.camera_distance_m < 4.0 and report.rms_mm < 2.0


def test_sanity_thresholds_are_where_the_docs_say():
    for distance, expected in ((0.99 * CAMERA_WARN_DISTANCE_M, set()),
                               (1.01 * CAMERA_WARN_DISTANCE_M, {"warn"}),
                               (0.99 * CAMERA_REFUSE_DISTANCE_M, {"warn"}),
                               (1.01 * CAMERA_REFUSE_DISTANCE_M, {"refuse"})):
        T, cam = camera_at(distance)
        report = check_calibration(T, ROBOT, cam)
        assert report.camera_distance_m == pytest.approx(distance)
        assert {i.severity for i in report.issues} == expected, distance
        assert report.ok == (expected != {"refuse"})
    T, cam = camera_at(1.0)
    for rms_over_threshold, expected in ((0.4, set()), (0.6, {"warn"}), (1.1, {"refuse"})):
        report = check_calibration(T, ROBOT, cam, residuals_mm=np.full(len(ROBOT), 10.0 * rms_over_threshold),
                                   threshold_mm=10.0)
        assert {i.severity for i in report.issues} == expected, rms_over_threshold


# --- the calibration-file reader ---------------------------------------------------------------

@pytest.fixture(scope="module")
def calibration_text(tmp_path_factory):
    out = tmp_path_factory.mktemp("cal") / "cal.json"
    assert main(["calibrate", "--points", str(EXAMPLE_JSON), "--out", str(out)]) == 0
    return out.read_text()


def mutate(text: str, key: str, value):
    data = json.loads(text)
    if value is DELETE:
        del data[key]
    else:
        data[key] = value
    return json.dumps(data)


DELETE = object()
NAN_T = [[1, 0, 0, float("nan")], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
# (how to spoil the file, text of the ValueError)
READER_REFUSALS = [
    (lambda t: mutate(t, "T_cam_base", NAN_T), "T_cam_base has non-finite values (NaN or inf) in row(s) [0]"),
    (lambda t: mutate(t, "T_cam_base", [[1, 0, 0], [0, 1, 0]]), "T_cam_base must be a 4x4 matrix, got shape (2, 3)"),
    (lambda t: mutate(t, "T_cam_base", [[10 ** 400] * 4] * 4), "T_cam_base must be a 4x4 list of numbers"),
    (lambda t: mutate(t, "T_cam_base", "identity"), "T_cam_base must be a 4x4 list of numbers"),
    (lambda t: mutate(t, "T_base_cam", np.eye(4).tolist()), "not the inverse of T_cam_base"),
    (lambda t: mutate(t, "residuals_mm", ["a"] * 10), "residuals_mm must be a list of numbers"),
    (lambda t: mutate(t, "residuals_mm", [0.1] * 3), "residuals_mm must list one value per entry of points"),
    (lambda t: mutate(t, "residuals_mm", [float("nan")] * 10), "residuals_mm has non-finite values"),
    (lambda t: mutate(t, "points", "many"), "points must be a non-empty list of pairs"),
    (lambda t: mutate(t, "points", [{"robot": [0, 0]}] * 10), "points[0].robot must be a list of 3 finite numbers"),
    (lambda t: mutate(t, "points", [{"camera": [0, 0, 1]}] * 10), "points[0] must be an object with 'robot'"),
    (lambda t: mutate(t, "inliers", [True] * 3), "inliers must list one true/false per entry of points"),
    (lambda t: mutate(t, "options", {"threshold_mm": -1}), "options.threshold_mm must be a positive number"),
    (lambda t: mutate(t, "method", DELETE), "missing key(s) method"),
    (lambda t: mutate(t, "format", "other"), "expected format 'graspdemo-calibration'"),
    (lambda t: "[1, 2, 3]", "expected a JSON object"),
    (lambda t: t[:-20], "not valid JSON"),
    (lambda t: t.encode("utf-16"), "not UTF-8 text"),
]


@pytest.mark.parametrize("spoil, message", READER_REFUSALS)
def test_calibration_file_refusals_name_the_file_and_key(spoil, message, calibration_text, tmp_path):
    path = tmp_path / "spoilt.json"
    content = spoil(calibration_text)
    (path.write_bytes if isinstance(content, bytes) else path.write_text)(content)
    with pytest.raises(ValueError) as info:
        read_calibration(path)
    text = str(info.value)
    assert text.startswith(str(path)) and message in text and "\n" not in text


def test_calibration_file_with_bom_is_read(calibration_text, tmp_path):
    path = tmp_path / "bom.json"
    path.write_bytes(b"\xef\xbb\xbf" + calibration_text.encode())
    record = read_calibration(path)
    assert record.points_base.shape == (10, 3) and record.points_cam.shape == (10, 3)
    assert record.inliers is not None and record.threshold_mm == 10.0
