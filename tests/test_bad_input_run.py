"""Bad input to `run`, `dataset` and `eval-grasp`: every refusal is exit 2, one line on stderr that
names the option, file or key, no traceback, and no file left behind; each comes before any
episode, calibration or model load (the whole table runs in seconds)."""

import json
import os
import socket
from pathlib import Path

import pytest
from cell_calibration import GRID, write_cell_calibration
from refusals import assert_one_refusal_line

from graspdemo.cli import main

# File name -> contents of the scenario files the table refers to as {name} (a dot becomes "_").
SCENARIOS = {
    "not_toml.toml": "[belt\nspeed_mps = 0.2\n",
    "binary.toml": b"\xff\xfe[belt]\n",
    "unknown_key.toml": "[belt]\nsped_mps = 0.3\n",
    "unknown_table.toml": "[gripper]\nforce_n = 3\n",
    "count_text.toml": '[objects]\ncount = "six"\n',
    "count_zero.toml": "[objects]\ncount = 0\n",
    "speed_high.toml": "[belt]\nspeed_mps = 9.0\n",
    "speed_zero.toml": "[belt]\nspeed_mps = 0.0\n",
    "belt_mode.toml": '[belt]\nmode = "fast"\n',
    "eye_short.toml": "[camera]\neye_m = [1.0, 2.0]\n",
    "eye_at_target.toml": "[camera]\neye_m = [1.0, 0.0, 0.8]\n",
    "camera_away.toml": "[camera]\ntarget_m = [1.0, 3.0, 0.8]\n",
    "fovy.toml": "[camera]\nfovy_deg = 200.0\n",
    "angles_empty.toml": "[bins]\nangles_deg = []\n",
    "retries.toml": "[grasp]\nretries = -1\n",
    "detector.toml": 'detector = "yolo"\n',
    "calibration_mode.toml": '[calibration]\nmode = "manual"\n',
    "calibration_poses.toml": "[calibration]\nposes = 2\n",
    "calibration_missing.toml": '[calibration]\nmode = "file"\nfile = "missing_calibration.json"\n',
    "robot.toml": '[robot]\nmodel = "ur5"\n',
    "classes.toml": '[objects]\nclasses = ["banana"]\n',
    "time_limit.toml": "time_limit_s = 0.0\n",
    "success_rate.toml": "[success]\nmin_placed_correct_rate = 2.0\n",
}


@pytest.fixture(scope="module")
def calibrations(tmp_path_factory) -> dict[str, str]:
    """Calibration files, outside the folder each case watches: one that works, one fitted to pairs
    in millimetres, one of a camera looking away from the belt, and broken files."""
    folder = tmp_path_factory.mktemp("calibrations")
    good = write_cell_calibration(folder / "good.json")
    paths = {
        "cal_good": good,
        "cal_mm": write_cell_calibration(folder / "mm.json", scale=1000.0),
        "cal_away": write_cell_calibration(folder / "away.json", target=(1.0, 2.0, 0.8), points=GRID + [0.0, 2.0, 0.0]),
    }
    nan = json.loads(good.read_text())
    nan["T_cam_base"][1][2] = float("nan")
    (folder / "nan.json").write_text(json.dumps(nan))
    (folder / "not_json.json").write_text('{"format": "graspdemo-calibration", ')
    (folder / "pairs.json").write_text(json.dumps({"pairs": [{"robot": [1, 0, 0.8], "camera": [0, 0, 1.5]}]}))
    paths.update({f"cal_{name}": folder / f"{name}.json" for name in ("nan", "not_json", "pairs")})
    return {name: str(path) for name, path in paths.items()}


@pytest.fixture
def files(tmp_path, calibrations, monkeypatch):
    paths = {"tmp": str(tmp_path), **calibrations}
    for name, text in SCENARIOS.items():
        path = tmp_path / name
        (path.write_bytes if isinstance(text, bytes) else path.write_text)(text)
        paths[name.replace(".", "_")] = str(path)
    (tmp_path / "mm_scenario.toml").write_text(f'[calibration]\nmode = "file"\nfile = "{calibrations["cal_mm"]}"\n')
    paths["mm_scenario"] = str(tmp_path / "mm_scenario.toml")
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "dataset").mkdir()
    (tmp_path / "dataset" / "dataset.json").write_text("{}")
    with socket.socket() as s:  # a local port nobody listens on
        s.bind(("127.0.0.1", 0))
        paths["closed_port"] = str(s.getsockname()[1])
    monkeypatch.chdir(tmp_path)  # a scenario's relative calibration.file is read from here
    return paths




