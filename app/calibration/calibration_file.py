"""The calibration file: what `graspdemo calibrate` writes and the rest of the application reads.

A JSON object (layout documented in docs/calibration.md)::

    format        "graspdemo-calibration"     version   1
    method        estimator name              created_utc  ISO 8601, e.g. "2025-01-31T12:00:00Z"
    T_cam_base    4x4 nested list, robot-base points [m] -> camera frame (the paper's aTb)
    T_base_cam    4x4 nested list, its inverse
    residuals_mm  per-pair residual [mm]      inliers   per-pair bool (robust methods)
    rms_mm, max_mm  over the inliers          rigid     rotation block orthonormal
    points        the input pairs, [{"robot": [..], "camera": [..], "pixel": [..]}, ...]
    options       estimator options used      source    the pair file it came from
    dlt           only for method "dlt": K, reprojection_error_px, rms_reprojection_px
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from app.calibration.pairs_io import PairSet
from app.calibration.result import Calibration
from app.paths import REPO_ROOT

FORMAT = "graspdemo-calibration"
VERSION = 1
DEFAULT_PATH = REPO_ROOT / "out" / "calibration.json"
REQUIRED_KEYS = ("method", "T_cam_base", "T_base_cam", "residuals_mm", "created_utc", "points")
INVERSE_ATOL = 1e-6  # |T_base_cam T_cam_base - I| accepted when reading


@dataclass(frozen=True)
class CalibrationRecord:
    """A calibration file as read back: T_cam_base, T_base_cam (4, 4); residuals_mm (N,) [mm]."""

    method: str
    T_cam_base: np.ndarray
    T_base_cam: np.ndarray
    residuals_mm: np.ndarray
    created_utc: str
    points: list[dict]
    rigid: bool
    path: str


def calibration_to_json(calibration: Calibration, pairs: PairSet, *, options: dict | None = None) -> dict:
    """The file's JSON object for ``calibration`` fitted to ``pairs``."""
    data = {
        "format": FORMAT,
        "version": VERSION,
        "method": calibration.method,
        "created_utc": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "T_cam_base": calibration.T_cam_base.tolist(),
        "T_base_cam": calibration.T_base_cam.tolist(),
        "residuals_mm": calibration.residuals_mm.tolist(),
        "inliers": calibration.inliers.tolist(),
        "rms_mm": calibration.rms_mm,
        "max_mm": calibration.max_mm,
        "rigid": calibration.rigid,
        "points": pairs.to_json(),
        "options": {k: v for k, v in (options or {}).items() if isinstance(v, int | float | str | bool)},
        "source": pairs.source,
    }
    if calibration.dlt is not None:
        data["dlt"] = {
            "K": calibration.dlt.K.tolist(),
            "reprojection_error_px": calibration.dlt.reprojection_error_px.tolist(),
            "rms_reprojection_px": calibration.dlt.rms_reprojection_px,
        }
    return data


def write_calibration(path, calibration: Calibration, pairs: PairSet, *, options: dict | None = None) -> Path:
    """Write the calibration file (parent folders are created); returns the path written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(calibration_to_json(calibration, pairs, options=options), indent=2) + "\n")
    return path


def _matrix(data: dict, key: str, path: Path) -> np.ndarray:
    try:
        T = np.asarray(data[key], dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{path}: {key} must be a 4x4 list of numbers") from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"{path}: {key} must be a finite 4x4 matrix, got shape {T.shape}")
    if not np.allclose(T[3], [0, 0, 0, 1]):
        raise ValueError(f"{path}: {key} last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    return T


def read_calibration(path=DEFAULT_PATH) -> CalibrationRecord:
    """Read and check a calibration file; raises ValueError naming the missing or bad key."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(
            f"{path}: no calibration file (run `graspdemo calibrate --points FILE --out {path}`)"
        )
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object")
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        raise ValueError(f"{path}: missing key(s) {', '.join(missing)}; required: {', '.join(REQUIRED_KEYS)}")
    if data.get("format", FORMAT) != FORMAT or data.get("version", VERSION) != VERSION:
        raise ValueError(
            f"{path}: expected format {FORMAT!r} version {VERSION}, "
            f"got {data.get('format')!r} {data.get('version')}"
        )
    T_cam_base = _matrix(data, "T_cam_base", path)
    T_base_cam = _matrix(data, "T_base_cam", path)
    err = np.abs(T_base_cam @ T_cam_base - np.eye(4)).max()
    if err > INVERSE_ATOL:
        raise ValueError(f"{path}: T_base_cam is not the inverse of T_cam_base (max error {err:.1e})")
    residuals = np.asarray(data["residuals_mm"], dtype=float)
    points = data["points"]
    if residuals.ndim != 1 or not isinstance(points, list) or residuals.size != len(points):
        raise ValueError(f"{path}: residuals_mm must list one value per entry of points")
    R = T_cam_base[:3, :3]
    rigid = bool(np.abs(R.T @ R - np.eye(3)).max() < INVERSE_ATOL and np.linalg.det(R) > 0)
    return CalibrationRecord(
        method=str(data["method"]),
        T_cam_base=T_cam_base,
        T_base_cam=T_base_cam,
        residuals_mm=residuals,
        created_utc=str(data["created_utc"]),
        points=points,
        rigid=rigid,
        path=str(path),
    )
