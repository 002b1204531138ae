"""Estimators: exact on noise-free data, robust where promised, degenerate input rejected."""

from __future__ import annotations

import numpy as np
import pytest

from app.calibration import (
    METHODS,
    estimate,
    estimate_dlt,
    estimate_regression,
    estimate_umeyama,
    estimate_umeyama_ransac,
    heldout_errors_mm,
    orthonormality_error,
    paper_metric,
    project,
    rotation_error_deg,
    translation_error_mm,
)
from app.spatial import invert_transform, make_transform, pose_to_transform, rot_z

EXACT_METRIC = 1e-9  # noise-free data: every method within this, paper metric
EXACT_RESIDUAL_MM = 1e-6
EXACT_K_PX = 1e-6
K_TEST = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])
T_TRUE = pose_to_transform([0.12, -0.3, 2.4, 2.0, -0.4, 0.9])


def scene(n: int, seed: int = 0, noise_m: float = 0.0):
    """n robot points in a 1.5 m workspace, their camera points (in front of the camera) and pixels."""
    rng = np.random.default_rng(seed)
    base = rng.uniform([-0.8, -0.8, 0.0], [0.8, 0.8, 1.0], (n, 3))
    cam = base @ T_TRUE[:3, :3].T + T_TRUE[:3, 3]
    assert cam[:, 2].min() > 0.2, "test scene must lie in front of the camera"
    h = cam @ K_TEST.T
    cam = cam + rng.normal(0.0, noise_m, cam.shape)
    return base, cam, h[:, :2] / h[:, 2:3]


def options_for(method: str, pixels) -> dict:
    return {"pixels": pixels} if method == "dlt" else {}


@pytest.mark.parametrize("method", list(METHODS))
@pytest.mark.parametrize("n", [6, 10, 50])
def test_exact_on_noise_free_data(method, n):
    base, cam, px = scene(n, seed=n)
    cal = estimate(base, cam, method=method, **options_for(method, px))
    assert paper_metric(cal.T_cam_base, T_TRUE) < EXACT_METRIC
    assert np.abs(cal.T_base_cam @ cal.T_cam_base - np.eye(4)).max() < 1e-12
    assert cal.residuals_mm.shape == (n,)
    assert cal.residuals_mm.max() < EXACT_RESIDUAL_MM
    assert cal.rigid


def test_regression_minimum_four_points_and_any_anchor():
    base, cam, _ = scene(4, seed=3)
    for anchor in range(4):
        cal = estimate_regression(base, cam, anchor=anchor)
        assert paper_metric(cal.T_cam_base, T_TRUE) < EXACT_METRIC


def test_regression_rests_on_p0():
    base, cam, _ = scene(12, seed=4, noise_m=0.002)
    plain = estimate_regression(base, cam, anchor=5)
    # Eq. 14 puts p0 exactly where the camera measured it, whatever the noise.
    assert plain.residuals_mm[5] < EXACT_RESIDUAL_MM
    assert np.delete(plain.residuals_mm, 5).min() > plain.residuals_mm[5]
    assert not plain.rigid and orthonormality_error(plain.T_cam_base) > 1e-6
    ortho = estimate_regression(base, cam, anchor=5, orthonormal=True)
    assert ortho.rigid and ortho.method == "regression-orthonormal"
    assert ortho.residuals_mm[5] < EXACT_RESIDUAL_MM


def test_umeyama_never_returns_a_reflection():
    base, _, _ = scene(8, seed=5)
    mirrored = base * np.array([1.0, 1.0, -1.0])  # no rotation maps base onto this
    cal = estimate_umeyama(base, mirrored)
    R = cal.T_cam_base[:3, :3]
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    assert cal.rigid


def test_umeyama_accepts_coplanar_points():
    rng = np.random.default_rng(6)
    base = np.column_stack([rng.uniform(-1, 1, (8, 2)), np.zeros(8)])
    cam = base @ T_TRUE[:3, :3].T + T_TRUE[:3, 3]
    assert paper_metric(estimate_umeyama(base, cam).T_cam_base, T_TRUE) < EXACT_METRIC


