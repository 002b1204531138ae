"""`graspdemo paper --table3`: IK solutions driven on the simulated arm, read back from PyBullet."""

import json

import numpy as np

from graspdemo.cli import main
from pipelines.paper_table3 import CONVENTIONAL, SOLVERS, reductions

# The simulated arm settles to about 1e-6 (eq. 38 norm) under position control with gravity; the
# paper's proposed method reached 2e-5..2e-4 in CoppeliaSim.
TRACKED_METRIC = 1e-4


def test_table3_json_rows(capsys):
    assert main(["paper", "--table3", "--targets", "5", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 5
    for row in rows:
        T = np.array(row["target"])
        assert T.shape == (4, 4) and np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3))
        for name in SOLVERS:
            cell = row[name]
            assert np.isfinite(cell["eq38_sim"]) and cell["settled"]
            # The read-back pose differs from the solver's FK only by tracking error.
            assert abs(cell["eq38_sim"] - cell["eq38_solver"]) < TRACKED_METRIC + 1e-3 * cell["eq38_solver"]
        assert row["production"]["solver_success"]
        assert row["production"]["eq38_sim"] < TRACKED_METRIC
    proposed = [r["proposed"] for r in rows if r["proposed"]["solver_success"]]
    assert proposed and all(c["eq38_sim"] < TRACKED_METRIC for c in proposed)
    # Eq. 29 as printed (alpha = 1) converges on none of the five; halving its orientation error, or
    # alpha, converges on all five, and the read-back poses are then as good as the proposed method's.
    assert not any(r["conventional"]["solver_success"] for r in rows)
    for variant in ("conventional-scaled", "conventional-half-step"):
        assert all(r[variant]["solver_success"] for r in rows), variant
        assert all(r[variant]["eq38_sim"] < TRACKED_METRIC for r in rows), variant
    assert set(rows[0]["conventional-scaled"]) == set(rows[0]["conventional"])
    cut = reductions(rows)
    assert set(cut) == set(CONVENTIONAL)
    assert cut["conventional"]["eq38_sim"] > 99.8  # the paper's claim, against the printed eq. 29
    assert cut["conventional-scaled"]["eq38_sim"] < 99.0  # far less against the corrected baseline


def test_table3_text_beside_the_paper(capsys):
    assert main(["paper", "--table3", "--targets", "2", "--seed", "3"]) == 0
    text = capsys.readouterr().out
    assert "paper conv." in text and "7.890e-02" in text and "2.260e-05" in text
    assert "conv.-scaled" in text and "angle [rad]" in text
