"""`graspdemo paper --table2`: the paper's Table-2 points reproduce its eq. 47 to the printed rounding."""

from __future__ import annotations

import json

import numpy as np

from app.calibration import estimate_regression, paper_metric
from pipelines import paper_table2 as t2

# The brief's reading of the paper: eq. 47 is met "to about 1e-2" from the rounded inputs.
EQ47_METRIC_TOLERANCE = 2e-2
# Rounding of 3-4 digit inputs cannot excuse more than a few centimetres in any element.
TOLERANCE_SANITY_MAX = 0.05


def table2_points():
    to_array = lambda rows: np.array([[float(v) for v in row] for row in rows])  # noqa: E731
    return to_array(t2.TABLE2_BASE), to_array(t2.TABLE2_CAM)


def test_eq47_within_the_tables_rounding():
    base, cam = table2_points()
    T = estimate_regression(base, cam).T_cam_base
    T_paper = np.array([[float(v) for v in row] for row in t2.PAPER["eq47_T_cam_base"]] + [[0, 0, 0, 1]])
    tolerance = t2.rounding_tolerances(base, cam)["eq47_T_cam_base"]
    # Eq. 47 prints its (2, 1) element as a bare "1" (half-unit 0.5); every other element has decimals.
    decimals = np.array([["." in v for v in row] for row in t2.PAPER["eq47_T_cam_base"]])
    assert tolerance[decimals].max() < TOLERANCE_SANITY_MAX
    assert abs(T[1, 0] - 1.0) < 1e-3
    diff = np.abs(T[:3] - T_paper[:3])
    assert np.all(diff <= tolerance), np.argwhere(diff > tolerance)
    assert paper_metric(T, T_paper) < EQ47_METRIC_TOLERANCE


def test_eqs_44_and_46_within_rounding():
    report = t2.table2_report()
    for key in ("eq44_X", "eq44_Yx", "eq46_i_r", "eq46_j_r", "eq47_T_cam_base"):
        assert report["equations"][key]["within_rounding"], key


def test_a_wrong_input_is_caught():
    base, cam = table2_points()
    cam = cam.copy()
    cam[0, 2] += 0.05  # 5 cm on a p0: far beyond the table's rounding
    T = estimate_regression(base, cam).T_cam_base
    T_paper = np.array([[float(v) for v in row] for row in t2.PAPER["eq47_T_cam_base"]])
    assert np.any(np.abs(T[:3] - T_paper) > t2.rounding_tolerances(base, cam)["eq47_T_cam_base"])


def test_run_table2_prints_both_ways(capsys):
    t2.run_table2(as_json=False)
    text = capsys.readouterr().out
    assert "eq. 47" in text and "paper" in text and "1.788e-07" in text
    t2.run_table2(as_json=True)
    data = json.loads(capsys.readouterr().out)
    assert data["eq47_within_rounding"] is True
    assert data["paper_metric_vs_eq47"] < EQ47_METRIC_TOLERANCE
