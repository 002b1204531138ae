"""The sweep's backends: worker processes and a private local Ray instance give the same pick
records and merged summary as the in-process path for the same seeds; a bad ``--ray`` address
fails fast with a clear error; the summary's name carries the seeds."""

import json
import socket

import pytest

from graspdemo.cli import main
from pipelines.metrics import without_wall_clock
from pipelines.scenario import load_scenario
from pipelines.sweep import run_sweep, summary_name

SEEDS = [0, 1]


@pytest.fixture(scope="module")
def short():
    return load_scenario("default").replace(objects={"count": 2}, detector="oracle")


@pytest.fixture
def closed_port():
    """A local TCP port nobody listens on (bound once by the OS, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_ray_local_instance_merges_like_the_in_process_path(short, tmp_path):
    here, on_ray = [], []
    a = run_sweep(short, SEEDS, tmp_path / "here", video=False, on_episode=here.append)
    b = run_sweep(short, SEEDS, tmp_path / "ray", video=False, workers=2, ray_address="local", on_episode=on_ray.append)
    assert b["seeds"] == SEEDS and b["episodes"] == len(SEEDS)
    assert without_wall_clock(b) == without_wall_clock(a)
    by_seed = sorted(on_ray, key=lambda m: m["seed"])
    assert [without_wall_clock(m) for m in by_seed] == [without_wall_clock(m) for m in here]
    name = summary_name("default", SEEDS)
    written = {run: json.loads((tmp_path / run / name).read_text()) for run in ("here", "ray")}
    assert without_wall_clock(written["ray"]) == without_wall_clock(written["here"])
    assert all((tmp_path / "ray" / f"default_seed{s}.json").is_file() for s in SEEDS)

    import ray

    assert not ray.is_initialized()  # this call started Ray, so it shut it down


def test_worker_processes_give_the_same_picks_as_one_process(tmp_path):
    from cell_calibration import write_cell_calibration

    calibration = str(write_cell_calibration(tmp_path / "calibration.json"))
    one = load_scenario("default").replace(objects={"count": 1}, detector="oracle")
    runs = {}
    for workers in (1, 2):
        episodes = []
        summary = run_sweep(one, SEEDS, tmp_path / f"w{workers}", video=False, calibration_file=calibration,
                            workers=workers, on_episode=episodes.append)
        runs[workers] = (summary, sorted(episodes, key=lambda m: m["seed"]))
    (summary_1, episodes_1), (summary_2, episodes_2) = runs[1], runs[2]
    assert [m["seed"] for m in episodes_2] == SEEDS
    assert [without_wall_clock(m["picks"]) for m in episodes_2] == [without_wall_clock(m["picks"]) for m in episodes_1]
    assert all(m["picks"] for m in episodes_1)  # something was picked, not two empty lists
    assert without_wall_clock(summary_2) == without_wall_clock(summary_1)


def test_summary_name_carries_the_seeds():
    assert summary_name("default", [4]) == "default_seed4_summary.json"
    assert summary_name("default", [0, 1, 2]) == "default_seeds0-2_summary.json"
    assert summary_name("default", [0, 3, 7]) == "default_seeds0_3_7_summary.json"


@pytest.mark.parametrize("address", ["nohost", "host:", "host:port", "host:70000", "ray://:10001"])
def test_malformed_ray_address_names_the_option(short, tmp_path, address):
    with pytest.raises(ValueError, match=r"--ray: got .*; expected no value or 'local'"):
        run_sweep(short, SEEDS, tmp_path, video=False, ray_address=address)


def test_unreachable_ray_address_fails_fast_on_the_command_line(tmp_path, closed_port, capsys):
    address = f"127.0.0.1:{closed_port}"
    rc = main(["run", "--detector", "oracle", "--no-video", "--out", str(tmp_path), "--ray", address])
    assert rc == 2
    err = capsys.readouterr().err
    assert f"--ray: cannot reach a Ray cluster at '{address}'" in err and "HOST:PORT of a head node" in err
    assert not list(tmp_path.iterdir())  # no episode ran
