"""IK solvers: results not exceptions, the paper's methods on its own target, the production targets."""

import numpy as np
import pytest

from app.ik import (
    ProductionSolver,
    solve_batch,
    solve_conventional,
    solve_production,
    solve_proposed,
    solve_symbolic,
)
from app.ik.proposed import paper_jacobian
from app.ik.symbolic import symbolic_jacobian
from app.kinematics import load_robot
from app.paper import eq48_target

PRODUCTION_TOL = 1e-10
PAPER_TOL = 1e-5
LIMIT_SLACK = 1e-12
BENCH_POSES = 200  # the test-suite version of `graspdemo ik-bench`
TARGET_RATE = {"irb4600": 0.999, "kuka_iiwa": 0.995, "franka_panda": 0.995}


@pytest.fixture(scope="module")
def irb():
    return load_robot("irb4600")


def test_production_solves_eq48_to_machine_precision(irb):
    r = solve_production(irb, eq48_target(), seed=np.zeros(6))
    assert r.success and r.position_error_m <= PRODUCTION_TOL and r.angle_error_rad <= PRODUCTION_TOL
    assert r.paper_metric <= 1e-9
    assert np.abs(irb.forward(r.q) - eq48_target()).max() <= 1e-9


def test_proposed_reaches_eq48_from_zero(irb):
    r = solve_proposed(irb, eq48_target(), seed=np.zeros(6), max_iterations=100)
    assert r.success and r.position_error_m <= PAPER_TOL and r.angle_error_rad <= PAPER_TOL


def test_paper_methods_return_results_with_history(irb):
    for solve in (solve_conventional, solve_proposed):
        history = []
        r = solve(irb, eq48_target(), seed=np.zeros(6), max_iterations=5, history=history)
        assert len(history) == r.iterations == 5
        assert np.isfinite(r.paper_metric)


def test_conventional_weights_change_the_step(irb):
    T = irb.forward(np.full(6, 0.1))  # near the seed: the step stays small (no angle wrapping)
    a = solve_conventional(irb, T, seed=np.zeros(6), max_iterations=1)
    b = solve_conventional(irb, T, seed=np.zeros(6), max_iterations=1, alpha=0.5 * np.ones(6))
    np.testing.assert_allclose(b.q, 0.5 * a.q, atol=1e-12)  # one step from zero scales with alpha


@pytest.mark.slow
def test_symbolic_jacobian_equals_derivative_matrices(irb, rng):
    jac, _ = symbolic_jacobian(irb)
    for q, qt in zip(irb.random_configurations(rng, 20), irb.random_configurations(rng, 20)):
        T_d = irb.forward(qt)
        assert np.abs(np.array(jac(q, T_d), dtype=float) - paper_jacobian(irb, q, T_d)).max() <= 1e-9
    r = solve_symbolic(irb, eq48_target(), seed=np.zeros(6), max_iterations=100)
    assert r.success


@pytest.mark.parametrize("robot", list(TARGET_RATE))
def test_production_solve_rate_trac_ik_protocol(robot):
    chain = load_robot(robot)
    rng = np.random.default_rng(0)
    targets = chain.forward_batch(chain.random_configurations(rng, BENCH_POSES))
    solver = ProductionSolver(chain, tolerance=PRODUCTION_TOL, rng=np.random.default_rng(1))
    results = [solver.solve(T, chain.mid_limits) for T in targets]
    rate = np.mean([r.success for r in results])
    assert rate >= TARGET_RATE[robot]
    for r in results:
        assert np.all(r.q >= chain.lower - LIMIT_SLACK) and np.all(r.q <= chain.upper + LIMIT_SLACK)
        if r.success:
            assert r.position_error_m <= PRODUCTION_TOL and r.angle_error_rad <= PRODUCTION_TOL


