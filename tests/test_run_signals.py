"""SIGINT and SIGTERM during `graspdemo run` (a subprocess): the episode ends at its next
physics step, its JSON (the finished picks, marked interrupted), its PNG and the summary are
written, one line on stderr, exit 130 / 143; interrupted while calibrating, the run ends at once
and writes nothing."""

import json
import signal
import subprocess
import sys
import time

import pytest
from cell_calibration import write_cell_calibration

COMMAND = [sys.executable, "-m", "graspdemo.cli", "run", "--scenario", "default", "--detector", "oracle",
           "--objects", "2", "--no-video", "--json"]
# What PyBullet's C library prints on stderr by itself when it loads and opens its renderer.
LIBRARY_LINES = ("pybullet build time", "EGL device choice", "argv[0]=")
START_TIMEOUT_S = 90.0  # to the first pick, on a busy machine


def start(tmp_path, *argv):
    return subprocess.Popen([*COMMAND, "--out", str(tmp_path / "out"), *argv], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def our_lines(stderr: str) -> list[str]:
    """stderr without the library's own lines (and without blank ones)."""
    return [line for line in stderr.splitlines() if line.strip() and not line.startswith(LIBRARY_LINES)]


def stop(proc, sig) -> tuple[float, str, str]:
    """Send ``sig``; (seconds to exit, stdout, stderr)."""
    sent = time.monotonic()
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    return time.monotonic() - sent, out.decode(), err.decode()


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_mid_episode_keeps_what_finished(tmp_path, sig, code):
    calibration = write_cell_calibration(tmp_path / "calibration.json")
    proc = start(tmp_path, "--calibration", str(calibration))
    episode = tmp_path / "out" / "default_seed0.json"  # first written after the first attempt
    deadline = time.monotonic() + START_TIMEOUT_S
    while not episode.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no attempt finished in time"
        time.sleep(0.05)
    elapsed, out, err = stop(proc, sig)

    assert proc.returncode == code, err
    assert elapsed < 15.0  # the settle, the JSON, PNG, summary and report (a loaded machine: generous)
    assert "Traceback" not in err and out == ""
    lines = our_lines(err)
    assert len(lines) == 1, err
    assert lines[0].startswith(f"graspdemo run: interrupted ({sig.name}) after 0 of 1 episode(s), seed 0 stopped "
                               "with ")
    data = json.loads(episode.read_text())
    assert data["interrupted"] == sig.name and data["finished"] and data["attempts"]
    assert len(data["picks"]) >= 1 and data["objects"] == 2
    summary = json.loads((tmp_path / "out" / "default_seed0_summary.json").read_text())
    assert summary["interrupted"] == sig.name and summary["seeds"] == [0] and summary["episodes"] == 1
    assert (tmp_path / "out" / "default_seed0.png").stat().st_size > 0
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "default_seed0.json", "default_seed0.png", "default_seed0_report.html",
        "default_seed0_summary.json"]  # no temporaries


def wait_for_library(proc, name: str, timeout_s: float) -> None:
    """Until the process has mapped a shared library whose path holds ``name`` (Linux /proc)."""
    deadline = time.monotonic() + timeout_s
    maps = f"/proc/{proc.pid}/maps"
    while name not in open(maps).read():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"{name} not loaded in time"
        time.sleep(0.05)
    time.sleep(0.3)  # into the calibration's cell


def test_a_signal_while_calibrating_ends_the_run_at_once(tmp_path):
    proc = start(tmp_path)  # calibrates in the cell first: PyBullet loads when it starts
    wait_for_library(proc, "pybullet", START_TIMEOUT_S)
    elapsed, out, err = stop(proc, signal.SIGINT)

    assert proc.returncode == 130, err
    assert elapsed < 2.0
    assert "Traceback" not in err and out == ""
    assert our_lines(err) == ["graspdemo run: interrupted (SIGINT) after 0 of 1 episode(s); no episode finished, "
                              "nothing written"]
    assert not (tmp_path / "out").exists()