def listing(folder) -> dict[str, float]:
    """Every path below ``folder`` with its modification time."""
    return {str(p.relative_to(folder)): p.stat().st_mtime for p in Path(folder).rglob("*")}


RUN = ["--detector", "oracle", "--no-video", "--out", "{tmp}/out"]
RUN_NO_OUT = ["--detector", "oracle", "--no-video"]

# (argv after "run", text the one error line must contain)
RUN_REFUSALS = [
    (["--episodes", "0", *RUN], "--episodes: got 0; expected an integer >= 1"),
    (["--episodes", "-1", *RUN], "--episodes: got -1"),
    (["--seed", "-1", *RUN], "--seed: got -1; expected an integer >= 0"),
    (["--objects", "0", *RUN], "--objects: got 0; expected an integer >= 1"),
    (["--objects", "-3", *RUN], "--objects: got -3"),
    (["--objects", "100000", *RUN], "--objects 100000: objects.count: got 100000"),
    (["--duration-s", "0", *RUN], "--duration-s: got 0; expected a positive number"),
    (["--duration-s", "-5", *RUN], "--duration-s: got -5"),
    (["--duration-s", "nan", *RUN], "--duration-s: got nan"),
    (["--duration-s", "inf", *RUN], "--duration-s: got inf"),
    (["--duration-s", "1e9", *RUN], "--duration-s 1e+09: duration_s: got 1000000000.0; expected"),
    (["--duration-s", "0.5", *RUN], "--duration-s 0.5: duration_s: got 0.5"),
    (["--duration-s", "60", "--objects", "2", *RUN], "--duration-s: given with --objects"),
    (["--workers", "0", *RUN], "--workers: got 0; expected an integer >= 1"),
    (["--workers", "-2", *RUN], "--workers: got -2"),
    ([*RUN_NO_OUT, "--out", "{tmp}/a_file"], "--out {tmp}/a_file: is a file; expected a folder"),
    ([*RUN_NO_OUT, "--out", "{tmp}/a_file/episodes"], "--out {tmp}/a_file/episodes: {tmp}/a_file is a file, not a"),
    ([*RUN_NO_OUT, "--out", "{tmp}/a_file/a/b"], "--out {tmp}/a_file/a/b: {tmp}/a_file is a file"),
    (["--scenario", "{tmp}/missing.toml", *RUN], "--scenario: file '{tmp}/missing.toml' not found"),
    (["--scenario", "nosuch", *RUN], "--scenario: unknown name 'nosuch'; valid names: default"),
    (["--scenario", "{not_toml_toml}", *RUN], "--scenario {not_toml_toml}: not valid TOML"),
    (["--scenario", "{binary_toml}", *RUN], "--scenario {binary_toml}: not UTF-8 text"),
    (["--scenario", "{unknown_key_toml}", *RUN], "--scenario unknown_key.toml: belt.sped_mps: unknown key"),
    (["--scenario", "{unknown_table_toml}", *RUN], "gripper: unknown key; valid keys: name"),
    (["--scenario", "{count_text_toml}", *RUN], "objects.count: got 'six'; expected integer"),
    (["--scenario", "{count_zero_toml}", *RUN], "objects.count: got 0; expected a number in [1, "),
    (["--scenario", "{speed_high_toml}", *RUN], "belt.speed_mps: got 9.0; expected a number in"),
    (["--scenario", "{speed_zero_toml}", *RUN], "belt.speed_mps: got 0.0; expected a number in (0"),
    (["--scenario", "{belt_mode_toml}", *RUN], "belt.mode: got 'fast'; expected one of tracking, stop-and-go"),
    (["--scenario", "{eye_short_toml}", *RUN], "camera.eye_m: got [1.0, 2.0]; expected a list of 3 numbers"),
    (["--scenario", "{eye_at_target_toml}", *RUN], "camera.target_m [1.0, 0.0, 0.8]: eye and target coincide"),
    (["--scenario", "{camera_away_toml}", *RUN], "looking at camera.target_m [1.0, 3.0, 0.8] does not see the pick"),
    (["--scenario", "{fovy_toml}", *RUN], "camera.fovy_deg: got 200.0"),
    (["--scenario", "{angles_empty_toml}", *RUN], "bins.angles_deg: got []; expected at least"),
    (["--scenario", "{retries_toml}", *RUN], "grasp.retries: got -1; expected a number in [0, 5]"),
    (["--scenario", "{detector_toml}", "--no-video", "--out", "{tmp}/out"], "detector: got 'yolo'"),
    (["--scenario", "{calibration_mode_toml}", *RUN], "calibration.mode: got 'manual'; expected one of sim, file"),
    (["--scenario", "{calibration_poses_toml}", *RUN], "calibration.poses: got 2"),
    (["--scenario", "{calibration_missing_toml}", *RUN],
     "--scenario {calibration_missing_toml}: calibration.file missing_calibration.json: no calibration file"),
    (["--scenario", "{mm_scenario}", *RUN], "calibration.file {cal_mm}: implausible calibration: robot points look"),
    (["--scenario", "{robot_toml}", *RUN], "robot.model: got 'ur5'"),
    (["--scenario", "{classes_toml}", *RUN], "objects.classes: got 'banana'"),
    (["--scenario", "{time_limit_toml}", *RUN], "time_limit_s: got 0.0"),
    (["--scenario", "{success_rate_toml}", *RUN], "success.min_placed_correct_rate: got 2.0"),
    (["--calibration", "{tmp}/missing.json", *RUN], "--calibration {tmp}/missing.json: no calibration file"),
    (["--calibration", "{tmp}", *RUN], "--calibration {tmp}: not a file"),
    (["--calibration", "{cal_not_json}", *RUN], "--calibration {cal_not_json}: not valid JSON"),
    (["--calibration", "{cal_nan}", *RUN], "--calibration {cal_nan}: T_cam_base"),
    (["--calibration", "{cal_pairs}", *RUN], "--calibration {cal_pairs}: missing key(s)"),
    (["--calibration", "{cal_mm}", *RUN], "--calibration {cal_mm}: implausible calibration: robot points look like "
     "millimetres"),
    (["--calibration", "{cal_mm}", *RUN], "divide every coordinate by 1000"),
    (["--calibration", "{cal_away}", *RUN], "--calibration {cal_away}: the calibrated camera (is this a calibration "
     "of this cell's camera, in metres?) does not see the pick zone: the belt's pick point (1, 0, 0.8) m lands at "
     "pixel"),
    (["--ray", "nohost", *RUN], "--ray: got 'nohost'; expected no value or 'local'"),
    (["--ray", "host:70000", *RUN], "--ray: got 'host:70000'"),
    (["--ray", "127.0.0.1:{closed_port}", *RUN], "--ray: cannot reach a Ray cluster at '127.0.0.1:{closed_port}'"),
]

