"""A detection's label is kept only where its measured height and shape fit its class (pipelines/class_check.py)."""

import numpy as np
import pytest

from pipelines.class_check import (
    CURVED_CLOUD_SHARE,
    CURVED_MODEL_SHARE,
    HEIGHT_TOLERANCE_M,
    MIN_CLASS_SHARE,
    class_heights,
    class_vote,
    cloud_plane_share,
    curved_classes,
)
from pipelines.scenario import load_scenario


def checked_class(*args) -> str:
    """The class :func:`class_vote` gives a detection."""
    return class_vote(*args)[0]


def test_built_in_classes_have_the_heights_of_their_size_ranges():
    heights = class_heights({"box", "cylinder", "sphere", "duck", "other"})
    assert heights["box"] == (0.04, 0.08)
    assert heights["cylinder"] == (0.05, 0.10)
    assert heights["sphere"] == pytest.approx((0.05, 0.08))
    assert "duck" not in heights and "other" not in heights  # a built-in mesh, and no class at all


def test_a_model_class_stands_as_tall_as_its_models_lying_in_their_file_or_at_rest():
    models = load_scenario("household").objects.object_models()
    duck = next(m for m in models if m.class_name == "duck")
    # pybullet_data's duck lies on its side in its file and stands up: its rest height is not its file's
    assert duck.rest_height_m > 1.2 * duck.file_height_m
    assert duck.file_height_m == pytest.approx(duck.extent_m[2], abs=0.008)  # its AABB less the hull's margins
    lo, hi = class_heights({"duck"}, models)["duck"]
    assert lo == pytest.approx(duck.file_height_m * 0.9) and hi == pytest.approx(max(duck.extent_m) * 1.2)
    assert hi > duck.rest_height_m * 1.2  # tilted against a neighbour, a duck stands taller than upright
    lego = next(m for m in models if m.name == "lego")
    assert lo < lego.rest_height_m * lego.scale[1]  # a brick is as tall as a lying duck: height cannot tell them


def test_the_duck_is_curved_and_a_brick_or_a_mug_is_not():
    models = load_scenario("household").objects.object_models()
    share = {m.name: m.top_plane_share for m in models}
    assert share["duck_vhacd"] < CURVED_MODEL_SHARE
    assert share["lego"] > 0.95 and share["jenga"] > 0.95 and share["mug"] > 0.8  # flat tops (the mug's rim)
    assert share["prism"] is None  # a mesh file: not measured
    assert curved_classes({"duck", "other"}, models) == {"duck"}  # "other" holds the flat brick too
    assert curved_classes({"other"}, models) == frozenset()  # the prism is not measured: not curved
    assert curved_classes({"box", "duck"}) == frozenset()  # no models: built-in classes are never curved


def test_a_curved_class_label_on_a_flat_faced_cloud_goes_to_the_fallback():
    heights, curved = {"duck": (0.054, 0.095)}, frozenset({"duck"})
    assert checked_class("duck", 0.99, 0.062, heights, "other", CURVED_CLOUD_SHARE - 0.05, curved) == "duck"
    assert checked_class("duck", 0.99, 0.062, heights, "other", CURVED_CLOUD_SHARE + 0.05, curved) == "other"
    calls = []
    assert checked_class("duck", 0.99, 0.03, heights, "other", lambda: calls.append(1) or 0.3, curved) == "other"
    assert not calls  # too low already: the share is not measured
    assert checked_class("duck", 0.99, 0.062, heights, "other", lambda: calls.append(1) or 0.3, curved) == "duck"
    assert calls == [1]
    assert checked_class("duck", 0.99, 0.062, heights, "other", 0.9) == "duck"  # not a curved class: no shape check


def test_the_clouds_plane_share_leaves_out_the_belt():
    u, v = np.meshgrid(np.linspace(0, 0.06, 20), np.linspace(0, 0.06, 20))
    belt = np.column_stack([u.ravel(), v.ravel(), np.full(u.size, 0.80)])
    d = np.random.default_rng(0).normal(size=(300, 3))
    d[:, 2] = np.abs(d[:, 2])
    ball = 0.03 * d / np.linalg.norm(d, axis=1, keepdims=True) + [0.03, 0.03, 0.80]
    assert cloud_plane_share(np.vstack([belt, ball]), 0.80) < 0.3  # the belt's 400 points would make it 0.6


