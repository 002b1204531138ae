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
import math
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from app.calibration.pairs_io import PAIR_KEYS, PairSet, load_json
from app.calibration.result import Calibration
from app.io_paths import atomic_write_text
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
    inliers: np.ndarray | None = None  # (N,) bool, the pairs the fit used; None: all
    threshold_mm: float | None = None  # the inlier threshold it was fitted with, when recorded

    @property
    def points_base(self) -> np.ndarray:
        """(N, 3) robot-base points [m] of the recorded pairs."""
        return np.array([p["robot"] for p in self.points], dtype=float).reshape(-1, 3)

    @property
    def points_cam(self) -> np.ndarray | None:
        """(N, 3) camera points [m] of the recorded pairs, or None when they have none (DLT)."""
        if not self.points or any("camera" not in p for p in self.points):
            return None
        return np.array([p["camera"] for p in self.points], dtype=float).reshape(-1, 3)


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
    """Write the calibration file atomically (parent folders are created); returns the path written."""
    text = json.dumps(calibration_to_json(calibration, pairs, options=options), indent=2) + "\n"
    return atomic_write_text(path, text)


def _numbers(value, path: Path, key: str, what: str) -> np.ndarray:
    """``value`` as a float array; ValueError naming the key unless it is all plain numbers."""
    def plain(v):
        return isinstance(v, int | float) and not isinstance(v, bool)

    def walk(v, depth=0):
        if isinstance(v, list) and depth < 3:
            return all(walk(x, depth + 1) for x in v)
        return plain(v)

    if not walk(value):
        raise ValueError(f"{path}: {key} must be {what} of numbers")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{path}: {key} must be {what} of numbers") from None
    return arr


def _matrix(data: dict, key: str, path: Path) -> np.ndarray:
    T = _numbers(data[key], path, key, "a 4x4 list")
    if T.shape != (4, 4):
        raise ValueError(f"{path}: {key} must be a 4x4 matrix, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        rows = sorted({int(r) for r in np.argwhere(~np.isfinite(T))[:, 0]})
        raise ValueError(f"{path}: {key} has non-finite values (NaN or inf) in row(s) {rows}")
    if not np.allclose(T[3], [0, 0, 0, 1]):
        raise ValueError(f"{path}: {key} last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    return T


def _check_points(points, path: Path) -> None:
    if not isinstance(points, list) or not points:
        raise ValueError(f"{path}: points must be a non-empty list of pairs")
    for i, pair in enumerate(points):
        if not isinstance(pair, dict) or "robot" not in pair:
            raise ValueError(f"{path}: points[{i}] must be an object with 'robot' [x, y, z]")
        for kind, width in PAIR_KEYS.items():
            v = pair.get(kind, [0.0] * width)
            if not isinstance(v, list) or len(v) != width or not all(_finite_number(x) for x in v):
                raise ValueError(f"{path}: points[{i}].{kind} must be a list of {width} finite numbers")


def _finite_number(value) -> bool:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def read_calibration(path=DEFAULT_PATH) -> CalibrationRecord:
    """Read and check a calibration file; raises ValueError naming the missing or bad key."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(
            f"{path}: no calibration file (run `graspdemo calibrate --points FILE --out {path}`)"
            if not path.exists() else f"{path}: not a file"
        )
    data = load_json(path)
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
    with np.errstate(over="ignore", invalid="ignore"):
        err = np.abs(T_base_cam @ T_cam_base - np.eye(4)).max()
    if not err <= INVERSE_ATOL:
        raise ValueError(f"{path}: T_base_cam is not the inverse of T_cam_base (max error {err:.1e})")
    residuals = _numbers(data["residuals_mm"], path, "residuals_mm", "a list")
    points = data["points"]
    _check_points(points, path)
    if residuals.ndim != 1 or residuals.size != len(points):
        raise ValueError(f"{path}: residuals_mm must list one value per entry of points")
    if not np.all(np.isfinite(residuals)):
        raise ValueError(f"{path}: residuals_mm has non-finite values (NaN or inf)")
    inliers = data.get("inliers")
    if inliers is not None:
        if (not isinstance(inliers, list) or len(inliers) != len(points)
                or not all(isinstance(v, bool) for v in inliers)):
            raise ValueError(f"{path}: inliers must list one true/false per entry of points")
        inliers = np.array(inliers, dtype=bool)
    options = data.get("options", {})
    threshold = options.get("threshold_mm") if isinstance(options, dict) else None
    if threshold is not None and (isinstance(threshold, bool) or not isinstance(threshold, int | float)
                                  or not math.isfinite(threshold) or threshold <= 0):
        raise ValueError(f"{path}: options.threshold_mm must be a positive number, got {threshold!r}")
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
        inliers=inliers,
        threshold_mm=None if threshold is None else float(threshold),
    )