@pytest.mark.parametrize("n", [12, 40])  # exhaustive triples, then random draws (C(40, 3) > 256)
def test_ransac_rejects_gross_outliers(n):
    base, cam, _ = scene(n, seed=7)
    bad = [1, n // 2, n - 1]
    cam = cam.copy()
    cam[bad] += np.array([0.05, -0.03, 0.04])
    cal = estimate_umeyama_ransac(base, cam, threshold_mm=10.0, rng=np.random.default_rng(1))
    assert paper_metric(cal.T_cam_base, T_TRUE) < EXACT_METRIC
    expected = np.ones(n, bool)
    expected[bad] = False
    np.testing.assert_array_equal(cal.inliers, expected)
    assert cal.residuals_mm[bad].min() > 40.0
    # Plain Umeyama is pulled off by the same outliers: the test data does exercise the rejection.
    assert translation_error_mm(estimate_umeyama(base, cam).T_cam_base, T_TRUE) > 1.0


def test_ransac_same_seed_same_result():
    base, cam, _ = scene(40, seed=8, noise_m=0.001)
    cam[3] += 0.08
    a = estimate_umeyama_ransac(base, cam, rng=np.random.default_rng(42))
    b = estimate_umeyama_ransac(base, cam, rng=np.random.default_rng(42))
    np.testing.assert_array_equal(a.T_cam_base, b.T_cam_base)
    np.testing.assert_array_equal(a.inliers, b.inliers)


def test_ransac_equals_umeyama_without_outliers():
    base, cam, _ = scene(20, seed=9, noise_m=0.001)
    np.testing.assert_allclose(
        estimate_umeyama_ransac(base, cam).T_cam_base, estimate_umeyama(base, cam).T_cam_base, atol=1e-12
    )


def test_dlt_recovers_intrinsics_and_extrinsics():
    base, _, px = scene(10, seed=10)
    res = estimate_dlt(base, px)
    np.testing.assert_allclose(res.K, K_TEST, atol=EXACT_K_PX)
    assert paper_metric(res.T_cam_base, T_TRUE) < EXACT_METRIC
    assert res.reprojection_error_px.max() < 1e-6
    np.testing.assert_allclose(res.camera_center_base, invert_transform(T_TRUE)[:3, 3], atol=1e-9)
    np.testing.assert_allclose(project(res.P, base), px, atol=1e-6)


def test_dlt_reprojection_error_reflects_pixel_noise():
    base, _, px = scene(30, seed=11)
    noisy = px + np.random.default_rng(0).normal(0.0, 0.5, px.shape)
    res = estimate_dlt(base, noisy)
    assert 0.1 < res.rms_reprojection_px < 1.0


# --- degenerate input ------------------------------------------------------------------------

MIN_POINTS = {"regression": 4, "regression-orthonormal": 4, "umeyama": 3, "umeyama-ransac": 4, "dlt": 6}


@pytest.mark.parametrize("method", list(METHODS))
def test_too_few_points(method):
    k = MIN_POINTS[method] - 1
    base, cam, px = scene(8, seed=12)
    with pytest.raises(ValueError, match=f"at least {k + 1} point pairs, got {k}"):
        estimate(base[:k], cam[:k], method=method, **options_for(method, px[:k]))


@pytest.mark.parametrize("method", list(METHODS))
def test_collinear_points(method):
    t = np.linspace(0.0, 1.0, 8)[:, None]
    base = np.array([0.1, 0.2, 0.3]) + t * np.array([1.0, -0.5, 0.2])
    cam = base @ T_TRUE[:3, :3].T + T_TRUE[:3, 3]
    px = (cam @ K_TEST.T)[:, :2] / (cam @ K_TEST.T)[:, 2:3]
    with pytest.raises(ValueError, match="collinear"):
        estimate(base, cam, method=method, **options_for(method, px))


@pytest.mark.parametrize("method", ["regression", "regression-orthonormal", "dlt"])
def test_coplanar_points_rejected_where_they_break_the_method(method):
    rng = np.random.default_rng(13)
    base = np.column_stack([rng.uniform(-1, 1, (8, 2)), np.full(8, 0.4)])
    cam = base @ T_TRUE[:3, :3].T + T_TRUE[:3, 3]
    px = (cam @ K_TEST.T)[:, :2] / (cam @ K_TEST.T)[:, 2:3]
    with pytest.raises(ValueError, match="coplanar"):
        estimate(base, cam, method=method, **options_for(method, px))


@pytest.mark.parametrize("method", list(METHODS))
def test_non_finite_values(method):
    base, cam, px = scene(8, seed=14)
    base = base.copy()
    base[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"non-finite.*\[2\]"):
        estimate(base, cam, method=method, **options_for(method, px))


@pytest.mark.parametrize("method", list(METHODS))
def test_lists_of_different_lengths(method):
    base, cam, px = scene(8, seed=15)
    with pytest.raises(ValueError, match=r"different lengths \(8 vs 7\)"):
        estimate(base, cam[:7], method=method, **options_for(method, px[:7]))


def test_wrong_shape_is_named():
    base, cam, _ = scene(8, seed=16)
    with pytest.raises(ValueError, match=r"points_cam: expected an \(N, 3\) array, got shape \(8, 2\)"):
        estimate(base, cam[:, :2], method="umeyama")


def test_unknown_method_lists_the_valid_ones():
    base, cam, _ = scene(8, seed=17)
    with pytest.raises(ValueError, match="valid methods: regression, regression-orthonormal, umeyama"):
        estimate(base, cam, method="kabsch")


def test_unknown_option_and_missing_inputs():
    base, cam, _ = scene(8, seed=18)
    with pytest.raises(ValueError, match="unknown option.*threshold_mm.*accepted: anchor"):
        estimate(base, cam, method="regression", threshold_mm=5.0)
    with pytest.raises(ValueError, match="dlt: needs pixel"):
        estimate(base, cam, method="dlt")
    with pytest.raises(ValueError, match="needs camera-frame points"):
        estimate(base, None, method="umeyama")
    with pytest.raises(ValueError, match="threshold_mm must be a positive"):
        estimate(base, cam, method="umeyama-ransac", threshold_mm=0.0)
    with pytest.raises(ValueError, match="anchor index 8 is out of range"):
        estimate(base, cam, method="regression", anchor=8)


# --- error measures --------------------------------------------------------------------------


def test_error_measures_on_known_perturbations():
    offset = np.array([0.002, 0.0, 0.0])
    T_shift = make_transform(T_TRUE[:3, :3], T_TRUE[:3, 3] + offset)
    assert translation_error_mm(T_shift, T_TRUE) == pytest.approx(2.0)
    assert rotation_error_deg(T_shift, T_TRUE) == pytest.approx(0.0, abs=1e-9)
    # Pure translation: the paper metric is the offset's norm [m].
    assert paper_metric(T_shift, T_TRUE) == pytest.approx(0.002)
    T_rot = make_transform(T_TRUE[:3, :3] @ rot_z(np.radians(1.5)), T_TRUE[:3, 3])
    assert rotation_error_deg(T_rot, T_TRUE) == pytest.approx(1.5)
    assert translation_error_mm(T_rot, T_TRUE) == pytest.approx(0.0)
    base, cam, _ = scene(5, seed=19)
    np.testing.assert_allclose(heldout_errors_mm(T_shift, base, cam), 2.0)


def test_umeyama_matches_opencv():
    cv2 = pytest.importorskip("cv2")
    base, cam, _ = scene(15, seed=20, noise_m=0.002)
    M, _scale = cv2.estimateAffine3D(base, cam, force_rotation=True)
    ours = estimate_umeyama(base, cam).T_cam_base
    # Same rotation; OpenCV's translation goes with the scale it always estimates.
    assert rotation_error_deg(make_transform(M[:, :3], M[:, 3]), ours) < 1e-9
