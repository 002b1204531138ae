"""The largest plane share of a cloud (app/cloud_shape.py) on shapes whose answer is known."""

import numpy as np
import pytest

from app.cloud_shape import largest_plane_share


def _grid(n=30, size=0.06):
    u, v = np.meshgrid(np.linspace(0, size, n), np.linspace(0, size, n))
    return u.ravel(), v.ravel()


def test_a_flat_patch_lies_wholly_on_one_plane_whatever_its_tilt():
    u, v = _grid()
    tilted = np.column_stack([u, v, 0.4 * u + 0.1 * v + 0.8])
    assert largest_plane_share(tilted) == pytest.approx(1.0)


def test_a_box_corner_shows_its_largest_face():
    u, v = _grid(20, 0.05)
    top = np.column_stack([u, v, np.full_like(u, 0.05)])  # 400 points
    side = np.column_stack([u, np.zeros_like(u), 0.05 * v / 0.05 * 0.5])[:200]  # 200 points, 2.5 cm tall
    share = largest_plane_share(np.vstack([top, side]))
    assert share == pytest.approx(400 / 600, abs=0.03)  # the top and the side's points within 3 mm of it


def test_a_sphere_cap_has_no_flat_face():
    rng = np.random.default_rng(1)
    d = rng.normal(size=(600, 3))
    d[:, 2] = np.abs(d[:, 2])
    cap = 0.04 * d / np.linalg.norm(d, axis=1, keepdims=True)  # the upper half of a 4 cm ball
    assert largest_plane_share(cap) < 0.25


def test_noise_within_the_distance_stays_on_the_plane_and_the_answer_repeats():
    u, v = _grid()
    rng = np.random.default_rng(2)
    noisy = np.column_stack([u, v, rng.uniform(-0.002, 0.002, u.size)])
    assert largest_plane_share(noisy) > 0.95
    assert largest_plane_share(noisy, seed=5) == largest_plane_share(noisy, seed=5)
    assert largest_plane_share(noisy, distance_m=0.0005) < 0.5


def test_degenerate_clouds_count_as_flat():
    assert largest_plane_share(np.zeros((2, 3))) == 1.0
    line = np.column_stack([np.linspace(0, 1, 10), np.zeros(10), np.zeros(10)])
    assert largest_plane_share(line) == 1.0
