"""The Ray backend of the sweep: a private local Ray instance gives the same merged summary as the
in-process path for the same seeds, and a bad ``--ray`` address fails fast with a clear error."""

import json
import socket

import pytest

from graspdemo.cli import main
from pipelines.metrics import without_wall_clock
from pipelines.scenario import load_scenario
from pipelines.sweep import run_sweep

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
    written = {name: json.loads((tmp_path / name / "default_summary.json").read_text()) for name in ("here", "ray")}
    assert without_wall_clock(written["ray"]) == without_wall_clock(written["here"])
    assert all((tmp_path / "ray" / f"default_seed{s}.json").is_file() for s in SEEDS)

    import ray

    assert not ray.is_initialized()  # this call started Ray, so it shut it down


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
