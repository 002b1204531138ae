"""Calibration sanity, in one place: is a fitted camera <- robot transform plausible for a cell?

An estimator fits whatever numbers it is given; pairs in millimetres fit "perfectly" with the
camera kilometres away. :func:`check_calibration` looks at the result and its input pairs and
returns a :class:`SanityReport` whose issues either refuse the calibration or warn about it.
``graspdemo calibrate`` refuses (exit 2) on any refusal and prints the warnings; a reader of a
calibration file calls :func:`check_record`.

Checks and thresholds (lengths in [m], residuals in [mm]):

=================  =====================================================  ======================
check              refuses when                                           warns when
=================  =====================================================  ======================
finite             T_cam_base has NaN/inf, or its rotation is singular     -
units              any point coordinate > UNITS_MAX_COORDINATE_M (20 m)    -
scale              one point set spreads > SCALE_REFUSE_RATIO (10x) more   > SCALE_WARN_RATIO
                   than the other (a rigid map preserves distances)        (1.25x)
camera_distance    camera > CAMERA_REFUSE_DISTANCE_M (10 m) from the       > CAMERA_WARN_DISTANCE_M
                   centroid of the robot points                            (5 m)
residual_rms       rms of the used pairs > RMS_REFUSE_RATIO (1.0) x the    > RMS_WARN_RATIO (0.5)
                   inlier threshold (default 10 mm)                        x the threshold
inliers            -                                                       fewer than half of the
                                                                           pairs used
behind_camera      -                                                       most camera points have
                                                                           z <= 0 (OpenCV axes)
=================  =====================================================  ======================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.calibration.ransac import DEFAULT_THRESHOLD_MM
from app.calibration.result import point_residuals_mm

UNITS_MAX_COORDINATE_M = 20.0  # no camera cell is 20 m across; 20 "m" is 20 mm in millimetres
SCALE_REFUSE_RATIO = 10.0
SCALE_WARN_RATIO = 1.25
CAMERA_REFUSE_DISTANCE_M = 10.0
CAMERA_WARN_DISTANCE_M = 5.0
RMS_REFUSE_RATIO = 1.0
RMS_WARN_RATIO = 0.5
MIN_INLIER_FRACTION = 0.5

REFUSE = "refuse"
WARN = "warn"


@dataclass(frozen=True)
class SanityIssue:
    """One finding: severity REFUSE or WARN, the check's name, a one-line message with the fix."""

    severity: str
    check: str
    message: str


@dataclass(frozen=True)
class SanityReport:
    """Every finding of :func:`check_calibration`, plus the figures they were judged on."""

    issues: tuple[SanityIssue, ...]
    camera_distance_m: float  # camera origin to the centroid of the robot points [m]
    rms_mm: float  # residual rms over the pairs used [mm] (nan when not known)

    @property
    def refusals(self) -> list[SanityIssue]:
        return [i for i in self.issues if i.severity == REFUSE]

    @property
    def warnings(self) -> list[SanityIssue]:
        return [i for i in self.issues if i.severity == WARN]

    @property
    def ok(self) -> bool:
        """True when nothing refuses the calibration (warnings may remain)."""
        return not self.refusals

    def raise_if_refused(self, source: str = "calibration") -> None:
        """ValueError with the first refusal (and how many more) as one line, if any."""
        refusals = self.refusals
        if refusals:
            more = f" (and {len(refusals) - 1} more refusal(s))" if len(refusals) > 1 else ""
            raise ValueError(f"{source}: implausible calibration: {refusals[0].message}{more}")


def _spread(points: np.ndarray) -> float:
    """RMS distance [m] of the points from their centroid."""
    return float(np.sqrt(np.mean(np.sum((points - points.mean(axis=0)) ** 2, axis=1))))


def _units_issue(points: np.ndarray, name: str) -> SanityIssue | None:
    largest = float(np.abs(points).max())
    if largest > UNITS_MAX_COORDINATE_M:
        return SanityIssue(
            REFUSE, "units",
            f"{name} look like millimetres (largest |coordinate| {largest:.4g}, above "
            f"{UNITS_MAX_COORDINATE_M:g} m); pair files are in metres: divide every coordinate by 1000",
        )
    return None


