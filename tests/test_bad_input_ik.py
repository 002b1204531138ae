"""Bad input to `ik`, `ik-bench` and `make-urdf`: every refusal is exit 2, one line on stderr that
names the option, file or element, no traceback, and no file left behind; plus the inputs that
used to fail and now work (continuous joints, a URDF whose root is above the chain's base)."""

import json
import os
from pathlib import Path

import numpy as np
import pytest
from refusals import assert_one_refusal_line

from app.kinematics import chain_from_urdf
from graspdemo.cli import main

DATA = Path(__file__).parent / "data"
UR5 = DATA / "ur5_world.urdf"
CONTINUOUS = DATA / "continuous_arm.urdf"

LINKS = '<link name="base"/><link name="l1"/><link name="tip"/>'
J1 = ('<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/>'
      '<axis xyz="0 0 1"/><limit lower="-2" upper="2" velocity="1"/></joint>')
J2 = ('<joint name="j2" type="revolute"><parent link="l1"/><child link="tip"/><origin xyz="0.3 0 0"/>'
      '<axis xyz="0 1 0"/><limit lower="-2" upper="2" velocity="1"/></joint>')


def robot(*parts: str) -> str:
    return "<robot name='r'>" + "".join(parts) + "</robot>"


# File name -> contents of the URDFs the table refers to as {name}.
URDFS = {
    "good": robot(LINKS, J1, J2),
    "not_xml": "<robot name='r'><link name='base'>",
    "empty": "",
    "binary": b"\xff\xfe\x00\x01<robot>",
    "not_robot": "<model><link name='base'/></model>",
    "loop": robot('<link name="base"/><link name="a"/><link name="b"/>',
                  '<joint name="ab" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>'
                  '<limit lower="-1" upper="1"/></joint>',
                  '<joint name="ba" type="revolute"><parent link="b"/><child link="a"/><axis xyz="0 0 1"/>'
                  '<limit lower="-1" upper="1"/></joint>'),
    "two_parents": robot(LINKS, J1, J2, J2.replace('name="j2"', 'name="j3"').replace('"l1"', '"base"')),
    "nan_origin": robot(LINKS, J1.replace('xyz="0 0 0.1"', 'xyz="0 nan 0.1"'), J2),
    "inf_rpy": robot(LINKS, J1.replace('<origin xyz="0 0 0.1"/>', '<origin xyz="0 0 0.1" rpy="0 inf 0"/>'), J2),
    "short_axis": robot(LINKS, J1.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 1"/>'), J2),
    "zero_axis": robot(LINKS, J1.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>'), J2),
    "lower_above_upper": robot(LINKS, J1.replace('lower="-2" upper="2"', 'lower="1" upper="-1"'), J2),
    "limit_text": robot(LINKS, J1.replace('lower="-2"', 'lower="low"'), J2),
    "limit_nan": robot(LINKS, J1.replace('upper="2"', 'upper="nan"'), J2),
    "floating": robot(LINKS, J1.replace('type="revolute"', 'type="floating"'), J2),
    "no_type": robot(LINKS, J1.replace(' type="revolute"', ''), J2),
    "unknown_child": robot(LINKS, J1.replace('<child link="l1"/>', '<child link="l9"/>'), J2),
    "no_child": robot(LINKS, J1.replace('<child link="l1"/>', ''), J2),
    "all_fixed": robot(LINKS, J1.replace('type="revolute"', 'type="fixed"'),
                       J2.replace('type="revolute"', 'type="fixed"')),
    "unnamed_link": robot(LINKS, "<link/>", J1, J2),
}


@pytest.fixture
def files(tmp_path):
    paths = {}
    for name, text in URDFS.items():
        path = tmp_path / f"{name}.urdf"
        (path.write_bytes if isinstance(text, bytes) else path.write_text)(text)
        paths[name] = str(path)
    (tmp_path / "a_file").write_text("x")
    paths["tmp"] = str(tmp_path)
    return paths




def listing(folder) -> set[str]:
    return {str(p.relative_to(folder)) for p in Path(folder).rglob("*")}


URDF_ARGS = ["--base", "base", "--tip", "tip", "--target", "0.3,0,0.1,0,0,0"]

# (argv after "ik", text the one error line must contain)
IK_REFUSALS = [
    (["--urdf", "{not_xml}", *URDF_ARGS], "not valid XML"),
    (["--urdf", "{empty}", *URDF_ARGS], "not valid XML"),
    (["--urdf", "{binary}", *URDF_ARGS], "not valid XML"),
    (["--urdf", "{not_robot}", *URDF_ARGS], "expected <robot>"),
    (["--urdf", "{loop}", "--base", "base", "--tip", "b", "--target", "0,0,0,0,0,0"], "form a loop"),
    (["--urdf", "{two_parents}", *URDF_ARGS], "child of two joints"),
    (["--urdf", "{nan_origin}", *URDF_ARGS], "joint 'j1' origin xyz: non-finite"),
    (["--urdf", "{inf_rpy}", *URDF_ARGS], "joint 'j1' origin rpy: non-finite"),
    (["--urdf", "{short_axis}", *URDF_ARGS], "axis xyz: expected 3 numbers"),
    (["--urdf", "{zero_axis}", *URDF_ARGS], "zero axis"),
    (["--urdf", "{lower_above_upper}", *URDF_ARGS], "joint 'j1' limit: lower 1 is above upper -1"),
    (["--urdf", "{limit_text}", *URDF_ARGS], "limit lower: expected a number, got 'low'"),
    (["--urdf", "{limit_nan}", *URDF_ARGS], "limit upper: expected a finite number"),
    (["--urdf", "{floating}", *URDF_ARGS], "type 'floating'; supported are"),
    (["--urdf", "{no_type}", *URDF_ARGS], "type None; supported are"),
    (["--urdf", "{unknown_child}", *URDF_ARGS], "child link 'l9' is not a <link>"),
    (["--urdf", "{no_child}", *URDF_ARGS], "missing <child"),
    (["--urdf", "{all_fixed}", *URDF_ARGS], "no movable joint (all fixed)"),
    (["--urdf", "{unnamed_link}", *URDF_ARGS], "a <link> has no name"),
    (["--urdf", "{good}", "--base", "tip", "--tip", "tip", "--target", "0,0,0,0,0,0"], "both 'tip'"),
    (["--urdf", "{good}", "--base", "nope", "--tip", "tip", "--target", "0,0,0,0,0,0"], "unknown base link 'nope'"),
    (["--urdf", "{good}", "--base", "tip", "--tip", "base", "--target", "0,0,0,0,0,0"], "is not below"),
    (["--urdf", "{tmp}/missing.urdf", *URDF_ARGS], "file not found"),
    (["--urdf", "{tmp}", *URDF_ARGS], "not a file"),
    (["--urdf", "{good}", "--robot", "irb4600", *URDF_ARGS], "exclusive"),
    (["--urdf", "{good}", "--target", "0,0,0,0,0,0"], "--urdf needs --base LINK and --tip LINK"),
    (["--base", "base", "--target", "0,0,0,0,0,0"], "give --urdf FILE too"),
    (["--urdf", "{good}", *URDF_ARGS, "--seed", "3,0"], "--seed: joint 'j1' = 3 is outside its limits [-2, 2]"),
    (["--urdf", "{good}", *URDF_ARGS, "--seed", "0"], "--seed: expected 2 joint values"),
    (["--urdf", "{good}", *URDF_ARGS, "--seed", "nan,0"], "--seed: non-finite"),
    (["--urdf", "{good}", *URDF_ARGS, "--seed", "a,b"], "--seed: expected comma-separated numbers"),
    (["--urdf", "{good}", *URDF_ARGS, "--seed", "[[0,0]]"], "--seed: expected a flat list"),
    (["--seed", "0,0,0,0,0,9", "--target", "1.2,0.3,1.4,3.1,0,0"], "--seed: joint"),
    (["--target", "1,2,3,4,5"], "--target: expected 6 comma-separated"),
    (["--target", "nan,0,1,0,0,0"], "--target: non-finite"),
    (["--target", "[1,"], "--target: not valid JSON"),
    (["--target", "[[1,2],[3]]"], "--target: expected a 4x4 nested list of numbers"),
    (["--target", "[[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]"], "--target: rotation block is not a rotation"),
    (["--target", "[[1,0,0,NaN],[0,1,0,0],[0,0,1,0],[0,0,0,1]]"], "--target: contains non-finite"),
    (["--target", "1,0,1,0,0,0", "--tolerance", "0"], "--tolerance: expected a positive number"),
    (["--target", "1,0,1,0,0,0", "--tolerance", "nan"], "--tolerance: expected a positive number"),
]

BENCH_TINY = ["--poses", "2", "--paper-poses", "1", "--solvers", "production"]
IK_BENCH_REFUSALS = [
    (["--poses", "0"], "--poses: expected an integer >= 1, got 0"),
    (["--paper-poses", "0"], "--paper-poses: expected an integer >= 1"),
    (["--symbolic-poses", "-1"], "--symbolic-poses: expected an integer >= 1"),
    (["--seed", "-1"], "--seed: expected an integer >= 0, got -1"),
    (["--solvers", "production,magic"], "--solvers: unknown ['magic']"),
    (["--solvers", ""], "--solvers: unknown ['']"),
    (["--solvers", "production,production"], "--solvers: ['production'] given more than once"),
    ([*BENCH_TINY, "--json", "{tmp}"], "--json {tmp}: is a folder"),
    ([*BENCH_TINY, "--json", "{tmp}/a_file/out.json"], "a_file is a file, not a folder"),
    ([*BENCH_TINY, "--markdown", "{tmp}/a_file/deeper/out.md"], "--markdown"),
    ([*BENCH_TINY, "--json", "{tmp}/o.json", "--markdown", "{tmp}/o.json"], "name the same file"),
    ([*BENCH_TINY, "--json", "{tmp}/o.json", "--markdown", "{tmp}/o.meta.json"], "name the same file"),
    (["--urdf", "{not_xml}", "--base", "base", "--tip", "tip", *BENCH_TINY], "--urdf "),
    (["--urdf", "{loop}", "--base", "base", "--tip", "b", *BENCH_TINY], "form a loop"),
    (["--urdf", "{good}", "--base", "base", *BENCH_TINY], "--urdf needs --base LINK and --tip LINK"),
    (["--tip", "tip", *BENCH_TINY], "give --urdf FILE too"),
    (["--urdf", "{good}", "--robot", "irb4600", "--base", "base", "--tip", "tip"], "exclusive"),
]

MAKE_URDF_REFUSALS = [
    (["--out", "{tmp}"], "--out {tmp}: is a folder"),
    (["--out", "{tmp}/a_file/x.urdf"], "is a file, not a folder"),
]


def assert_refused(command, argv, message, files, capsys):
    before = listing(files["tmp"])
    assert_one_refusal_line(command, argv, message, files, capsys)
    assert listing(files["tmp"]) == before  # nothing written, not even a temporary file


@pytest.mark.parametrize("argv, message", IK_REFUSALS)
def test_ik_refusals(argv, message, files, capsys):
    assert_refused("ik", argv, message, files, capsys)


@pytest.mark.parametrize("argv, message", IK_BENCH_REFUSALS)
def test_ik_bench_refusals(argv, message, files, capsys):
    assert_refused("ik-bench", argv, message, files, capsys)


@pytest.mark.parametrize("argv, message", MAKE_URDF_REFUSALS)
def test_make_urdf_refusals(argv, message, files, capsys):
    assert_refused("make-urdf", argv, message, files, capsys)


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root writes anywhere")
def test_ik_bench_refuses_an_unwritable_folder(files, capsys, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        assert_refused("ik-bench", [*BENCH_TINY, "--json", str(locked / "o.json")], "not writable", files, capsys)
    finally:
        locked.chmod(0o700)


# --- inputs that work -------------------------------------------------------------------------

def run_ik_json(argv, capsys):
    code = main(["ik", *argv, "--json"])
    return code, json.loads(capsys.readouterr().out)


def test_continuous_joints_solve_a_target_that_q0_reaches(capsys):
    chain = chain_from_urdf(CONTINUOUS, "base_link", "end_effector")
    T = chain.forward(np.zeros(chain.dof))
    code, out = run_ik_json(["--urdf", str(CONTINUOUS), "--base", "base_link", "--tip", "end_effector",
                             "--target", json.dumps(T.tolist())], capsys)
    assert code == 0 and out["success"]
    assert np.all(np.isfinite(out["q"])) and out["position_error_m"] <= 1e-10


def test_continuous_joints_come_back_nearest_the_seed(capsys):
    chain = chain_from_urdf(CONTINUOUS, "base_link", "end_effector")
    q_true = np.array([2.5, 0.4, -0.7, -2.8, 0.9, 3.0])
    seed = q_true + np.array([4 * np.pi + 0.05, 0.05, -0.05, -2 * np.pi - 0.05, 0.05, 6 * np.pi])
    seed[[1, 2, 4]] = np.clip(seed[[1, 2, 4]], chain.lower[[1, 2, 4]], chain.upper[[1, 2, 4]])
    code, out = run_ik_json(["--urdf", str(CONTINUOUS), "--base", "base_link", "--tip", "end_effector",
                             "--target", json.dumps(chain.forward(q_true).tolist()),
                             "--seed", json.dumps(seed.tolist())], capsys)
    q = np.array(out["q"])
    assert code == 0 and out["success"]
    assert np.all(np.abs(q[chain.unbounded] - seed[chain.unbounded]) <= np.pi + 1e-12)
    np.testing.assert_allclose(chain.forward(q), chain.forward(q_true), atol=1e-9)


def test_revolute_joint_without_limit_is_unbounded(tmp_path, capsys):
    path = tmp_path / "nolimit.urdf"
    path.write_text(robot(LINKS, J1.replace('<limit lower="-2" upper="2" velocity="1"/>', ""), J2))
    chain = chain_from_urdf(path, "base", "tip")
    assert chain.unbounded.tolist() == [True, False]
    T = chain.forward([3.0, 0.5])
    code, out = run_ik_json(["--urdf", str(path), "--base", "base", "--tip", "tip",
                             "--target", json.dumps(T.tolist()), "--seed", "9,0"], capsys)
    assert code == 0 and out["success"] and abs(out["q"][0] - (3.0 + 2 * np.pi)) < 1e-8


def test_ik_bench_on_a_urdf_whose_root_is_above_the_base(tmp_path, capsys):
    out = tmp_path / "ur5.json"
    assert main(["ik-bench", "--urdf", str(UR5), "--base", "base_link", "--tip", "ee_link", "--poses", "3",
                 "--paper-poses", "2", "--solvers", "production,trac-ik,pybullet", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())
    solved = {(r["solver"], r["tolerance"], r["seed_mode"]): r["solve_rate"] for r in rows}
    assert solved[("production", 1e-5, "nominal")] == 1.0
    assert ("trac-ik", 1e-5, "nominal") in solved and ("pybullet", 1e-5, "nominal") in solved
    assert solved[("trac-ik", 1e-5, "nominal")] > 0  # KDL took the tree with its own root
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ur5.json", "ur5.meta.json"]  # no temporaries


def test_ik_bench_continuous_joints_are_solved(tmp_path, capsys):
    out = tmp_path / "cont.json"
    md = tmp_path / "cont.md"
    assert main(["ik-bench", "--urdf", str(CONTINUOUS), "--base", "base_link", "--tip", "end_effector",
                 "--poses", "3", "--solvers", "production,trac-ik", "--json", str(out),
                 "--markdown", str(md)]) == 0
    rows = json.loads(out.read_text())
    production = [r for r in rows if r["solver"] in ("production", "batched-compiled", "batched-numpy")]
    assert production and all(r["solve_rate"] == 1.0 for r in production)
    assert all(r["limit_violations"] == 0 for r in rows)
    assert "| cont" in md.read_text() or "continuous_arm" in md.read_text()
