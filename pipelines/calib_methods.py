"""The estimators `graspdemo calib-bench` compares, run on one trial, and the errors it measures.

Errors are on T_cam_base: rotation [deg] (geodesic; nearest rotation for the plain regression),
translation [mm], the paper's metric, the median held-out point error [mm] and the rotation
block's distance from orthonormal. OpenCV's estimateAffine3D(force_rotation=True) and Open3D's
point-to-point estimation are the external references.
"""

from __future__ import annotations

import numpy as np

from app.calibration import (
    estimate,
    heldout_errors_mm,
    orthonormality_error,
    paper_metric,
    rotation_error_deg,
    translation_error_mm,
)
from app.calibration.umeyama import fit_rigid

OWN_METHODS = ("regression", "regression-orthonormal", "umeyama", "umeyama-ransac", "dlt")
EXTERNAL_METHODS = ("opencv", "open3d")
ORACLE = "umeyama-oracle"  # Umeyama on the true inliers: the bound for any outlier rejection
LABELS = {
    "opencv": "OpenCV estimateAffine3D",
    "open3d": "Open3D point-to-point",
    ORACLE: "Umeyama on true inliers (oracle)",
}
FIELDS = ("rot_deg", "trans_mm", "paper_metric", "heldout_mm", "orthonormality")
TAIL_PERCENTILE = 95  # the "p95" of each summary


def label(method: str) -> str:
    """The method's name as the tables and the plot show it."""
    return LABELS.get(method, method)


def external_estimators() -> tuple[dict, dict]:
    """The reference implementations that import here, and why the others are missing."""
    found, missing = {}, {}
    try:
        import cv2

        def opencv(base, cam):
            M, _scale = cv2.estimateAffine3D(base, cam, force_rotation=True)
            T = np.eye(4)
            T[:3] = M
            return T

        found["opencv"] = opencv
    except Exception as exc:  # an optional reference: report, do not fail the benchmark
        missing["opencv"] = f"{type(exc).__name__}: {exc}"
    try:
        import open3d as o3d

        estimation = o3d.pipelines.registration.TransformationEstimationPointToPoint(False)

        def open3d(base, cam):
            src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(base))
            dst = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cam))
            pairs = np.repeat(np.arange(len(base), dtype=np.int32)[:, None], 2, axis=1)
            return np.asarray(estimation.compute_transformation(src, dst, o3d.utility.Vector2iVector(pairs)))

        found["open3d"] = open3d
    except Exception as exc:  # an optional reference: report, do not fail the benchmark
        missing["open3d"] = f"{type(exc).__name__}: {exc}"
    return found, missing


def run_method(name: str, trial: dict, externals: dict, rng: np.random.Generator) -> np.ndarray | None:
    """T_cam_base (4, 4) from method ``name`` on ``trial``, or None where the method does not apply."""
    base, cam = trial["points_base"], trial["points_cam"]
    try:
        if name in externals:
            return externals[name](base, cam)
        if name == ORACLE:
            keep = ~trial["is_outlier"]
            return fit_rigid(base[keep], cam[keep])
        if name == "dlt":
            return estimate(base, method="dlt", pixels=trial["pixels"]).T_cam_base
        if name == "umeyama-ransac":
            return estimate(base, cam, method=name, rng=rng).T_cam_base
        return estimate(base, cam, method=name).T_cam_base
    except ValueError:  # e.g. the DLT with fewer than 6 points
        return None


def measure(T_est: np.ndarray | None, trial: dict) -> list[float]:
    """The FIELDS of ``T_est`` against the trial's truth; NaN everywhere when there is no estimate."""
    if T_est is None:
        return [np.nan] * len(FIELDS)
    T_true = trial["T_cam_base"]
    return [
        rotation_error_deg(T_est, T_true),
        translation_error_mm(T_est, T_true),
        paper_metric(T_est, T_true),
        float(np.median(heldout_errors_mm(T_est, trial["held_base"], trial["held_cam"]))),
        orthonormality_error(T_est),
    ]


def summarise(samples: np.ndarray) -> dict:
    """samples (trials, len(FIELDS)) -> median / p95 / max per field (NaN-free trials only)."""
    ok = ~np.isnan(samples[:, 0])
    if not ok.any():
        return {"trials": 0}
    s = samples[ok]
    out = {"trials": int(ok.sum())}
    for k, field in enumerate(FIELDS):
        out[field] = {
            "median": float(np.median(s[:, k])),
            "p95": float(np.percentile(s[:, k], TAIL_PERCENTILE)),
            "max": float(s[:, k].max()),
        }
    return out
