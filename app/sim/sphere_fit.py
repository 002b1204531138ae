"""Finding the calibration sphere in an RGB-D frame: colour mask (OpenCV) and a known-radius fit.

Pure numpy and OpenCV; nothing here talks to the simulator, so it runs on real camera frames too.

1. ``sphere_mask``: HSV colour threshold, morphological opening and closing, the largest connected
   component, then an erosion that drops the anti-aliased rim (rim pixels mix the sphere's colour
   with the background and their depth may belong to either).
2. ``fit_sphere_centre``: the centre c minimising sum (|p_i - c| - r)^2 over the back-projected
   depth pixels p_i, with the radius r known. A cap seen from one side fixes c well: each point
   lies at distance r from c, and the cap's curvature places c behind it. Gauss-Newton, bounded
   iterations, with one pass of outlier rejection.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.sim.pinhole import depth_points, project

MAX_FIT_ITERATIONS = 50
FIT_STEP_TOLERANCE_M = 1e-10
OUTLIER_SIGMAS = 4.0  # points whose residual exceeds this many robust sigmas are dropped once
MIN_FIT_POINTS = 20


@dataclass(frozen=True)
class HueBand:
    """An HSV band in OpenCV's units: hue 0..180, saturation and value 0..255."""

    hue_low: int
    hue_high: int
    saturation_min: int = 120
    value_min: int = 40


@dataclass(frozen=True)
class SphereDetection:
    """One detected sphere.

    centre_cam_m: (3,) fitted centre in the camera frame [m]; pixel: (2,) its projection [px];
    mask: (H, W) bool pixels used; n_points: how many; rms_residual_m: fit rms [m]; found: False
    when too few pixels matched (then centre_cam_m is NaN).
    """

    found: bool
    centre_cam_m: np.ndarray
    pixel: np.ndarray
    mask: np.ndarray
    n_points: int
    rms_residual_m: float


def hue_band_for(rgb: tuple[float, float, float], hue_tolerance: int = 10) -> HueBand:
    """The HueBand around a colour given as rgb in [0, 1]."""
    import cv2

    pixel = np.uint8([[[round(255 * c) for c in rgb]]])
    hue = int(cv2.cvtColor(pixel, cv2.COLOR_RGB2HSV)[0, 0, 0])
    return HueBand(hue - hue_tolerance, hue + hue_tolerance)


def sphere_mask(rgb: np.ndarray, band: HueBand, erode_px: int = 2) -> np.ndarray:
    """(H, W) bool mask of the largest blob in ``band`` of an (H, W, 3) uint8 RGB image."""
    import cv2

    hsv = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV)
    h, s, v = hsv[..., 0].astype(int), hsv[..., 1], hsv[..., 2]
    hue_ok = (h >= band.hue_low % 180) & (h <= band.hue_high % 180)
    if band.hue_low < 0 or band.hue_high >= 180:  # band wraps around red
        hue_ok = (h >= band.hue_low % 180) | (h <= band.hue_high % 180)
    raw = (hue_ok & (s >= band.saturation_min) & (v >= band.value_min)).astype(np.uint8)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    raw = cv2.morphologyEx(raw, cv2.MORPH_OPEN, kernel)
    raw = cv2.morphologyEx(raw, cv2.MORPH_CLOSE, kernel)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(raw, connectivity=8)
    if count <= 1:
        return np.zeros(raw.shape, dtype=bool)
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    blob = (labels == largest).astype(np.uint8)
    if erode_px > 0:
        blob = cv2.erode(blob, kernel, iterations=int(erode_px))
    return blob.astype(bool)


def _gauss_newton(points: np.ndarray, radius_m: float, centre: np.ndarray) -> np.ndarray:
    for _ in range(MAX_FIT_ITERATIONS):
        diff = points - centre
        dist = np.linalg.norm(diff, axis=1)
        residual = dist - radius_m
        J = -diff / dist[:, None]
        step, *_ = np.linalg.lstsq(J, -residual, rcond=None)
        centre = centre + step
        if np.linalg.norm(step) < FIT_STEP_TOLERANCE_M:
            break
    return centre


def fit_sphere_centre(points_cam: np.ndarray, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Centre (3,) [m] of a sphere of known radius through surface points (N, 3) [m] seen from the
    camera at the origin; returns (centre, per-point residual (N,) [m], NaN for dropped points)."""
    P = np.asarray(points_cam, dtype=float)
    if P.shape[0] < MIN_FIT_POINTS:
        raise ValueError(f"sphere fit: {P.shape[0]} points; expected at least {MIN_FIT_POINTS}")
    mean = P.mean(axis=0)
    centre = _gauss_newton(P, radius_m, mean + radius_m * mean / np.linalg.norm(mean))
    residual = np.linalg.norm(P - centre, axis=1) - radius_m
    sigma = 1.4826 * np.median(np.abs(residual - np.median(residual)))
    keep = np.abs(residual) <= max(OUTLIER_SIGMAS * sigma, 1e-9)
    if MIN_FIT_POINTS <= keep.sum() < P.shape[0]:
        centre = _gauss_newton(P[keep], radius_m, centre)
        residual = np.linalg.norm(P - centre, axis=1) - radius_m
        residual[~keep] = np.nan
    return centre, residual


def detect_sphere(rgb: np.ndarray, depth_m: np.ndarray, K: np.ndarray, radius_m: float, band: HueBand,
                  erode_px: int = 2) -> SphereDetection:
    """Find the sphere of colour ``band`` and radius ``radius_m`` [m] in one RGB-D frame."""
    mask = sphere_mask(rgb, band, erode_px=erode_px)
    n = int(mask.sum())
    if n < MIN_FIT_POINTS:
        nan = np.full(3, np.nan)
        return SphereDetection(False, nan, np.full(2, np.nan), mask, n, float("nan"))
    centre, residual = fit_sphere_centre(depth_points(K, depth_m, mask), radius_m)
    pixel = project(K, centre[None])[0][0]
    used = np.isfinite(residual)
    rms = float(np.sqrt(np.mean(residual[used] ** 2)))
    return SphereDetection(True, centre, pixel, mask, int(used.sum()), rms)
