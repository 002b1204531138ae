"""Extrinsic camera calibration: camera <- robot-base transforms from paired measurements.

Public surface::

    estimate(points_base, points_cam, method=DEFAULT_METHOD, **options) -> Calibration
    METHODS, DEFAULT_METHOD
    estimate_regression, estimate_umeyama, estimate_umeyama_ransac, estimate_dlt
    translation_error_mm, rotation_error_deg, paper_metric, heldout_errors_mm, orthonormality_error
    read_pairs (pairs_io), write_calibration / read_calibration (calibration_file)
    check_calibration, check_record -> SanityReport (sanity: is a fit plausible for a cell?)

Points are (N, 3) arrays in metres; ``T_cam_base`` maps robot-base points into the camera
frame (the paper's aTb). Pure numpy: nothing here imports a simulator or Open3D.
"""

from __future__ import annotations

from app.calibration.calibration_file import CalibrationRecord, read_calibration, write_calibration
from app.calibration.dlt import estimate_dlt, project
from app.calibration.metrics import (
    heldout_errors_mm,
    orthonormality_error,
    paper_metric,
    rotation_error_deg,
    translation_error_mm,
)
from app.calibration.pairs_io import PairSet, read_pairs
from app.calibration.ransac import estimate_umeyama_ransac
from app.calibration.regression import estimate_regression
from app.calibration.result import Calibration, DLTResult
from app.calibration.sanity import SanityIssue, SanityReport, check_calibration, check_record
from app.calibration.umeyama import estimate_umeyama

# Method name -> the keyword options it accepts (besides the points).
METHODS: dict[str, tuple[str, ...]] = {
    "regression": ("anchor",),
    "regression-orthonormal": ("anchor",),
    "umeyama": (),
    "umeyama-ransac": ("threshold_mm", "rng", "max_iterations"),
    "dlt": ("pixels",),
}
# Chosen from `graspdemo calib-bench` (docs/calib_bench.md): Umeyama's accuracy on clean data,
# unaffected by gross outliers.
DEFAULT_METHOD = "umeyama-ransac"


def check_method(method: str) -> str:
    """Return ``method`` if it names an estimator, else raise ValueError listing the valid names."""
    if method not in METHODS:
        raise ValueError(f"unknown calibration method {method!r}; valid methods: {', '.join(METHODS)}")
    return method


def method_options(method: str, *, anchor: int = 0, threshold_mm: float | None = None, seed: int = 0,
                   pixels=None) -> dict:
    """The keyword options :func:`estimate` takes for ``method``, from the settings a caller has:
    the regressions' anchor pair, RANSAC's inlier threshold [mm] and seed, DLT's pixels (N, 2)."""
    import numpy as np

    check_method(method)
    if method in ("regression", "regression-orthonormal"):
        return {"anchor": anchor}
    if method == "umeyama-ransac":
        return {"threshold_mm": threshold_mm, "rng": np.random.default_rng(seed)}
    if method == "dlt":
        return {"pixels": pixels}
    return {}


def estimate(points_base, points_cam=None, method: str = DEFAULT_METHOD, **options) -> Calibration:
    """Estimate T_cam_base with the named method.

    points_base, points_cam: (N, 3) [m]. For "dlt" pass ``pixels=`` (N, 2) [px] instead of (or
    beside, unused) points_cam. Options per method are listed in METHODS; others raise ValueError.
    """
    check_method(method)
    unknown = sorted(set(options) - set(METHODS[method]))
    if unknown:
        accepted = ", ".join(METHODS[method]) or "none"
        raise ValueError(f"{method}: unknown option(s) {', '.join(unknown)}; accepted: {accepted}")
    if method == "dlt":
        if options.get("pixels") is None:
            raise ValueError("dlt: needs pixel coordinates (pixels=, or a 'pixel' entry in every pair)")
        result = estimate_dlt(points_base, options["pixels"])
        return Calibration(
            method="dlt",
            T_cam_base=result.T_cam_base,
            T_base_cam=result.T_base_cam,
            residuals_mm=result.residuals_mm,
            dlt=result,
        )
    if points_cam is None:
        raise ValueError(
            f"{method}: needs camera-frame points (points_cam, or a 'camera' entry in every pair)"
        )
    if method == "regression":
        return estimate_regression(points_base, points_cam, **options)
    if method == "regression-orthonormal":
        return estimate_regression(points_base, points_cam, orthonormal=True, **options)
    if method == "umeyama":
        return estimate_umeyama(points_base, points_cam)
    return estimate_umeyama_ransac(points_base, points_cam, **options)


__all__ = [
    "DEFAULT_METHOD",
    "METHODS",
    "Calibration",
    "CalibrationRecord",
    "DLTResult",
    "PairSet",
    "SanityIssue",
    "SanityReport",
    "check_calibration",
    "check_record",
    "check_method",
    "estimate",
    "estimate_dlt",
    "estimate_regression",
    "estimate_umeyama",
    "estimate_umeyama_ransac",
    "heldout_errors_mm",
    "orthonormality_error",
    "paper_metric",
    "project",
    "read_calibration",
    "read_pairs",
    "rotation_error_deg",
    "translation_error_mm",
    "write_calibration",
]
