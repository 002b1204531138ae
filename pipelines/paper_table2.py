"""`graspdemo paper --table2`: the paper's eqs. 44-47 recomputed from its Table-2 points.

The paper prints its inputs and results to 3-4 significant digits, so agreement can only be
judged against what that rounding allows: for every printed output element the tolerance is
the first-order worst case of the inputs' half-units propagated through the regression, plus
half a unit of the output's own last printed digit.

Rigid consistency: the table's 24 numbers are measurements of four points in two frames, so a
rigid transform should map every printed base point onto its printed camera point within the
rounding of both. :func:`rigid_consistency` finds the smallest k such that some rigid transform
does so with every entry moved by at most k half-units of its last printed digit (k <= 1: the
table is rigid at its printed precision), the per-point translation a p_k - R b p_k under the
regression's rotation, and, for each single entry, the smallest change that makes the rest fit.
"""

from __future__ import annotations

import json
from decimal import Decimal

import numpy as np
from scipy.optimize import linprog
from scipy.spatial.transform import Rotation

from app.calibration import estimate_regression, paper_metric
from app.calibration.regression import regression_axes
from app.paper import PAPER_REPORTED_METRIC, TABLE2_BASE, TABLE2_CAM
from app.paper import TABLE2_RESULTS as PAPER
from app.spatial import nearest_rotation, skew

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


FREED = np.inf  # the half-unit of an entry whose rounding is lifted
AXES = "xyz"
RELINEARISATIONS = 20  # bound on the linear programmes per fit (3-5 are needed)
ROTATION_STEP_DONE_RAD = 1e-13


def _rigid_lp(points_base, points_cam, half_base, half_cam, R0, target=None):
    """One linear programme about rotation R0 (R = R0 (I + [w]x), exact as w -> 0).

    Variables: w (3), t (3) [m], base corrections d_b (12) [m], k. Camera corrections are
    d_c = R (b + d_b) + t - c (the product [w]x d_b dropped). target None: minimise k subject to
    |d| <= k half-units for every entry. target (frame, point, axis): minimise |d| of that entry
    subject to every other |d| <= its half-unit (k = 1). Returns (w, t, d_b, k, objective).
    """
    n_var = 19  # w, t, d_b, then k (or, with a target, |d| of the target entry)
    rows, rhs = [], []

    def bound(coeffs: np.ndarray, const: float, half: float, is_target: bool) -> None:
        """|coeffs . x + const| <= scale * x[18] + limit, as two rows."""
        if is_target:
            scale, limit = 1.0, 0.0  # |d| <= u, the minimised change
        elif target is None:
            scale, limit = half, 0.0  # |d| <= k half-units
        else:
            scale, limit = 0.0, half  # |d| <= its half-unit
        if not (np.isfinite(scale) and np.isfinite(limit)):
            return  # a freed entry: no bound
        for sign in (1.0, -1.0):
            row = sign * coeffs
            row[18] -= scale
            rows.append(row)
            rhs.append(limit - sign * const)

    for k in range(4):
        b, c = points_base[k], points_cam[k]
        d_rot = -R0 @ skew(b)  # d(R0 (I + [w]x) b) / dw
        for i in range(3):
            coeffs = np.zeros(n_var)
            coeffs[0:3] = d_rot[i]
            coeffs[3 + i] = 1.0
            coeffs[6 + 3 * k:9 + 3 * k] = R0[i]
            bound(coeffs, (R0 @ b - c)[i], half_cam[k, i], target == (1, k, i))
            coeffs = np.zeros(n_var)
            coeffs[6 + 3 * k + i] = 1.0
            bound(coeffs, 0.0, half_base[k, i], target == (0, k, i))
    cost = np.zeros(n_var)
    cost[18] = 1.0
    res = linprog(cost, A_ub=np.array(rows), b_ub=np.array(rhs), bounds=[(None, None)] * 18 + [(0, None)],
                  method="highs")
    if not res.success:
        return None
    x = res.x
    return x[0:3], x[3:6], x[6:18].reshape(4, 3), x[18], res.fun


def rigid_fit(points_base, points_cam, half_base, half_cam, target=None) -> dict | None:
    """Best rigid fit of the table by successive linear programmes (see :func:`_rigid_lp`).

    points, half-units: (4, 3) [m]. target None: the smallest k such that one rigid transform maps
    base + d_b onto cam + d_c with every |d| <= k half-units. target (frame 0 base / 1 camera,
    point, axis): the smallest |change| of that one entry that lets every other entry fit within
    its rounding (None when no change does). Returns {"k" or "change_m", "R", "t", "d_base", "d_cam"}.
    """
    R = nearest_rotation(estimate_regression(points_base, points_cam).T_cam_base[:3, :3])
    for _ in range(RELINEARISATIONS):
        lp = _rigid_lp(points_base, points_cam, half_base, half_cam, R, target)
        if lp is None:
            return None
        w, t, d_base, value, _ = lp
        R = R @ Rotation.from_rotvec(w).as_matrix()
        if np.linalg.norm(w) < ROTATION_STEP_DONE_RAD:
            break
    d_cam = (points_base + d_base) @ R.T + t - points_cam
    out = {"R": R, "t": t, "d_base": d_base, "d_cam": d_cam}
    if target is None:
        out["k"] = float(value)
    else:
        frame, k, i = target
        out["change_m"] = float((d_base if frame == 0 else d_cam)[k, i])
    return out