@pytest.mark.parametrize("robot", list(TARGET_RATE))
def test_batched_solver_matches_targets(robot):
    chain = load_robot(robot)
    rng = np.random.default_rng(0)
    targets = chain.forward_batch(chain.random_configurations(rng, BENCH_POSES))
    res = solve_batch(chain, targets, rng=np.random.default_rng(1), tolerance=PRODUCTION_TOL)
    assert res.solve_rate >= TARGET_RATE[robot]
    reached = chain.forward_batch(res.q)
    ok = res.success
    assert np.abs(reached[ok, :3, 3] - targets[ok, :3, 3]).max() <= 1e-9
    assert np.all(res.q >= chain.lower - LIMIT_SLACK) and np.all(res.q <= chain.upper + LIMIT_SLACK)


def test_unreachable_target_is_a_result_with_the_closest_configuration(irb):
    T = np.eye(4)
    T[:3, 3] = [6.0, 0.0, 1.0]  # far outside the ~2.6 m reach
    r = solve_production(irb, T, restarts=5, max_iterations=400)
    assert not r.success
    assert r.iterations <= 400
    reach = np.linalg.norm(irb.forward(r.q)[:3, 3] - T[:3, 3])
    assert r.position_error_m == pytest.approx(reach, abs=1e-9)
    assert 3.0 < r.position_error_m < 6.0  # stretched towards the target, not left at the seed


def test_production_is_deterministic(irb, rng):
    T = irb.forward(irb.random_configurations(rng, 1)[0])
    a = ProductionSolver(irb, rng=np.random.default_rng(7)).solve(T, np.ones(6))
    b = ProductionSolver(irb, rng=np.random.default_rng(7)).solve(T, np.ones(6))
    np.testing.assert_array_equal(a.q, b.q)
    assert a.iterations == b.iterations


def test_damping_survives_a_singular_seed(irb):
    # q = 0 makes joints 4 and 6 nearly aligned for this arm; an undamped pseudo-inverse step blows up.
    r = solve_production(irb, eq48_target(), seed=np.zeros(6), restarts=0)
    assert r.success


@pytest.mark.parametrize("bad, message", [
    (np.full((4, 4), np.nan), "non-finite"),
    (np.diag([2.0, 1.0, 1.0, 1.0]), "not a rotation"),
    (np.eye(3), "4x4"),
    (np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1.0]]), "last row"),
])
@pytest.mark.parametrize("solve", [solve_production, solve_conventional, solve_proposed])
def test_bad_target_raises(irb, solve, bad, message):
    with pytest.raises(ValueError, match=message):
        solve(irb, bad)


@pytest.mark.parametrize("solve", [solve_production, solve_conventional, solve_proposed])
def test_bad_seed_raises(irb, solve):
    with pytest.raises(ValueError, match="expected 6 joint values"):
        solve(irb, np.eye(4), seed=[0.0, 0.0])
    with pytest.raises(ValueError, match="non-finite"):
        solve(irb, np.eye(4), seed=[0.0, 0.0, np.inf, 0.0, 0.0, 0.0])


def test_batch_rejects_bad_input(irb):
    with pytest.raises(ValueError, match="shape"):
        solve_batch(irb, np.eye(4))
    bad = np.tile(np.eye(4), (3, 1, 1))
    bad[1, 0, 0] = 3.0
    with pytest.raises(ValueError, match="index 1"):
        solve_batch(irb, bad)


ORBIT_START_RAD = 1e-3  # the literal conventional method is started this far (in angle) from a root


def _turned_target(chain, rng, angle_rad):
    """A random root q and a target whose orientation is ``angle_rad`` about a random axis from FK(q)."""
    from app.spatial import skew

    q = chain.random_configurations(rng, 1)[0]
    T = chain.forward(q)
    k = rng.normal(size=3)
    K = skew(k / np.linalg.norm(k))
    T_d = T.copy()
    T_d[:3, :3] = T[:3, :3] @ (np.eye(3) + np.sin(angle_rad) * K + (1 - np.cos(angle_rad)) * K @ K)
    return q, T_d


