"""What the camera sees of the arm and of the belt (pipelines/arm_view.py), on a synthetic camera."""

import numpy as np
import pytest

from app.kinematics.robots import load_robot
from app.sim import pinhole
from pipelines.arm_view import arm_over_belt, belt_outline_px, first_clear_of_belt, view_start_m
from pipelines.cell_interface import BeltGeometry

H, W = 240, 320
FOVY_DEG = 50.0
BELT_TOP_M, CAMERA_Z_M = 0.8, 2.6


@pytest.fixture(scope="module")
def scene():
    """A belt along +y under the IRB 4600's TCP at q = 0, and a camera straight above its pick point
    (image up along the belt)."""
    belt = BeltGeometry(np.array([0.9, 0.0, BELT_TOP_M]), np.array([0.0, 1.0, 0.0]), np.array([-1.0, 0.0, 0.0]),
                        0.6, 3.0, 0.0, 0.2)
    T_base_cam = pinhole.look_at((0.9, 0.0, CAMERA_Z_M), (0.9, 0.0, BELT_TOP_M), up=(0.0, 1.0, 0.0))
    K = pinhole.intrinsics(W, H, FOVY_DEG)
    T_cam_base = np.linalg.inv(T_base_cam)
    outline = belt_outline_px(belt, K, T_cam_base, 0.7, 0.6)
    return load_robot("irb4600"), belt, K, T_cam_base, outline


def test_the_belt_is_first_seen_where_the_field_of_view_meets_it(scene):
    _, belt, K, T_cam_base, _ = scene
    reach = (CAMERA_Z_M - BELT_TOP_M) * np.tan(np.radians(FOVY_DEG / 2))  # half the view along the belt
    assert view_start_m(belt, K, (H, W), T_cam_base, from_m=2.0) == pytest.approx(-reach, abs=0.015)
    assert view_start_m(belt, K, (H, W), T_cam_base, from_m=0.5) == pytest.approx(-0.5)  # seen from the start
    margin_px = 20  # a margin inside the frame's edges moves the first sighting downstream
    assert view_start_m(belt, K, (H, W), T_cam_base, 2.0, margin_px) > -reach + 0.1


def test_an_arm_over_the_belt_is_seen_and_one_turned_away_is_not(scene):
    chain, _, K, T_cam_base, outline = scene
    q = np.zeros(6)
    assert arm_over_belt(chain, q, K, T_cam_base, outline)
    q[0] = np.pi
    assert not arm_over_belt(chain, q, K, T_cam_base, outline)


def test_a_carry_is_clear_of_the_belt_from_the_first_sample_that_stays_clear(scene):
    chain, _, K, T_cam_base, outline = scene
    positions = np.zeros((200, 6))
    positions[:, 0] = np.linspace(0.0, np.pi, 200)  # axis 1 turns the arm away from the belt
    k = first_clear_of_belt(chain, positions, K, T_cam_base, outline, stride=5)
    assert k is not None and 0 < k < 199
    assert all(not arm_over_belt(chain, q, K, T_cam_base, outline) for q in positions[k::5])
    assert arm_over_belt(chain, positions[k - 5], K, T_cam_base, outline)
    # a path that ends over the belt leaves no sample from which it stays clear
    assert first_clear_of_belt(chain, positions[::-1], K, T_cam_base, outline, stride=5) is None
