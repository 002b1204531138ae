"""Forward kinematics and Jacobians: against PyBullet, an independent evaluation, finite differences."""

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from app.ik import kernels
from app.ik.proposed import paper_jacobian
from app.kinematics import chain_from_urdf, load_robot, robot_urdf
from app.kinematics.chain import batch_jacobian, batch_joint_frames
from app.spatial import paper_error_vector

PYBULLET_TOL = 1e-6  # PyBullet reports link poses only to about 3e-7
EXACT = 1e-12
FD_TOL = 1e-6
FD_STEP = 1e-6
CONFIGS = 1000
ROBOTS = ["irb4600", "kuka_iiwa", "franka_panda"]


def _angle(Ra, Rb):
    return Rotation.from_matrix(Ra.T @ Rb).magnitude()


@pytest.mark.parametrize("robot", ROBOTS)
def test_fk_matches_pybullet(robot, sim, rng):
    chain = load_robot(robot)
    urdf, base, tip = robot_urdf(robot)
    body = sim.load_urdf(urdf, fixed_base=True)
    joints = sim.joint_indices(body)
    ids = [joints[n] for n in chain.joint_names]
    tip_id = sim.link_index(body, tip)
    worst_pos = worst_ang = 0.0
    for q in chain.random_configurations(rng, CONFIGS):
        sim.set_joint_positions(body, ids, q)
        T_pb = sim.link_pose(body, tip_id)
        T = chain.forward(q)
        worst_pos = max(worst_pos, np.linalg.norm(T[:3, 3] - T_pb[:3, 3]))
        worst_ang = max(worst_ang, _angle(T[:3, :3], T_pb[:3, :3]))
    assert worst_pos <= PYBULLET_TOL and worst_ang <= PYBULLET_TOL