def check_calibration(T_cam_base, points_base, points_cam=None, *, residuals_mm=None, inliers=None,
                      threshold_mm: float | None = None) -> SanityReport:
    """Judge a fitted T_cam_base (4, 4) against its pairs; never raises for implausible numbers.

    points_base (N, 3) [m], points_cam (N, 3) [m] or None (DLT); residuals_mm (N,) [mm], default
    recomputed from the points; inliers (N,) bool, the pairs the fit used (default all);
    threshold_mm: the inlier distance the residuals are judged against (default 10 mm, the
    umeyama-ransac default). Raises ValueError only for arrays of the wrong shape.
    """
    T = np.asarray(T_cam_base, dtype=float)
    base = np.asarray(points_base, dtype=float)
    cam = None if points_cam is None else np.asarray(points_cam, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"T_cam_base: expected a 4x4 matrix, got shape {T.shape}")
    if base.ndim != 2 or base.shape[1] != 3 or base.shape[0] == 0:
        raise ValueError(f"points_base: expected an (N, 3) array, got shape {base.shape}")
    if cam is not None and cam.shape != base.shape:
        raise ValueError(f"points_cam: expected shape {base.shape}, got {cam.shape}")
    threshold_mm = DEFAULT_THRESHOLD_MM if threshold_mm is None else float(threshold_mm)
    issues: list[SanityIssue] = []

    if not np.all(np.isfinite(T)) or abs(np.linalg.det(T[:3, :3])) < 1e-9:
        issues.append(SanityIssue(REFUSE, "finite", "T_cam_base is not finite or its rotation block is singular"))
        return SanityReport(tuple(issues), float("nan"), float("nan"))

    for points, name in ((base, "robot points"), (cam, "camera points")):
        if points is not None and (issue := _units_issue(points, name)) is not None:
            issues.append(issue)

    if cam is not None and base.shape[0] >= 2:
        s_base, s_cam = _spread(base), _spread(cam)
        if min(s_base, s_cam) > 0:
            ratio = max(s_base, s_cam) / min(s_base, s_cam)
            wider = "camera points" if s_cam > s_base else "robot points"
            text = (f"the {wider} spread {ratio:.3g}x wider than the others, but a rigid transform "
                    "keeps distances")
            if ratio > SCALE_REFUSE_RATIO:
                issues.append(SanityIssue(REFUSE, "scale", f"{text}: one set looks like millimetres "
                                          "(pair files are in metres)"))
            elif ratio > SCALE_WARN_RATIO:
                issues.append(SanityIssue(WARN, "scale", f"{text}: check the units and that the pairs match"))

    R, t = T[:3, :3], T[:3, 3]
    camera_in_base = -np.linalg.solve(R, t)  # the camera origin in the robot-base frame
    distance = float(np.linalg.norm(camera_in_base - base.mean(axis=0)))
    where = f"the camera is {distance:.4g} m from the centroid of the robot points"
    if distance > CAMERA_REFUSE_DISTANCE_M:
        issues.append(SanityIssue(REFUSE, "camera_distance", f"{where} (limit {CAMERA_REFUSE_DISTANCE_M:g} m); "
                                  "check the units (metres) and the pairing"))
    elif distance > CAMERA_WARN_DISTANCE_M:
        issues.append(SanityIssue(WARN, "camera_distance", f"{where} (more than {CAMERA_WARN_DISTANCE_M:g} m)"))

    if residuals_mm is None:
        residuals = point_residuals_mm(T, base, cam) if cam is not None else None
    else:
        residuals = np.asarray(residuals_mm, dtype=float)
        if residuals.shape != (base.shape[0],):
            raise ValueError(f"residuals_mm: expected shape ({base.shape[0]},), got {residuals.shape}")
    used = np.ones(base.shape[0], bool) if inliers is None else np.asarray(inliers, bool)
    if used.shape != (base.shape[0],):
        raise ValueError(f"inliers: expected shape ({base.shape[0]},), got {used.shape}")
    rms = float("nan")
    if residuals is not None and used.any():
        rms = float(np.sqrt(np.mean(residuals[used] ** 2)))
        text = f"residual rms {rms:.4g} mm over the pairs used"
        if not np.isfinite(rms) or rms > RMS_REFUSE_RATIO * threshold_mm:
            issues.append(SanityIssue(REFUSE, "residual_rms", f"{text} is above the inlier threshold "
                                      f"{threshold_mm:g} mm; check the pairing and the units"))
        elif rms > RMS_WARN_RATIO * threshold_mm:
            issues.append(SanityIssue(WARN, "residual_rms", f"{text} is more than {RMS_WARN_RATIO:g} x the "
                                      f"inlier threshold {threshold_mm:g} mm"))
    if used.mean() < MIN_INLIER_FRACTION:
        issues.append(SanityIssue(WARN, "inliers", f"only {int(used.sum())} of {used.size} pairs agree with the "
                                  "fit; the others were dropped as outliers"))
    if cam is not None and np.mean(cam[:, 2] <= 0.0) > 0.5:
        issues.append(SanityIssue(WARN, "behind_camera", "most camera points have z <= 0, behind the camera "
                                  "in OpenCV axes (x right, y down, z forward)"))
    return SanityReport(tuple(issues), distance, rms)


def check_record(record) -> SanityReport:
    """:func:`check_calibration` for a calibration file read back by ``read_calibration``."""
    return check_calibration(record.T_cam_base, record.points_base, record.points_cam,
                             residuals_mm=record.residuals_mm, inliers=record.inliers,
                             threshold_mm=record.threshold_mm)
