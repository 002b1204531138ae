"""Scenario files: validation errors name the key, the value and the choices; every shipped
scenario loads, and (shortened: 2 objects, no video, oracle) meets its own success criterion."""

import json

import pytest

from pipelines.episode import run_episode
from pipelines.scenario import Scenario, from_dict, load_scenario, shipped_scenarios

REQUIRED = {"default", "mixed-classes", "dense", "fast-belt", "noisy-depth", "moved-camera", "iiwa-7dof"}
SHORT_OBJECTS = 2


def test_the_required_scenarios_are_shipped():
    assert REQUIRED <= set(shipped_scenarios())


@pytest.mark.parametrize("name", shipped_scenarios())
def test_every_shipped_scenario_loads(name):
    s = load_scenario(name)
    assert isinstance(s, Scenario) and s.name == name


@pytest.mark.parametrize("data, match", [
    ({"belt": {"sped_mps": 0.2}}, r"belt\.sped_mps: unknown key; valid keys in \[belt\]: speed_mps"),
    ({"colour": 1}, r"colour: unknown key; valid keys: name, description, detector"),
    ({"belt": {"speed_mps": "fast"}}, r"belt\.speed_mps: got 'fast'; expected number"),
    ({"belt": {"speed_mps": 3.0}}, r"belt\.speed_mps: got 3\.0; expected a number in \[0\.0, 1\.0\]"),
    ({"belt": {"speed_mps": 0.0}}, r"belt\.speed_mps: got 0\.0; expected a number in \(0, 1\.0\] \(a running belt\)"),
    ({"camera": {"fovy_deg": 5.0}}, r"camera\.fovy_deg: got 5\.0; expected a number in \[10\.0, 120\.0\]"),
    ({"grasp": {"force_n": 250.0}}, r"grasp\.force_n: got 250\.0; expected a number in \(0\.0, 200\.0\]"),
    ({"robot": {"speed_fraction": 0.0}}, r"robot\.speed_fraction: got 0\.0; expected a number in \(0\.0, 1\.0\]"),
    ({"bins": {"radius_m": 5.0}}, r"bins\.radius_m: got 5\.0; expected a number in \[0\.4, 2\.2\]"),
    ({"objects": {"count": 2.5}}, r"objects\.count: got 2\.5; expected integer"),
    ({"objects": {"classes": ["box", "teapot"]}}, r"objects\.classes: got 'teapot'; expected one of box, cylinder"),
    ({"detector": "yolo"}, r"detector: got 'yolo'; expected one of oracle, maskrcnn"),
    ({"robot": {"model": "ur5"}}, r"robot\.model: got 'ur5'; expected one of irb4600, kuka_iiwa$"),
    ({"belt": {"centre_xy_m": [0.6]}}, r"belt\.centre_xy_m: got \[0\.6\]; expected a list of 2 numbers"),
    ({"belt": {"top_height_m": 3.0}}, r"belt\.top_height_m: got 3\.0; expected a number in \[0\.2, 1\.5\]"),
    ({"bins": {"height_m": 0.0}}, r"bins\.height_m: got 0\.0; expected a number in \[0\.05, 1\.0\]"),
    ({"bins": {"heigth_m": 0.3}},
     r"bins\.heigth_m: unknown key; valid keys in \[bins\]: classes, angles_deg, radius_m, height_m"),
    ({"camera": {"eye_m": [1.0, 2.0]}}, r"camera\.eye_m: got \[1\.0, 2\.0\]; expected a list of 3 numbers"),
    ({"belt": {"mode": "fast"}}, r"belt\.mode: got 'fast'; expected one of tracking, stop-and-go"),
    ({"belt": {"mode": 1}}, r"belt\.mode: got 1; expected string"),
    ({"calibration": {"mode": "file"}}, r"calibration\.file: got ''; expected a calibration file path"),
    ({"video": {"width_px": 330}}, r"video\.width_px: got 330; expected a multiple of 16"),
    ({"objects": {"classes": ["box", "duck"]}, "bins": {"classes": ["box"]}},
     r"bins\.classes: got \['box'\]; expected a bin for every object class \(missing duck\)"),
    ({"belt": []}, r"belt: got \[\]; expected a table with keys speed_mps"),
])
def test_invalid_scenarios_name_the_key_value_and_choices(data, match):
    with pytest.raises(ValueError, match=match):
        from_dict(data)


def test_a_file_error_names_the_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[belt]\nspeed_mps = -1.0\n")
    with pytest.raises(ValueError, match=r"scenario bad\.toml: belt\.speed_mps: got -1\.0"):
        load_scenario(path)
    with pytest.raises(ValueError, match=r"unknown name 'nope'; valid names: .*default"):
        load_scenario("nope")


def test_replace_merges_a_section_and_revalidates():
    s = load_scenario("default").replace(objects={"count": 2})
    assert s.objects.count == 2 and s.objects.classes == load_scenario("default").objects.classes
    with pytest.raises(ValueError, match="objects.count"):
        s.replace(objects={"count": 0})


@pytest.mark.parametrize("name", shipped_scenarios())
def test_shipped_scenario_meets_its_success_criterion(name, tmp_path):
    scenario = load_scenario(name).replace(objects={"count": SHORT_OBJECTS}, detector="oracle")
    metrics = run_episode(scenario, seed=0, out_dir=tmp_path, video=False)
    assert metrics["objects"] == SHORT_OBJECTS
    assert metrics["success"]["met"], {k: metrics[k] for k in ("outcomes", "placed_correct_rate", "mean_cycle_s_sim")}
    written = json.loads((tmp_path / f"{name}_seed0.json").read_text())
    assert written["finished"] and len(written["picks"]) == SHORT_OBJECTS
    assert (tmp_path / f"{name}_seed0.png").is_file()


def test_bins_must_stand_clear_of_the_belt_and_of_each_other():
    s = load_scenario("default")
    with pytest.raises(ValueError, match=r"bins.angles_deg: got 0.0; expected angles whose bins stand clear"):
        s.replace(bins={"angles_deg": [0.0, 240.0]})
    with pytest.raises(ValueError, match=r"bins.angles_deg: got 215.0; expected angles whose bins stand apart"):
        s.replace(bins={"angles_deg": [70.0, 240.0, 95.0, 215.0], "per_class": 2})
