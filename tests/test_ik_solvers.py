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
