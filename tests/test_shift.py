"""Long runs: the duration option feeds at the scenario's arrival rate; bins the controller counts
full are changed by the line (the full bin's objects stay scored where they were placed); every
pick records the process' memory and the summary its placed rate per window of feeding time."""

import pytest

from pipelines.episode import run_episode
from pipelines.scenario import TIME_LIMIT_TAIL_S, load_scenario


def test_duration_sets_the_count_from_the_arrival_rate_and_allows_the_tail():
    s = load_scenario("default").with_duration(600.0)
    fed_m = 600.0 * s.belt.speed_mps - s.cell.belt.length_m / 2
    assert s.objects.count == int(fed_m // s.objects.spacing_m)
    assert s.time_limit_s == 600.0 + TIME_LIMIT_TAIL_S and s.duration_s == 600.0
    assert load_scenario("shift").objects.count == load_scenario("shift").with_duration(3600.0).objects.count
    with pytest.raises(ValueError, match="duration_s"):
        load_scenario("default").with_duration(0.5)


def test_full_bins_are_changed_and_their_objects_stay_counted(tmp_path):
    s = load_scenario("shift").replace(detector="oracle", bins={"capacity": 2, "changeover_s": 4.0}).with_duration(40.0)
    m = run_episode(s, seed=1, out_dir=tmp_path, video=False)
    assert m["objects"] == s.objects.count >= 6
    assert m["placed_correct"] == m["objects"]
    assert m["bin_changes"] >= 2 and m["bin_wait_s"] == 0.0  # a class' second bin takes over meanwhile
    for change in m["bin_change_log"]:
        assert change["done_s"] - change["requested_s"] == pytest.approx(4.0, abs=0.01)
        assert 1 <= change["objects"] <= 2  # full, or a stand-in sent to be emptied
    placed_in = {}
    for p in m["picks"]:
        placed_in[p["placed_bin"]] = placed_in.get(p["placed_bin"], 0) + 1
        assert p["placed_bin"].split("-")[0] == p["true_class"]
        assert p["rss_mb"] > 0 and p["fed_s_sim"] >= 0
    assert len(placed_in) >= 3  # the second bins were used
    assert m["windows"][0]["fed"] == m["objects"] and m["windows"][0]["placed_correct_rate"] == 1.0
    assert m["rss_end_mb"] > 0 and m["rss_start_mb"] > 0
    from pipelines.health_plot import write_health_png

    assert write_health_png(tmp_path / "health.png", m).stat().st_size > 5000
    assert "health_png" not in m["outputs"]  # shorter than two windows: no plot of its own


def test_soak_records_memory_per_episode_and_compares_with_a_fresh_process(tmp_path):
    from pipelines.soak import soak

    s = load_scenario("default").replace(detector="oracle").with_objects(1)
    result = soak(s, episodes=2, out_dir=tmp_path)
    assert len(result["rss_mb"]) == 3 and all(v > 0 for v in result["rss_mb"])
    assert result["last_episode_identical_to_fresh_process"] is True
    assert (tmp_path / "default_soak.json").is_file()