def test_a_urdf_model_stands_as_tall_as_its_collision_shape_not_its_bounding_box(tmp_path):
    """A mesh collides as its convex hull, whose bounding box the collision margin makes taller at
    either end; the rest height is the block's own, within the hull's margin."""
    import itertools

    from app.sim.object_models import measure_model

    corners = list(itertools.product((-0.03, 0.03), (-0.02, 0.02), (-0.015, 0.015)))
    faces = ((1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4))
    (tmp_path / "block.obj").write_text("".join(f"v {x} {y} {z}\n" for x, y, z in corners)
                                        + "".join("f " + " ".join(map(str, f)) + "\n" for f in faces))
    urdf = tmp_path / "block.urdf"
    urdf.write_text('<robot name="block"><link name="base"><inertial><mass value="0.1"/>'
                    '<inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>'
                    '<collision><geometry><mesh filename="block.obj"/></geometry></collision></link></robot>')
    block = measure_model(str(urdf), "block", (1.0, 1.0), (0.1, 0.1), 0.5, "objects.models[0]")
    assert block.rest_height_m == pytest.approx(0.03, abs=0.0025)  # the hull's own margin: 1-2 mm
    assert block.extent_m[2] > 0.03 + 0.005  # its bounding box (the extent's) is 6 mm taller


def test_a_label_that_does_not_fit_goes_to_the_fallback():
    heights = {"duck": (0.077, 0.102)}
    assert checked_class("duck", 0.99, 0.085, heights, "other") == "duck"
    assert checked_class("duck", 0.99, 0.06, heights, "other") == "other"  # too low for a duck
    assert checked_class("duck", 0.99, 0.102 + HEIGHT_TOLERANCE_M / 2, heights, "other") == "duck"
    assert checked_class("duck", MIN_CLASS_SHARE / 2, 0.085, heights, "other") == "other"  # an unsure label
    assert checked_class("box", 0.3, 0.5, heights, "other") == "box"  # no known height: kept


def test_a_fitting_label_splits_its_vote_a_misfit_votes_wholly_for_the_fallback():
    """A misfit height votes wholly for the fallback; a fitting one splits its vote between the
    label (its class share) and the fallback: one unsure sighting of a duck does not outvote a
    sure one, however the frames come, and a label given unsurely again and again still wins."""
    from pipelines.tracks import TrackBook
    from tests.test_tracks import DIRECTION, seen

    heights = {"duck": (0.077, 0.102)}
    assert class_vote("duck", 0.99, 0.06, heights, "other") == ("other", {"other": 1.0})
    cls, votes = class_vote("duck", 0.38, 0.085, heights, "other")
    assert cls == "other" and votes["duck"] == pytest.approx(0.38) and votes["other"] == pytest.approx(0.62)
    assert class_vote("box", 0.3, 0.5, heights, "other") == ("box", {"box": 1.0})

    def track_class(shares) -> str:
        book = TrackBook(DIRECTION)
        for k, share in enumerate(shares):
            cls, votes = class_vote("duck", share, 0.085, heights, "other")
            sighting = seen(1.0, 0.1 * k, cls=cls)
            book.update([type("Voted", (), {**sighting._asdict(), "votes": votes})()], travel_m=0.1 * k)
        assert len(book.tracks) == 1
        return book.tracks[0].class_name

    assert track_class([0.38, 0.99]) == track_class([0.99, 0.38]) == "duck"
    assert track_class([0.55]) == track_class([0.55, 0.55]) == "duck"
    assert track_class([0.3, 0.4]) == "other"


def test_a_label_the_cell_has_no_bin_for_votes_for_the_fallback_with_its_share():
    """In a cell with duck and other bins: a mug labelled box twice, then duck unsurely, goes to
    the other bin (the box labels are other votes); a duck labelled box unsurely, then duck
    surely, goes to the duck bin (the unsure box label votes no more than its share)."""
    from pipelines.tracks import TrackBook
    from tests.test_tracks import DIRECTION, seen

    heights, binned = {"duck": (0.077, 0.102)}, frozenset({"duck", "other"})
    assert class_vote("box", 0.94, 0.096, heights, "other", binned=binned) == ("other", {"other": 0.94})
    assert class_vote("box", 0.94, 0.096, heights, "other") == ("box", {"box": 1.0})  # every class binned
    assert class_vote("duck", 0.99, 0.085, heights, "other", binned=binned)[0] == "duck"

    def track_class(sightings) -> str:
        book = TrackBook(DIRECTION)
        for k, (label, share) in enumerate(sightings):
            cls, votes = class_vote(label, share, 0.09, heights, "other", binned=binned)
            sighting = seen(1.0, 0.1 * k, cls=cls)
            book.update([type("Voted", (), {**sighting._asdict(), "votes": votes})()], travel_m=0.1 * k)
        assert len(book.tracks) == 1
        return book.tracks[0].class_among(binned)

    assert track_class([("box", 0.94), ("box", 0.94), ("duck", 0.56)]) == "other"
    assert track_class([("box", 0.59), ("duck", 0.986)]) == "duck"