DATASET_REFUSALS = [
    (["--images", "2", "--out", "{tmp}/ds"], "--images: got 2; expected an integer >= 3"),
    (["--images", "0", "--out", "{tmp}/ds"], "--images: got 0"),
    (["--images", "-4", "--out", "{tmp}/ds"], "--images: got -4"),
    (["--images", "3", "--seed", "-1", "--out", "{tmp}/ds"], "--seed: got -1; expected an integer >= 0"),
    (["--images", "3", "--width", "640", "--out", "{tmp}/ds"], "--width/--height: got 640 x None; expected both"),
    (["--images", "3", "--width", "8", "--height", "8", "--out", "{tmp}/ds"], "--width: got 8; expected an integer in"),
    (["--images", "3", "--width", "320", "--height", "5000", "--out", "{tmp}/ds"], "--height: got 5000"),
    (["--images", "3", "--out", "{tmp}/a_file"], "--out {tmp}/a_file: is a file; expected a folder"),
    (["--images", "3", "--out", "{tmp}/a_file/ds"], "--out {tmp}/a_file/ds: {tmp}/a_file is a file, not a folder"),
    (["--images", "3", "--out", "{tmp}/dataset"], "--out {tmp}/dataset: already holds a dataset (dataset.json); pass "
     "--overwrite"),
]

EVAL_GRASP_REFUSALS = [
    (["--objects", "0", "--detector", "oracle"], "--objects: got 0; expected an integer >= 1"),
    (["--calibration-poses", "3", "--detector", "oracle"], "--calibration-poses: got 3; expected an integer >= 4"),
    (["--depth-noise-mm", "-1", "--detector", "oracle"], "--depth-noise-mm: got -1"),
    (["--depth-noise-mm", "nan", "--detector", "oracle"], "--depth-noise-mm: got nan"),
    (["--seed", "-1", "--detector", "oracle"], "--seed: got -1"),
    (["--weights", "{tmp}/missing.safetensors"], "{tmp}/missing.safetensors"),
    (["--calibration", "{cal_mm}", "--detector", "oracle"], "--calibration {cal_mm}: implausible calibration"),
    (["--calibration", "{cal_away}", "--detector", "oracle"], "does not see the pick zone"),
]

