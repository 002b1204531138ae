"""The ik, ik-bench, make-urdf, demo and paper --figure7 commands, run in-process."""

import json

import numpy as np
import pytest

from app.spatial import pose_to_transform
from graspdemo.cli import main
from graspdemo.commands.ik import parse_target


def test_ik_json_has_the_documented_keys(capsys):
    assert main(["ik", "--robot", "irb4600", "--target", "1.2,0.3,1.4,3.1,0,0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("q", "success", "iterations", "position_error_m", "angle_error_rad", "paper_metric", "solver"):
        assert key in out
    assert out["success"] and out["solver"] == "production" and len(out["q"]) == 6
    assert out["position_error_m"] <= 1e-10 and out["angle_error_rad"] <= 1e-10


def test_ik_with_own_urdf_and_matrix_target(capsys):
    from app.kinematics import load_robot, robot_urdf

    path, base, tip = robot_urdf("kuka_iiwa")
    T = load_robot("kuka_iiwa").forward(np.full(7, 0.3))
    assert main(["ik", "--urdf", str(path), "--base", base, "--tip", tip, "--target", json.dumps(T.tolist()),
                 "--solver", "proposed", "--seed", "0.25,0.25,0.25,0.25,0.25,0.25,0.25", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["solver"] == "proposed" and len(out["q"]) == 7 and out["success"]


@pytest.mark.parametrize("args, message", [
    (["--target", "1,2,3"], "expected 6 comma-separated"),
    (["--target", "[[1,0],[0,1]]"], "4x4"),
    (["--target", "[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,2]]"], "last row"),
    (["--target", "0,0,1,0,0,0", "--seed", "0,0"], "expected 6 joint values"),
    (["--target", "0,0,1,0,0,0", "--urdf", "missing.urdf", "--base", "a", "--tip", "b"], "file not found"),
])
def test_ik_bad_input_is_one_clear_error(args, message, capsys):
    assert main(["ik", *args]) == 2
    assert message in capsys.readouterr().err


def test_ik_unreachable_exits_nonzero_with_a_result(capsys):
    assert main(["ik", "--target", "8,0,1,0,0,0", "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["success"] is False and out["position_error_m"] > 1.0


def test_parse_target_rpy():
    expected = pose_to_transform([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    np.testing.assert_allclose(parse_target("0.1,0.2,0.3,0.4,0.5,0.6"), expected)


def test_ik_bench_writes_rows(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["ik-bench", "--robot", "irb4600", "--poses", "20", "--paper-poses", "3", "--solvers",
                 "production,trac-ik,proposed", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())
    keys = {"robot", "solver", "tolerance", "seed_mode", "solve_rate", "median_ms", "p95_ms", "mean_iterations",
            "limit_violations"}
    assert all(keys <= set(r) for r in rows)
    solvers = {r["solver"] for r in rows}
    assert {"production", "trac-ik", "proposed", "batched-compiled", "batched-numpy"} <= solvers
    assert {r["seed_mode"] for r in rows} == {"nominal", "random-restarts"}
    assert any("batched_solves_per_s" in r for r in rows)
    prod = [r for r in rows if r["solver"] == "production"]
    assert all(r["solve_rate"] == 1.0 for r in prod)
    assert "| irb4600 | production |" in capsys.readouterr().out


def test_make_urdf_reproduces_the_shipped_file(tmp_path):
    from app.kinematics.robots import IRB4600_URDF

    out = tmp_path / "irb.urdf"
    assert main(["make-urdf", "--out", str(out)]) == 0
    assert out.read_text() == IRB4600_URDF.read_text()


def test_demo_prints_eq48_solutions(capsys):
    assert main(["demo"]) == 0
    text = capsys.readouterr().out
    assert "production: success True" in text and "proposed: success True" in text


@pytest.mark.slow
def test_paper_figure7_writes_plot(tmp_path, capsys):
    png = tmp_path / "fig7.png"
    assert main(["paper", "--figure7", str(png), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert png.stat().st_size > 10_000
    hist = data["methods"]["proposed"]["history"]
    assert len(hist) == data["iterations"] + 1
    # The symbolic Jacobian is the slowest per iteration (the paper's finding).
    ms = {k: v["ms_per_iteration"] for k, v in data["methods"].items()}
    assert ms["symbolic"] > ms["proposed"] and ms["symbolic"] > ms["conventional"]
