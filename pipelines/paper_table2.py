"""`graspdemo paper --table2`: the paper's eqs. 44-47 recomputed from its Table-2 points.

The paper prints its inputs and results to 3-4 significant digits, so agreement can only be
judged against what that rounding allows: for every printed output element the tolerance is
the first-order worst case of the inputs' half-units propagated through the regression, plus
half a unit of the output's own last printed digit.
"""

from __future__ import annotations

import json
from decimal import Decimal

import numpy as np

from app.calibration import estimate_regression, paper_metric
from app.calibration.regression import regression_axes
from app.paper import PAPER_REPORTED_METRIC, TABLE2_BASE, TABLE2_CAM
from app.paper import TABLE2_RESULTS as PAPER

LABELS = {
    "eq44_X": "eq. 44  X (rows b u, b g, b e) [m]",
    "eq44_Yx": "eq. 44  Y_x [m]",
    "eq45_Yy": "eq. 45  Y_y [m]",
    "eq46_i_r": "eq. 46  b i_r",
    "eq46_j_r": "eq. 46  b j_r",
    "eq47_T_cam_base": "eq. 47  aTb (rows 1-3)",
}


def _values(strings) -> np.ndarray:
    return (
        np.array([[float(s) for s in row] for row in strings])
        if isinstance(strings[0], list)
        else (np.array([float(s) for s in strings]))
    )


def _half_units(strings) -> np.ndarray:
    """Half a unit in the last printed digit of each number, same shape as ``strings``."""

    def half(s: str) -> float:
        return 0.5 * 10.0 ** Decimal(s).as_tuple().exponent

    if isinstance(strings[0], list):
        return np.array([[half(s) for s in row] for row in strings])
    return np.array([half(s) for s in strings])


def compute(points_base: np.ndarray, points_cam: np.ndarray) -> dict[str, np.ndarray]:
    """Eqs. 44-47 from four (4, 3) point rows [m], keyed like PAPER."""
    X, Y, i_r, j_r = regression_axes(points_base, points_cam)
    T = estimate_regression(points_base, points_cam).T_cam_base
    return {
        "eq44_X": X,
        "eq44_Yx": Y[:, 0],
        "eq45_Yy": Y[:, 1],
        "eq46_i_r": i_r,
        "eq46_j_r": j_r,
        "eq47_T_cam_base": T[:3],
    }


def rounding_tolerances(points_base: np.ndarray, points_cam: np.ndarray) -> dict[str, np.ndarray]:
    """Per-element tolerance: |d output / d input| . input half-units (summed) + output half-unit."""
    inputs = np.concatenate([points_base.ravel(), points_cam.ravel()])
    steps = np.concatenate([_half_units(TABLE2_BASE).ravel(), _half_units(TABLE2_CAM).ravel()])
    spread = {key: np.zeros_like(value) for key, value in compute(points_base, points_cam).items()}
    for k, h in enumerate(steps):
        outs = []
        for sign in (1.0, -1.0):
            x = inputs.copy()
            x[k] += sign * h
            outs.append(compute(x[:12].reshape(4, 3), x[12:].reshape(4, 3)))
        for key in spread:
            # Central difference over +-h is the linear change for a half-unit input error.
            spread[key] += np.abs(outs[0][key] - outs[1][key]) / 2.0
    return {key: spread[key] + _half_units(PAPER[key]) for key in spread}


def table2_report() -> dict:
    """Computed eqs. 44-47 beside the paper's, with differences and rounding tolerances."""
    base, cam = _values(TABLE2_BASE), _values(TABLE2_CAM)
    computed = compute(base, cam)
    tolerance = rounding_tolerances(base, cam)
    report = {"equations": {}}
    for key, value in computed.items():
        paper = _values(PAPER[key])
        diff = np.abs(value - paper)
        report["equations"][key] = {
            "label": LABELS[key],
            "computed": value.tolist(),
            "paper": paper.tolist(),
            "abs_diff": diff.tolist(),
            "tolerance": tolerance[key].tolist(),
            "max_abs_diff": float(diff.max()),
            "within_rounding": bool(np.all(diff <= tolerance[key])),
            "outside_rounding": [list(map(int, ix)) for ix in np.argwhere(diff > tolerance[key])],
        }
    T_paper = np.vstack([_values(PAPER["eq47_T_cam_base"]), [0.0, 0.0, 0.0, 1.0]])
    T_ours = np.vstack([computed["eq47_T_cam_base"], [0.0, 0.0, 0.0, 1.0]])
    report["paper_metric_vs_eq47"] = paper_metric(T_ours, T_paper)
    report["paper_reported_metric_vs_simulator"] = PAPER_REPORTED_METRIC
    report["eq47_within_rounding"] = report["equations"]["eq47_T_cam_base"]["within_rounding"]
    return report


def _rows(matrix) -> list[str]:
    arr = np.atleast_2d(np.asarray(matrix))
    if arr.shape[0] == 1:
        arr = arr.T  # print vectors as columns, as the paper does
    return ["  ".join(f"{v:>12.6g}" for v in row) for row in arr]


def run_table2(as_json: bool = False) -> dict:
    """Print eqs. 44-47 computed from Table-2 beside the paper's values; returns the report."""
    report = table2_report()
    if as_json:
        print(json.dumps(report, indent=2))
        return report
    print("Paper Table-2 -> eqs. 44-47 (regression anchored on p0, eqs. 14-25)")
    for entry in report["equations"].values():
        ok = "yes" if entry["within_rounding"] else "NO"
        worst = np.max(np.asarray(entry["abs_diff"]) / np.asarray(entry["tolerance"]))
        print(
            f"\n{entry['label']}   max |diff| {entry['max_abs_diff']:.2e}, within rounding: {ok}"
            f" (worst diff/tolerance {worst:.2f})"
        )
        ours, paper = _rows(entry["computed"]), _rows(entry["paper"])
        print(f"  {'computed':<{len(ours[0])}}  |  paper")
        for a, b in zip(ours, paper):
            print(f"  {a}  |  {b}")
        for ix in entry["outside_rounding"]:
            c, p = np.asarray(entry["computed"])[tuple(ix)], np.asarray(entry["paper"])[tuple(ix)]
            print(
                f"  element {tuple(ix)}: computed {c:.6g} vs printed {p:.6g}, beyond what the rounding allows"
            )
    print(
        f"\npaper metric (norm of eq. 38 without its last element), computed vs eq. 47: "
        f"{report['paper_metric_vs_eq47']:.3e}"
    )
    print(
        f"paper reports {PAPER_REPORTED_METRIC:.3e} against its simulator's matrix (not printed); "
        "the gap here is the 3-4 digit rounding of Table-2 and eq. 47"
    )
    return report
