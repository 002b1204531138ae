"""Objects of any kind: groups of touching objects per feed slot (objects.group_size), the
detector's scoring (detector_scoring), and the household and unseen scenarios' objects."""

import math

import numpy as np
import pytest
from refusals import assert_one_refusal_line

from app.sim import BeltConfig, CameraConfig, CellConfig, SpawnSchedule
from app.sim.objects import GROUP_GAP_M, GROUP_STAGGER_M, Footprint, draw_instance, footprint, object_class, plan_spawns
from pipelines.belt_line import BeltLine
from pipelines.scenario import DETECTOR_SCORINGS, from_dict, load_scenario

SMALL_CAMERA = CameraConfig(width_px=160, height_px=120, renderer="tiny")
BELT = BeltConfig()
ACROSS_RAD = math.radians(BELT.yaw_deg) + math.pi / 2
TOL_M = 1e-9
AABB_MARGIN_M = 0.003  # PyBullet's AABB of a convex mesh holds its collision margin (2.2 mm measured, prism)


def groups(events) -> dict[int, list]:
    out: dict[int, list] = {}
    for e in events:
        out.setdefault(e.slot, []).append(e)
    return out


def plan(count=30, group=(1, 3), classes=("box", "cylinder"), seed=4, **schedule):
    s = SpawnSchedule(count=count, spacing_m=0.5, classes=classes, group_size=group, **schedule)
    return plan_spawns(s, classes, 0.2, 1 / 240, np.random.default_rng(seed), belt=BELT)


def test_a_slot_places_a_group_side_by_side_touching_within_the_belt():
    events = plan()
    assert len(events) == 30 and events == plan()  # count counts objects; same seed, same stream
    by_slot = groups(events)
    assert sorted(by_slot) == list(range(len(by_slot))) and {len(g) for g in by_slot.values()} == {1, 2, 3}
    for slot, group in by_slot.items():
        assert {e.step for e in group} == {slot * round(0.5 / 0.2 * 240)}
        spans = []
        for e in group:
            lo, hi = footprint(e.class_name, e.size).across_m(e.yaw_rad, ACROSS_RAD)
            spans.append((e.across_m + lo, e.across_m + hi))
            assert abs(e.along_m) <= GROUP_STAGGER_M
        for (_, right), (left, _) in zip(spans, spans[1:]):
            assert GROUP_GAP_M[0] - TOL_M <= left - right <= GROUP_GAP_M[1] + TOL_M  # touching or nearly
        assert spans[0][0] >= -BELT.width_m / 2 - TOL_M and spans[-1][1] <= BELT.width_m / 2 + TOL_M


def test_single_objects_keep_the_stream_they_always_had():
    events = plan(count=8, group=(1, 1), lateral_jitter_m=0.08)
    rng = np.random.default_rng(4)
    for k, e in enumerate(events):  # the draws in their order: class, size/mass/colour, across, yaw
        name = ("box", "cylinder")[int(rng.integers(2))]
        size, mass, rgb = draw_instance(object_class(name), rng)
        across, yaw = rng.uniform(-0.08, 0.08), rng.uniform(-math.pi, math.pi)
        assert (e.class_name, e.size, e.mass_kg, e.across_m, e.yaw_rad) == (name, size, mass, across, yaw)
        assert (e.slot, e.along_m) == (k, 0.0)


def test_a_footprint_turns_with_the_yaw():
    box = Footprint(0.04, 0.01, centre_xy=(0.01, 0.0))
    assert box.across_m(0.0, 0.0) == pytest.approx((-0.03, 0.05))
    assert box.across_m(math.pi / 2, 0.0) == pytest.approx((-0.01, 0.01))  # its short side along the direction
    assert Footprint(0.03, 0.03, circle=True).across_m(1.0, 0.3) == (-0.03, 0.03)
    assert box.widest_m == pytest.approx(2 * math.hypot(0.04, 0.01))