# Refused by argparse itself: its usage line, then "graspdemo COMMAND: error: ...", exit 2.
ARGPARSE_REFUSALS = [
    ("run", ["--episodes", "two"], "argument --episodes: invalid int value: 'two'"),
    ("run", ["--duration-s", "long"], "argument --duration-s: invalid float value: 'long'"),
    ("run", ["--detector", "yolo"], "argument --detector: invalid choice: 'yolo'"),
    ("run", ["--belt-mode", "fast"], "argument --belt-mode: invalid choice: 'fast'"),
    ("run", ["--objects"], "argument --objects: expected one argument"),
    ("dataset", ["--images", "3"], "the following arguments are required: --out"),
    ("dataset", ["--images", "many", "--out", "x"], "argument --images: invalid int value: 'many'"),
]


def assert_refused(command, argv, message, files, capsys):
    before = listing(files["tmp"])
    captured = assert_one_refusal_line(command, argv, message, files, capsys)
    assert "Traceback" not in captured.err
    assert listing(files["tmp"]) == before  # nothing written or touched, not even a temporary file
    assert not Path(files["tmp"], "out").exists()


@pytest.mark.parametrize("argv, message", RUN_REFUSALS)
def test_run_refusals(argv, message, files, capsys):
    assert_refused("run", argv, message, files, capsys)


@pytest.mark.parametrize("argv, message", DATASET_REFUSALS)
def test_dataset_refusals(argv, message, files, capsys):
    assert_refused("dataset", argv, message, files, capsys)


@pytest.mark.parametrize("argv, message", EVAL_GRASP_REFUSALS)
def test_eval_grasp_refusals(argv, message, files, capsys):
    assert_refused("eval-grasp", argv, message, files, capsys)


@pytest.mark.parametrize("command, argv, message", ARGPARSE_REFUSALS)
def test_argparse_refusals(command, argv, message, files, capsys):
    before = listing(files["tmp"])
    with pytest.raises(SystemExit) as exit_:
        main([command, *argv])
    assert exit_.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines[0].startswith("usage: graspdemo") and lines[-1].startswith(f"graspdemo {command}: error: ")
    assert message in lines[-1]
    assert listing(files["tmp"]) == before


def test_run_refuses_an_unwritable_out_folder(files, capsys, monkeypatch, tmp_path):
    """As root writes anywhere, the folder's permission is faked: os.access says no."""
    locked = tmp_path / "locked"
    locked.mkdir()
    real_access = os.access
    monkeypatch.setattr("app.io_paths.os.access", lambda p, mode: Path(p) != locked and real_access(p, mode))
    assert_refused("run", [*RUN_NO_OUT, "--out", str(locked)], f"--out {locked}: folder is not writable", files,
                   capsys)
    assert_refused("run", [*RUN_NO_OUT, "--out", str(locked / "new")], f"folder {locked} is not writable", files,
                   capsys)
    assert_refused("dataset", ["--images", "3", "--out", str(locked / "ds")], "is not writable", files, capsys)


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root writes anywhere")
def test_run_refuses_a_read_only_out_folder(files, capsys, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        assert_refused("run", [*RUN_NO_OUT, "--out", str(locked)], "folder is not writable", files, capsys)
    finally:
        locked.chmod(0o700)


def test_run_refuses_an_unreadable_scenario(files, capsys, monkeypatch):
    """As root reads anything, the read is made to fail as a file without read permission does."""
    path = Path(files["retries_toml"])
    real_read_text = Path.read_text

    def read_text(self, *args, **kwargs):
        if self == path:
            raise PermissionError(13, "Permission denied", str(self))
        return real_read_text(self, *args, **kwargs)

    monkeypatch.setattr(Path, "read_text", read_text)
    assert_refused("run", ["--scenario", str(path), *RUN], f"--scenario {path}: cannot read the file (Permission "
                   "denied)", files, capsys)


def test_dataset_with_overwrite_is_not_refused_for_an_existing_dataset(files):
    from graspdemo.commands.dataset import check_dataset_args

    class Args:
        images, seed, width, height, out, overwrite = 3, 0, None, None, files["tmp"] + "/dataset", True

    assert check_dataset_args(Args) == Path(files["tmp"], "dataset")


def test_a_good_calibration_passes_and_warnings_name_the_file(files, capsys):
    from pipelines.cell_setup import read_checked_calibration

    record, warnings = read_checked_calibration(files["cal_good"], option="--calibration")
    assert warnings == [] and record.T_base_cam.shape == (4, 4)
