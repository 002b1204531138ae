"""Grasp success per attempt (attempts at real objects only, failures by reason, merged over
episodes) and where an object of a class without a bin goes."""

import math

from pipelines.metrics import Attempt, grasp_totals, merge


def attempt(result, body=3, failure=""):
    return Attempt(index=0, track=0, class_name="box", score=0.9, result=result, body=body, failure=failure)


def test_grasp_totals_count_attempts_at_objects_and_name_each_failure():
    attempts = [attempt("released"), attempt("released"), attempt("lost", failure="slipped"),
                attempt("empty", failure="collided"), attempt("empty", body=-1), attempt("unreachable",
                                                                                         failure="unreachable")]
    t = grasp_totals(attempts)
    assert t["grasp_attempts"] == 5  # the false attempt (body -1) is not an attempt at an object
    assert t["grasp_successes"] == 2 and math.isclose(t["grasp_success_rate"], 0.4)
    assert t["grasp_failures"] == {"slipped": 1, "collided": 1, "unreachable": 1}


def test_no_attempts_give_no_rate():
    t = grasp_totals([attempt("empty", body=-1)])
    assert t["grasp_attempts"] == 0 and math.isnan(t["grasp_success_rate"]) and t["grasp_failures"] == {}


def test_merge_sums_grasps_over_episodes():
    base = {"scenario": "s", "objects": 2, "placed_correct": 2, "picks": [], "wall_s": 1.0, "span_s_sim": 1.0,
            "outcomes": {"placed": 2}, "missed": 0, "sim_s": 1.0, "success": {"met": True}, "calibration": {},
            "outputs": {}, "seed": 0}
    a = {**base, "grasp_attempts": 3, "grasp_successes": 2, "grasp_failures": {"slipped": 1}}
    b = {**base, "seed": 1, "grasp_attempts": 2, "grasp_successes": 2, "grasp_failures": {}}
    m = merge([a, b])
    assert (m["grasp_attempts"], m["grasp_successes"], m["grasp_failures"]) == (5, 4, {"slipped": 1})
    assert math.isclose(m["grasp_success_rate"], 0.8)


def test_a_class_without_a_bin_goes_to_the_other_bins_else_to_the_first_bins_class():
    from types import SimpleNamespace

    from pipelines.pick_controller import LineController

    def cell(*names):
        return SimpleNamespace(cell=SimpleNamespace(bins={n: SimpleNamespace(name=n, class_name=n.split("-")[0])
                                                          for n in names}))

    assert LineController.bins_for(cell("duck", "other", "other-2"), "cylinder") == ["other", "other-2"]
    assert LineController.bins_for(cell("duck", "other"), "duck") == ["duck"]
    assert LineController.bins_for(cell("box", "cylinder", "box-2"), "sphere") == ["box", "box-2"]