def test_a_supply_feed_queues_while_the_belt_stands_and_lets_slots_in_a_gap_apart():
    """Slots come due every 2.5 s (0.5 m at 0.2 m/s); the belt stands from 1 s to 6 s: the two slots
    due meanwhile wait, then each enters once the belt has moved SUPPLY_GAP_M past the last one's
    entry (slot 0's entry had 0.2 m of it before the stop)."""
    from pipelines.belt_line import SUPPLY_GAP_M

    events = plan(count=4, group=(1, 1))
    cell = CellConfig(camera=SMALL_CAMERA, bins=None)
    with BeltLine(cell, np.random.default_rng(0), events, 0.5, "stop-and-go", feed="supply") as line:
        line.start_belt()
        line.step(240)
        line.stop_belt()
        line.step(5 * 240)
        assert line.feed_late_s == {0: 0.0}  # slots 1 and 2 are due, and wait
        line.start_belt()
        line.step(6 * 240)
        gap_s = SUPPLY_GAP_M / 0.2
        first = 6.0 + gap_s - 1.0  # the restart plus what the gap still lacked
        expected = {0: 0.0, 1: first - 2.5, 2: first + gap_s - 5.0, 3: first + 2 * gap_s - 7.5}
        assert line.feed_late_s.keys() == expected.keys()
        for slot, late in expected.items():
            assert line.feed_late_s[slot] == pytest.approx(late, abs=2 / 240)
    with pytest.raises(ValueError, match="feed: got 'belt'"):
        BeltLine(cell, np.random.default_rng(0), events, 0.5, "tracking", feed="belt")


def test_a_model_footprint_is_where_the_body_lies(tmp_path):
    """The mug's handle puts its extent off its base frame: the footprint says where, as the world does."""
    s = load_scenario("unseen")
    events = [e for e in plan_spawns(SpawnSchedule(count=12, spacing_m=0.5, classes=("other",), group_size=(2, 2)),
                                     ("other",), 0.2, 1 / 240, np.random.default_rng(0), models=s.cell.models)]
    cell = CellConfig(camera=SMALL_CAMERA, classes=("other",), models=s.cell.models, bins=None,
                      model_cache_dir=str(tmp_path))
    with BeltLine(cell, np.random.default_rng(0), events, 0.5, "tracking") as line:
        for e in events[:6]:
            xy = line.conveyor.spawn_point[:2] + e.across_m * line.conveyor.lateral[:2]
            body = line.spawn(e.class_name, xy, e.yaw_rad, size=e.size, mass_kg=e.mass_kg, rgb=e.rgb,
                              model=e.model).body
            lo, hi = (np.array(v) for v in line.sim.p.getAABB(body, -1, physicsClientId=line.sim.id))
            across = sorted(float((v - line.conveyor.spawn_point)[:2] @ line.conveyor.lateral[:2]) for v in (lo, hi))
            predicted = footprint(e.class_name, e.size, cell.models, e.model).across_m(e.yaw_rad, ACROSS_RAD)
            # The footprint is the extent's rectangle turned: it holds the body's own box, which it
            # equals when the yaw is a multiple of 90 degrees.
            assert predicted[0] - AABB_MARGIN_M <= across[0] - e.across_m
            assert across[1] - e.across_m <= predicted[1] + AABB_MARGIN_M
            line.remove(body)


def test_the_feeder_places_a_slot_together_and_slots_spacing_apart(tmp_path):
    events = plan(count=7, group=(2, 3))
    cell = CellConfig(camera=SMALL_CAMERA, bins=None)
    with BeltLine(cell, np.random.default_rng(0), events, 0.5, "tracking") as line:
        line.start_belt()
        for _ in range(2000):
            if line.fed_all:
                break
            line.step()
        assert line.fed_all
        fed = [line.fed_s[k] for k in range(len(events))]
        step_s = 0.5 / 0.2
        for e, t in zip(events, fed):
            assert t == pytest.approx(e.slot * step_s, abs=2 / 240)
        positions = [line.object_pose(o.body)[:3, 3] for o in line.spawned if o.body in line.objects]
        across = [abs(float((p - line.conveyor.centre) @ line.conveyor.lateral)) for p in positions]
        assert max(across) <= BELT.width_m / 2