def _independent_urdf_fk(path, base, tip, q):
    """The same chain evaluated straight from the XML with scipy rotations (no shared code)."""
    root = ET.parse(path).getroot()
    by_child = {j.find("child").get("link"): j for j in root.findall("joint")}
    joints, link = [], tip
    while link != base:
        j = by_child[link]
        joints.append(j)
        link = j.find("parent").get("link")
    T = np.eye(4)
    k = 0
    for j in reversed(joints):
        o = j.find("origin")
        xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
        rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
        A = np.eye(4)
        A[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
        A[:3, 3] = xyz
        T = T @ A
        if j.get("type") != "fixed":
            axis = np.array([float(v) for v in j.find("axis").get("xyz").split()])
            M = np.eye(4)
            if j.get("type") == "prismatic":
                M[:3, 3] = axis * q[k]
            else:
                M[:3, :3] = Rotation.from_rotvec(axis / np.linalg.norm(axis) * q[k]).as_matrix()
            T = T @ M
            k += 1
    return T


@pytest.mark.parametrize("robot", ROBOTS)
def test_fk_matches_independent_evaluation(robot, rng):
    chain = load_robot(robot)
    urdf, base, tip = robot_urdf(robot)
    for q in chain.random_configurations(rng, CONFIGS):
        assert np.abs(chain.forward(q) - _independent_urdf_fk(urdf, base, tip, q)).max() <= EXACT


@pytest.mark.parametrize("robot", ROBOTS)
def test_batched_and_compiled_fk_equal_reference(robot, rng):
    chain = load_robot(robot)
    Q = chain.random_configurations(rng, 50)
    frames, T = batch_joint_frames(chain, Q)
    J_batch = batch_jacobian(chain, frames, T)
    for k, q in enumerate(Q):
        assert np.abs(T[k] - chain.forward(q)).max() <= EXACT
        assert np.abs(kernels.forward(chain.fixed, chain.joint_types, chain.axes, q) - T[k]).max() <= EXACT
        assert np.abs(J_batch[k] - chain.jacobian(q)).max() <= EXACT


def _numeric_geometric_jacobian(chain, q, h=FD_STEP):
    J = np.empty((6, chain.dof))
    for i in range(chain.dof):
        dq = np.zeros(chain.dof)
        dq[i] = h
        Tp, Tm = chain.forward(q + dq), chain.forward(q - dq)
        J[:3, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        J[3:, i] = Rotation.from_matrix(Tp[:3, :3] @ Tm[:3, :3].T).as_rotvec() / (2 * h)
    return J


@pytest.mark.parametrize("robot", ROBOTS)
def test_geometric_jacobian_equals_finite_differences(robot, rng):
    chain = load_robot(robot)
    for q in chain.random_configurations(rng, 100):
        assert np.abs(chain.jacobian(q) - _numeric_geometric_jacobian(chain, q)).max() <= FD_TOL


@pytest.mark.parametrize("robot", ROBOTS)
def test_paper_jacobian_equals_finite_differences(robot, rng):
    chain = load_robot(robot)
    for q, q_target in zip(chain.random_configurations(rng, 100), chain.random_configurations(rng, 100)):
        T_d = chain.forward(q_target)
        J_num = np.empty((6, chain.dof))
        for i in range(chain.dof):
            dq = np.zeros(chain.dof)
            dq[i] = FD_STEP
            J_num[:, i] = (paper_error_vector(T_d, chain.forward(q + dq))
                           - paper_error_vector(T_d, chain.forward(q - dq))) / (2 * FD_STEP)
        assert np.abs(paper_jacobian(chain, q, T_d) - J_num).max() <= FD_TOL


def test_prismatic_joint_jacobian(rng):
    path, _, _ = robot_urdf("irb4600")
    chain = chain_from_urdf(path, "base_link", "finger_left")
    lo, hi = chain.sampling_limits()
    for q in chain.random_configurations(rng, 20):
        assert np.abs(chain.jacobian(q) - _numeric_geometric_jacobian(chain, q)).max() <= FD_TOL


def test_unknown_link_is_rejected():
    path, _, _ = robot_urdf("irb4600")
    with pytest.raises(ValueError, match="unknown tip link 'wrist'"):
        chain_from_urdf(path, "base_link", "wrist")


# --- unbounded (continuous) joints and URDFs whose root is above the chain ---------------------

DATA = Path(__file__).parent / "data"
CONTINUOUS = (DATA / "continuous_arm.urdf", "base_link", "end_effector")
UR5_WORLD = (DATA / "ur5_world.urdf", "base_link", "ee_link")


def test_continuous_joints_are_unbounded_and_sampled_within_pi(rng):
    chain = chain_from_urdf(*CONTINUOUS)
    assert chain.unbounded.tolist() == [True, False, False, True, False, True]
    lo, hi = chain.sampling_limits()
    np.testing.assert_array_equal(lo[chain.unbounded], -np.pi)
    np.testing.assert_array_equal(hi[chain.unbounded], np.pi)
    np.testing.assert_array_equal(chain.mid_limits, np.zeros(6))
    Q = chain.random_configurations(rng, 200)
    assert np.all((Q >= lo) & (Q <= hi))


def test_wrap_unbounded_keeps_the_pose_and_lands_within_pi_of_the_reference(rng):
    chain = chain_from_urdf(*CONTINUOUS)
    q = chain.random_configurations(rng, 1)[0] + np.array([6 * np.pi, 0, 0, -4 * np.pi, 0, 2 * np.pi]) + 0.1
    reference = np.array([3.0, 0.0, 0.0, -9.0, 0.0, 12.0])
    wrapped = chain.wrap_unbounded(q, reference)
    assert np.all(np.abs(wrapped - reference)[chain.unbounded] <= np.pi)
    np.testing.assert_array_equal(wrapped[~chain.unbounded], q[~chain.unbounded])
    np.testing.assert_allclose(chain.forward(wrapped), chain.forward(q), atol=1e-12)


def test_one_sided_limits_sample_one_turn_beyond_the_finite_side():
    from app.kinematics.chain import Chain

    chain = Chain("c", "b", "t", ("j",), np.zeros(1, int), np.array([[0.0, 0.0, 1.0]]),
                  np.tile(np.eye(4), (2, 1, 1)), np.array([1.0]), np.array([np.inf]))
    lo, hi = chain.sampling_limits()
    assert (lo[0], hi[0]) == (1.0, 1.0 + 2 * np.pi) and not chain.unbounded[0]
    with pytest.raises(ValueError, match="joint 'j' has limits \\[2, 1\\]"):
        Chain("c", "b", "t", ("j",), np.zeros(1, int), np.array([[0.0, 0.0, 1.0]]),
              np.tile(np.eye(4), (2, 1, 1)), np.array([2.0]), np.array([1.0]))


@pytest.mark.parametrize("backend", ["production", "compiled", "numpy"])
def test_continuous_joints_are_solved_by_every_production_backend(backend, rng):
    from app.ik import ProductionSolver, solve_batch

    chain = chain_from_urdf(*CONTINUOUS)
    Q_true = chain.random_configurations(rng, 20)
    targets = chain.forward_batch(Q_true)
    seeds = chain.random_configurations(rng, 20) + np.where(chain.unbounded, 4 * np.pi, 0.0)
    seeds = np.clip(seeds, chain.lower, chain.upper)
    if backend == "production":
        solver = ProductionSolver(chain)
        results = [solver.solve(T, s) for T, s in zip(targets, seeds)]
        Q, ok = np.array([r.q for r in results]), np.array([r.success for r in results])
    else:
        res = solve_batch(chain, targets, seeds=seeds, backend=backend)
        Q, ok = res.q, res.success
    assert ok.all() and np.all(np.isfinite(Q))
    assert np.all(np.abs(Q - seeds)[:, chain.unbounded] <= np.pi + 1e-12)
    np.testing.assert_allclose(chain.forward_batch(Q), targets, atol=1e-9)


def test_kernel_projection_leaves_unbounded_joints_free():
    chain = chain_from_urdf(*CONTINUOUS)
    q = np.array([9.0, 5.0, -5.0, -20.0, 0.5, 7.0])
    kernels.project_to_limits(chain.joint_types, chain.lower, chain.upper, q)
    np.testing.assert_array_equal(q, [9.0, 2.41, -2.66, -20.0, 0.5, 7.0])


def test_kdl_copy_keeps_a_root_above_the_base(tmp_path):
    from pipelines.ik_references import IK_ROOT, kdl_friendly_urdf

    path, base = kdl_friendly_urdf(UR5_WORLD[0], "base_link", tmp_path)
    assert base == "base_link" and IK_ROOT not in path.read_text()
    path, base = kdl_friendly_urdf(CONTINUOUS[0], "base_link", tmp_path)
    assert base == IK_ROOT and '<child link="base_link"/>' in path.read_text()


def test_references_work_in_the_base_frame_under_a_world_link(sim, rng):
    from pipelines.ik_references import PyBulletReference, TracIKReference

    chain = chain_from_urdf(*UR5_WORLD)
    pybullet = PyBulletReference(chain, UR5_WORLD[0], sim)
    assert np.abs(pybullet.T_world_base[:3, 3] - [0.1, -0.2, 0.5]).max() < PYBULLET_TOL
    # The frame is under test, not TRAC-IK's speed: a timeout a loaded machine cannot run out.
    trac = TracIKReference(chain, UR5_WORLD[0], timeout_s=0.2)
    for q in chain.random_configurations(rng, 5):
        T = chain.forward(q)
        r = trac.solve(T, q + 0.05)  # near its answer: TRAC-IK converges within its timeout
        # In the base frame: TRAC-IK's own per-component test at 1e-5 allows a little more on
        # the common measure (seen: 1.4e-5 m), so the frame is checked at ten times that.
        assert trac.last_claimed and r.position_error_m <= 1e-4
    q = chain.random_configurations(rng, 1)[0]
    r = pybullet.solve(chain.forward(q), q + 0.02)
    assert r.position_error_m <= 1e-4
