"""Figure 7 is one sample path: tiny changes of the eq. 48 target change the iterations and the branch."""

import numpy as np
import pytest

from app.kinematics import load_robot
from app.paper import eq48_target, eq48_target_sqrt_half
from pipelines.paper_figure7 import METHODS, count_branches, perturbation_spread, perturbed_target, to_tolerance

SPREAD_TARGETS = 12


@pytest.fixture(scope="module")
def irb():
    return load_robot("irb4600")


def test_a_1e16_change_of_eq48_moves_the_proposed_method(irb):
    assert 0 < np.abs(eq48_target_sqrt_half() - eq48_target()).max() <= 1.2e-16
    methods = {"proposed": METHODS["proposed"]}
    a = to_tolerance(irb, eq48_target(), methods)["proposed"]
    b = to_tolerance(irb, eq48_target_sqrt_half(), methods)["proposed"]
    # The last bits decide the path, and so does the machine's LAPACK (its kernels differ by CPU):
    # on one machine both targets converge, in different counts to different branches; on another
    # the second does not converge within the budget. The path moves either way.
    assert a["success"]
    assert (a["success"], a["iterations"]) != (b["success"], b["iterations"])
    rng = np.random.default_rng(0)
    runs = [to_tolerance(irb, perturbed_target(eq48_target(), 1e-16, rng), methods)["proposed"] for _ in range(8)]
    assert len({r["iterations"] for r in runs}) >= 3
    assert count_branches([np.array(r["q"]) for r in runs if r["success"]]) >= 2


def test_perturbed_targets_spread_the_iteration_count(irb):
    spread = perturbation_spread(irb, eq48_target(), SPREAD_TARGETS, np.random.default_rng(0),
                                 methods={n: METHODS[n] for n in ("proposed", "proposed-no")}, iterations=5)
    proposed = spread["methods"]["proposed"]
    done = [i for i in proposed["iterations"] if i is not None]
    assert proposed["max"] - proposed["min"] >= 10 and len(set(done)) >= 4
    assert proposed["branches"] >= 2
    # The (n, o) two-axis form is not chaotic on this target: one count, one branch.
    pair = spread["methods"]["proposed-no"]
    assert pair["converged"] == SPREAD_TARGETS and pair["min"] == pair["max"] and pair["branches"] == 1
    assert len(spread["proposed_histories"]) == SPREAD_TARGETS and len(spread["proposed_histories"][0]) == 6


def test_perturbed_target_is_rigid_and_that_close(irb):
    from app.spatial import angle_between, as_transform

    T = eq48_target()
    P = as_transform(perturbed_target(T, 1e-12, np.random.default_rng(1)))
    assert np.linalg.norm(P[:3, 3] - T[:3, 3]) == pytest.approx(1e-12, rel=1e-3)
    assert 0 < angle_between(T[:3, :3], P[:3, :3]) < 2e-12


def test_count_branches_wraps_revolute_angles():
    q = np.array([3.14159, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert count_branches([q, q - 2 * np.pi, q + 1e-5]) == 1
    assert count_branches([q, q + 0.1]) == 2


def test_near_root_report(irb):
    from pipelines.paper_figure7 import NEAR_ROOT_RAD, near_root

    rows = near_root(irb, np.random.default_rng(0), count=1)
    assert [r["start_rad"] for r in rows] == list(NEAR_ROOT_RAD)
    for r in rows:
        assert not r["literal_success"] and r["scaled_success"] and r["scaled_iterations"] <= 3
        assert min(r["literal_angle_rad"]) > 0.9 * r["start_rad"]  # the angle is held, not reduced
        assert r["literal_two_step_rad"] < 0.1 * r["literal_step_rad"]  # period 2
