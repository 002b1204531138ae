"""The DH file is the single source of truth: the shipped URDF must agree with it."""

import numpy as np
import pytest

from app.kinematics import chain_from_urdf, dh_forward, load_robot
from app.kinematics.robots import IRB4600_URDF, irb4600_dh
from app.kinematics.urdf_export import build_urdf

EXACT = 1e-12


def test_shipped_urdf_is_generated_from_the_dh_file():
    assert IRB4600_URDF.read_text() == build_urdf(irb4600_dh()), "regenerate with `graspdemo make-urdf`"


def test_urdf_chain_matches_dh_chain(rng):
    dh = load_robot("irb4600")
    urdf = chain_from_urdf(IRB4600_URDF, "base_link", "flange")
    assert urdf.joint_names == dh.joint_names
    np.testing.assert_allclose(urdf.lower, dh.lower, atol=EXACT)
    np.testing.assert_allclose(urdf.upper, dh.upper, atol=EXACT)
    np.testing.assert_allclose(urdf.velocity, dh.velocity, atol=EXACT)
    for q in dh.random_configurations(rng, 200):
        assert np.abs(urdf.forward(q) - dh.forward(q)).max() <= EXACT


def test_chain_normal_form_equals_the_papers_dh_product(rng):
    table = irb4600_dh()
    chain = load_robot("irb4600")
    for q in chain.random_configurations(rng, 200):
        assert np.abs(chain.forward(q) - dh_forward(table, q)).max() <= EXACT


def test_urdf_has_gripper_and_tcp():
    chain = chain_from_urdf(IRB4600_URDF, "base_link", "tcp")
    assert chain.dof == 6
    finger = chain_from_urdf(IRB4600_URDF, "base_link", "finger_left")
    assert finger.dof == 7 and finger.joint_types[-1] == 1  # prismatic


def test_table1_values_are_the_papers():
    t = irb4600_dh()
    assert np.degrees(t.base[0]) == -175.4 and t.base[2] == 0.5146
    offsets = [round(float(np.degrees(j.theta_offset)), 1) for j in t.joints]
    assert offsets == [-150.1, -78.1, 36.3, 0.0, -139.6, -176.6]
    assert [j.d for j in t.joints] == [0.495, 0.3366, -0.5463, 0.7962, -0.0034, 0.0006]
    assert [j.a for j in t.joints] == [0.2122, 1.1191, 0.1616, 0.8272, 0.0037, 0.0098]


def test_the_gripper_hangs_on_axis_6(rng):
    """Turning axis 6 by any angle turns the TCP about its own approach axis (tcp z) and moves it
    nowhere: the tool flange (tool0) lies on axis 6 with its z along it."""
    tcp = chain_from_urdf(IRB4600_URDF, "base_link", "tcp")
    for q in tcp.random_configurations(rng, 50):
        turn = float(rng.uniform(-1.0, 1.0))
        T0 = tcp.forward(q)
        T1 = tcp.forward(q + np.array([0, 0, 0, 0, 0, turn]))
        np.testing.assert_allclose(T1[:3, 3], T0[:3, 3], atol=1e-12)
        np.testing.assert_allclose(T1[:3, 2], T0[:3, 2], atol=1e-12)
        assert float(T0[:3, 0] @ T1[:3, 0]) == pytest.approx(np.cos(turn), abs=1e-12)


def test_the_flange_is_the_papers_dh_frame_and_tool0_its_turn_onto_axis_6(rng):
    dh = load_robot("irb4600")
    tool0 = chain_from_urdf(IRB4600_URDF, "base_link", "tool0")
    last = irb4600_dh().joints[-1]
    for q in dh.random_configurations(rng, 50):
        frames, T_flange = dh.joint_frames(q)
        T_tool0 = tool0.forward(q)
        axis6 = frames[5]
        np.testing.assert_allclose(T_tool0[:3, 2], -axis6[:3, 2], atol=1e-12)
        np.testing.assert_allclose(T_tool0[:3, 3], axis6[:3, 3] + last.d * axis6[:3, 2], atol=1e-12)
        # The DH flange's z is turned off the axis by the last alpha.
        assert float(T_flange[:3, 2] @ axis6[:3, 2]) == pytest.approx(np.cos(last.alpha), abs=1e-12)