def test_eq29_orientation_term_is_twice_the_usual_error(irb):
    from app.ik.conventional import CORRECTED_ORIENTATION_SCALE, velocity_vector
    from app.spatial import rot_x, rot_z

    T = np.eye(4)
    T[:3, :3] = rot_z(0.3)
    for theta in (1e-3, 0.4, 1.2):
        T_d = T.copy()
        T_d[:3, :3] = T[:3, :3] @ rot_x(theta)
        expected = 2 * np.sin(theta) * T[:3, 0]  # 2 sin(theta) k, k the rotation axis in the base frame
        np.testing.assert_allclose(velocity_vector(T_d, T)[3:], expected, atol=1e-15)
        np.testing.assert_allclose(velocity_vector(T_d, T, CORRECTED_ORIENTATION_SCALE)[3:], expected / 2, atol=1e-15)


def test_literal_conventional_holds_a_period_two_orbit_near_the_root(irb):
    rng = np.random.default_rng(0)
    for _ in range(3):
        q_root, T = _turned_target(irb, rng, ORBIT_START_RAD)
        # q after 20, 21, 22 full steps: the error flips sign each step and keeps its size.
        qs = [solve_conventional(irb, T, seed=q_root, max_iterations=k).q for k in (20, 21, 22)]
        angles = [solve_conventional(irb, T, seed=q_root, max_iterations=k).angle_error_rad for k in (20, 21)]
        assert min(angles) > 0.5 * ORBIT_START_RAD
        assert np.abs(qs[2] - qs[0]).max() < 0.1 * np.abs(qs[1] - qs[0]).max()
        assert not solve_conventional(irb, T, seed=q_root, max_iterations=100).success


def test_scaled_conventional_converges_from_the_same_starts(irb):
    from app.ik import solve_conventional_scaled

    rng = np.random.default_rng(0)
    for _ in range(3):
        q_root, T = _turned_target(irb, rng, ORBIT_START_RAD)
        r = solve_conventional_scaled(irb, T, seed=q_root, max_iterations=5)
        assert r.success and r.solver == "conventional-scaled"
        # alpha = 1/2 on the literal error is the same orientation step (and half the position step).
        assert solve_conventional(irb, T, seed=q_root, alpha=np.full(6, 0.5), max_iterations=5).success


def test_orientation_scale_is_checked(irb):
    with pytest.raises(ValueError, match="orientation_scale"):
        solve_conventional(irb, eq48_target(), orientation_scale=0.0)


def test_the_pair_of_axes_changes_convergence_on_eq48(irb):
    iterations = {}
    for axes in ("noa", "no", "na", "oa"):
        r = solve_proposed(irb, eq48_target(), seed=np.zeros(6), max_iterations=100, orientation_axes=axes)
        iterations[axes] = r.iterations if r.success else None
        if r.success:  # success is judged on the full pose, whichever rows drove the steps
            assert r.position_error_m <= PAPER_TOL and r.angle_error_rad <= PAPER_TOL
    assert iterations["noa"] and iterations["no"] and iterations["na"]
    assert iterations["oa"] is None  # (o, a) does not reach 1e-5 within the paper's budget from q = 0
    # The counts are chaotic in the last bits (the machine's LAPACK among them): all three differ on
    # one machine, two of them on another; that the pair matters holds on both.
    assert len({iterations["noa"], iterations["no"], iterations["na"]}) >= 2


def test_two_axis_error_has_five_rows_and_a_named_result(irb):
    from app.ik.proposed import error_rows

    np.testing.assert_array_equal(error_rows("na"), [0, 1, 2, 3, 5])
    assert solve_proposed(irb, eq48_target(), seed=np.zeros(6), max_iterations=1, orientation_axes="na").solver \
        == "proposed-na"
    with pytest.raises(ValueError, match="expected one of"):
        solve_proposed(irb, eq48_target(), orientation_axes="nn")
