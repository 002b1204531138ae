"""A detection's label is kept only where its measured height fits its class (pipelines/class_check.py)."""

import pytest

from pipelines.class_check import HEIGHT_TOLERANCE_M, MIN_CLASS_SHARE, checked_class, class_heights
from pipelines.scenario import load_scenario


def test_built_in_classes_have_the_heights_of_their_size_ranges():
    heights = class_heights({"box", "cylinder", "sphere", "duck", "other"})
    assert heights["box"] == (0.04, 0.08)
    assert heights["cylinder"] == (0.05, 0.10)
    assert heights["sphere"] == pytest.approx((0.05, 0.08))
    assert "duck" not in heights and "other" not in heights  # a built-in mesh, and no class at all


def test_a_model_class_stands_as_tall_as_its_models_at_rest():
    models = load_scenario("household").objects.object_models()
    duck = next(m for m in models if m.class_name == "duck")
    # pybullet_data's duck lies on its side in its file and stands up: its rest height is not its file's z
    assert duck.rest_height_m > 1.2 * duck.extent_m[2]
    lo, hi = class_heights({"duck"}, models)["duck"]
    assert lo == pytest.approx(duck.rest_height_m * 0.9) and hi == pytest.approx(duck.rest_height_m * 1.2)
    lego = next(m for m in models if m.name == "lego")
    assert lego.rest_height_m * lego.scale[1] < lo - HEIGHT_TOLERANCE_M  # a brick labelled duck is told apart


def test_a_label_that_does_not_fit_goes_to_the_fallback():
    heights = {"duck": (0.077, 0.102)}
    assert checked_class("duck", 0.99, 0.085, heights, "other") == "duck"
    assert checked_class("duck", 0.99, 0.06, heights, "other") == "other"  # too low for a duck
    assert checked_class("duck", 0.99, 0.102 + HEIGHT_TOLERANCE_M / 2, heights, "other") == "duck"
    assert checked_class("duck", MIN_CLASS_SHARE / 2, 0.085, heights, "other") == "other"  # an unsure label
    assert checked_class("box", 0.3, 0.5, heights, "other") == "box"  # no known height: kept
