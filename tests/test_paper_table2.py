"""`graspdemo paper --table2`: the paper's Table-2 points reproduce its eq. 47 to the printed rounding."""

from __future__ import annotations

import json

import numpy as np

from app.calibration import estimate_regression, paper_metric
from pipelines import paper_table2 as t2

# Eq. 47 is reproduced "to about 1e-2" from the rounded inputs.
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


def test_table2_is_not_one_rigid_motion_at_its_printed_precision():
    rigid = t2.rigid_consistency()
    assert rigid["min_half_units"] > 1.1 and not rigid["rigid_within_rounding"]
    t_z = np.array(rigid["per_point_t_m"])[:, 2]
    # p1-p3 agree on t_z to about a millimetre; the anchor p0 sits ~8 mm below them.
    assert np.ptp(t_z[1:]) < 1.5e-3
    assert t_z[1:].mean() - t_z[0] > 7e-3
    # Exactly one entry, freed, lets the other 23 fit: p0's camera z, which must then print as 2.05.
    (fix,) = rigid["single_entry_fixes"]
    assert (fix["frame"], fix["point"], fix["axis"], fix["printed"]) == ("camera", "p0", "z", "2.04")
    assert fix["rest_half_units"] < 0.5
    assert 2.045 < fix["smallest_value_m"] < fix["best_fit_value_m"] < 2.055
    assert fix["smallest_value_printed"] == "2.05"
    assert np.ptp(fix["per_point_t_z_m_best_fit"]) < 1.5e-3
    assert abs(fix["eq47_t_z_best_fit_m"] - 4.58) < 5e-3  # the printed eq. 47 t_z, to its own rounding


def test_a_rigid_table_rounded_like_table2_passes():
    base, cam = table2_points()
    half_base, half_cam = t2._half_units(t2.TABLE2_BASE), t2._half_units(t2.TABLE2_CAM)
    T = estimate_regression(base, cam).T_cam_base
    R = t2.nearest_rotation(T[:3, :3])
    exact = base @ R.T + T[:3, 3]
    rounded = np.round(exact / (2 * half_cam)) * (2 * half_cam)  # each entry to the digits Table-2 prints
    fit = t2.rigid_fit(base, rounded, half_base, half_cam)
    assert fit["k"] <= 1.0 + 1e-9
    # ...and moving one camera z by 8 mm (16 of its half-units) breaks it, and the analysis names that entry.
    rounded[1, 2] += 8e-3
    assert t2.rigid_fit(base, rounded, half_base, half_cam)["k"] > 1.0
    freed = half_cam.copy()
    freed[1, 2] = t2.FREED
    assert t2.rigid_fit(base, rounded, half_base, freed)["k"] <= 1.0 + 1e-9