def _printed_like(value: float, printed: str) -> str:
    """``value`` rounded to the last digit ``printed`` shows."""
    exponent = Decimal(printed).as_tuple().exponent
    return str(Decimal(repr(value)).quantize(Decimal(1).scaleb(exponent)))


def rigid_consistency() -> dict:
    """Is Table-2 one rigid motion at its printed precision? See the module notes."""
    base, cam = _values(TABLE2_BASE), _values(TABLE2_CAM)
    half_base, half_cam = _half_units(TABLE2_BASE), _half_units(TABLE2_CAM)
    R = nearest_rotation(estimate_regression(base, cam).T_cam_base[:3, :3])
    fit = rigid_fit(base, cam, half_base, half_cam)
    T_paper = np.vstack([_values(PAPER["eq47_T_cam_base"]), [0.0, 0.0, 0.0, 1.0]])
    entries = []
    for frame, printed in ((0, TABLE2_BASE), (1, TABLE2_CAM)):
        for k in range(4):
            for i in range(3):
                hb, hc = half_base.copy(), half_cam.copy()
                (hb if frame == 0 else hc)[k, i] = FREED
                freed = rigid_fit(base, cam, hb, hc)
                entry = {"frame": ("base", "camera")[frame], "point": f"p{k}", "axis": AXES[i],
                         "printed": printed[k][i], "rest_half_units": freed["k"]}
                if freed["k"] <= 1.0:
                    smallest = rigid_fit(base, cam, half_base, half_cam, target=(frame, k, i))
                    value = float(printed[k][i]) + smallest["change_m"]
                    best = float(printed[k][i]) + (freed["d_base"] if frame == 0 else freed["d_cam"])[k, i]
                    fixed_base, fixed_cam = base.copy(), cam.copy()
                    (fixed_base if frame == 0 else fixed_cam)[k, i] = best
                    T_fixed = estimate_regression(fixed_base, fixed_cam).T_cam_base
                    entry.update({
                        "smallest_change_m": smallest["change_m"], "smallest_value_m": value,
                        "smallest_value_printed": _printed_like(value, printed[k][i]),
                        "best_fit_value_m": best,
                        "per_point_t_z_m_best_fit": (fixed_cam - fixed_base @ R.T)[:, 2].tolist(),
                        "eq47_t_z_best_fit_m": float(T_fixed[2, 3]),
                        "paper_metric_vs_eq47_best_fit": paper_metric(T_fixed, T_paper),
                    })
                entries.append(entry)
    entries.sort(key=lambda e: e["rest_half_units"])
    return {"rotation": "the regression's (eqs. 46-47), projected onto SO(3)",
            "per_point_t_m": (cam - base @ R.T).tolist(),
            "min_half_units": fit["k"], "rigid_within_rounding": bool(fit["k"] <= 1.0),
            "fit_max_abs_correction_m": float(max(np.abs(fit["d_base"]).max(), np.abs(fit["d_cam"]).max())),
            "single_entry_fixes": [e for e in entries if e["rest_half_units"] <= 1.0],
            "entries_by_rest_half_units": entries}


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
    report["rigid_consistency"] = rigid_consistency()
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
        "the gap here is the 3-4 digit rounding of Table-2 and eq. 47, and in t_z one entry (below)"
    )
    print_rigid_consistency(report["rigid_consistency"])
    return report


def print_rigid_consistency(rigid: dict) -> None:
    print(f"\nIs Table-2 one rigid motion? Per-point translation a p_k - R b p_k [m], R = {rigid['rotation']}:")
    for k, t in enumerate(rigid["per_point_t_m"]):
        print(f"  p{k}: " + "  ".join(f"{v:>10.5f}" for v in t))
    verdict = "yes" if rigid["rigid_within_rounding"] else "no"
    print(f"best rigid fit moves every entry by at most {rigid['min_half_units']:.3f} half-units of its last "
          f"printed digit (rigid at the printed precision: {verdict})")
    if not rigid["single_entry_fixes"]:
        print("no single entry, freed, lets the other 23 fit within their rounding")
    for e in rigid["single_entry_fixes"]:
        t_z = ", ".join(f"{v:.4f}" for v in e["per_point_t_z_m_best_fit"])
        print(f"freeing {e['frame']} {e['point']} {e['axis']} (printed {e['printed']}) brings the other 23 within "
              f"{e['rest_half_units']:.3f} half-units; it needs at least {e['smallest_value_m']:.4f} "
              f"(printed {e['smallest_value_printed']}; change {e['smallest_change_m'] * 1e3:+.1f} mm), best fit "
              f"{e['best_fit_value_m']:.4f}: per-point t_z {t_z}, eq. 47 t_z {e['eq47_t_z_best_fit_m']:.4f} "
              f"(paper metric vs the printed eq. 47 {e['paper_metric_vs_eq47_best_fit']:.1e})")
