"""Input checks shared by every estimator, so each rejection reads the same way.

All point arrays are (N, 3) in metres, pixel arrays (N, 2) in [px].
"""

from __future__ import annotations

import numpy as np

# Relative spread below which a point set counts as collinear / coplanar: a set thinner than
# 1 um per metre of extent carries no usable information in that direction.
DEGENERACY_RTOL = 1e-6


def as_array(values, name: str, width: int) -> np.ndarray:
    """Return ``values`` as a float (N, width) array, raising ValueError naming ``name`` otherwise."""
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected an (N, {width}) array of numbers ({exc})") from None
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"{name}: expected an (N, {width}) array, got shape {arr.shape}")
    bad = ~np.all(np.isfinite(arr), axis=1)
    if bad.any():
        rows = np.flatnonzero(bad).tolist()
        raise ValueError(f"{name}: non-finite values (NaN or inf) in row(s) {rows}")
    return arr


def spread_ratios(points: np.ndarray) -> np.ndarray:
    """Singular values of the centred (N, 3) points divided by the largest one, shape (3,).

    Index 1 near zero means collinear, index 2 near zero means coplanar.
    """
    centred = points - points.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    s = np.concatenate([s, np.zeros(3 - s.size)])
    if s[0] == 0.0:
        return np.zeros(3)
    return s / s[0]


def check_geometry(points: np.ndarray, name: str, method: str, *, allow_coplanar: bool) -> None:
    """Raise ValueError when ``points`` (N, 3) are coincident, collinear or (if not allowed) coplanar."""
    ratios = spread_ratios(points)
    if ratios[0] == 0.0:
        raise ValueError(f"{method}: {name} are all the same point; the pairs must span a volume")
    if ratios[1] < DEGENERACY_RTOL:
        raise ValueError(
            f"{method}: {name} are collinear (spread ratio {ratios[1]:.1e} < {DEGENERACY_RTOL:g}); "
            "a rotation about that line is undetermined"
        )
    if not allow_coplanar and ratios[2] < DEGENERACY_RTOL:
        raise ValueError(
            f"{method}: {name} are coplanar (spread ratio {ratios[2]:.1e} < {DEGENERACY_RTOL:g}); "
            f"{method} needs points that span three dimensions"
        )


def check_pairs(
    points_base,
    points_other,
    method: str,
    *,
    min_points: int,
    allow_coplanar: bool,
    other_name: str = "points_cam",
    other_width: int = 3,
) -> tuple[np.ndarray, np.ndarray]:
    """Validate paired inputs once for every estimator; returns float arrays.

    ``points_base`` is (N, 3) [m]; ``points_other`` is (N, 3) camera points [m] or (N, 2) pixels.
    Raises ValueError for wrong shapes, different lengths, non-finite values, too few pairs and
    degenerate geometry, naming which.
    """
    base = as_array(points_base, "points_base", 3)
    other = as_array(points_other, other_name, other_width)
    if base.shape[0] != other.shape[0]:
        raise ValueError(
            f"{method}: points_base and {other_name} have different lengths "
            f"({base.shape[0]} vs {other.shape[0]})"
        )
    if base.shape[0] < min_points:
        raise ValueError(f"{method}: needs at least {min_points} point pairs, got {base.shape[0]}")
    check_geometry(base, "points_base", method, allow_coplanar=allow_coplanar)
    if other_width == 3:
        check_geometry(other, other_name, method, allow_coplanar=allow_coplanar)
    return base, other