@pytest.mark.parametrize("objects, match", [
    ({"group_size": [0, 2]}, r"objects\.group_size: got \[0, 2\]; expected \[low, high\], integers with 1 <= low"),
    ({"group_size": [3, 2]}, r"objects\.group_size: got \[3, 2\]; expected \[low, high\]"),
    ({"group_size": [1, 9]}, r"objects\.group_size: got \[1, 9\]; expected .*<= 8"),
    ({"group_size": 2}, r"objects\.group_size: got 2; expected a list of 2 integers"),
    ({"group_size": [1, 2, 3]}, r"objects\.group_size: got \[1, 2, 3\]; expected a list of 2 integers"),
    ({"group_size": [1.0, 2]}, r"objects\.group_size: got 1\.0; expected integer"),
    ({"group_size": [1, 5]}, r"objects\.group_size: got \[1, 5\]; expected groups that fit across the 0\.5 m belt: "
                             r"5 objects of the widest of box, cylinder with their gaps take up to 0\.586 m"),
])
def test_bad_group_sizes_are_refused_naming_the_key(objects, match):
    with pytest.raises(ValueError, match=match):
        from_dict({"objects": objects})


def test_a_group_of_wide_models_is_refused():
    data = {"objects": {"classes": ["other"], "group_size": [1, 3],
                        "models": [{"path": "pybullet_data:jenga/jenga.urdf", "class": "other", "scale": 1.05}]}}
    with pytest.raises(ValueError, match=r"objects\.group_size: got \[1, 3\]; expected groups that fit across"):
        from_dict(data)
    data["objects"]["models"][0]["scale"] = 1.0  # 3 x 0.158 m and two gaps fit
    assert from_dict(data).objects.group_size == (1, 3)


def test_the_detector_scoring_is_a_validated_key():
    assert from_dict({}).detector_scoring == "class"
    assert from_dict({"detector_scoring": "objectness"}).detector_scoring == "objectness"
    with pytest.raises(ValueError, match=r"detector_scoring: got 'agnostic'; expected one of class, objectness"):
        from_dict({"detector_scoring": "agnostic"})
    with pytest.raises(ValueError, match=r"detector_scoring: got 1; expected string"):
        from_dict({"detector_scoring": 1})


def test_the_scorings_are_the_detectors_own():
    from detectors.model import SCORINGS

    assert DETECTOR_SCORINGS == SCORINGS


def test_the_learned_detector_is_built_with_the_scenarios_scoring():
    from pipelines.cell_setup import load_learned_detector

    detector = load_learned_detector(scoring="objectness")
    assert detector.scoring == "objectness" and detector.model.roi_heads.scoring == "objectness"


@pytest.mark.parametrize("text, message", [
    ("[objects]\ngroup_size = [2, 1]\n", "objects.group_size: got [2, 1]; expected [low, high]"),
    ("[objects]\ngroup_size = [1, 6]\n", "objects.group_size: got [1, 6]; expected groups that fit across"),
    ('detector_scoring = "agnostic"\n', "detector_scoring: got 'agnostic'; expected one of class, objectness"),
])
def test_run_refuses_bad_keys_with_one_line(text, message, tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    argv = ["--scenario", "{bad}", "--detector", "oracle", "--no-video", "--out", "{tmp}/out"]
    assert_one_refusal_line("run", argv, message, {"bad": str(path), "tmp": str(tmp_path)}, capsys)
    assert not (tmp_path / "out").exists()


def test_the_household_scenario_groups_ducks_and_other_objects():
    s = load_scenario("household")
    assert s.objects.group_size == (1, 3) and s.objects.count == 12 and s.detector == "maskrcnn"
    assert set(s.bin_classes) == {"duck", "other"} and s.bins.per_class == 2
    names = {m.name for m in s.cell.models}
    assert {"duck_vhacd", "mug", "lego", "teddy_vhacd"} <= names and 2 <= len(names - {"duck_vhacd"}) - 3 <= 4


def test_the_unseen_scenario_holds_no_object_the_detector_trained_on():
    from pipelines.dataset_catalogue import HELDOUT_IDENTITIES

    s = load_scenario("unseen")
    assert s.objects.classes == ("other",) and s.bin_classes == ("other",)
    assert (s.detector, s.detector_scoring) == ("maskrcnn", "objectness")
    trained = {"duck", "random_urdfs"}  # the duck and the blobs are the dataset's meshes (beside primitives)
    for m in s.cell.models:
        assert not any(word in m.path for word in trained), m.path
    held_out = {c.urdf for c in HELDOUT_IDENTITIES.values()}
    assert held_out <= {m.path.split("pybullet_data/")[-1] for m in s.cell.models}
