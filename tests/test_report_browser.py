"""The sweep report in a real browser: headless Chromium opens the page from the file system,
its screenshot is not blank, and the episode's video, referenced by a relative path, loads and
plays. The page references nothing else outside itself."""

import json
import re
import shutil
import subprocess

import numpy as np
import pytest

from pipelines.scenario import load_scenario
from pipelines.sweep import run_sweep

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (Debian: apt-get install "
                                                          "chromium; `make` installs it when run as root)")
TIMEOUT_S = 120
# Records the video's state into the page each time it changes, for --dump-dom to read.
PROBE = """<pre id="probe">no event</pre><script>
const video = document.querySelector("video");
const probe = document.getElementById("probe");
let furthest = 0;
function note(event) {
  furthest = Math.max(furthest, video.currentTime);
  probe.textContent = JSON.stringify({event: event.type, readyState: video.readyState, currentTime: furthest,
    duration: video.duration, width: video.videoWidth, height: video.videoHeight,
    error: video.error && video.error.code});
}
for (const type of ["loadedmetadata", "loadeddata", "canplay", "playing", "timeupdate", "error"]) {
  video.addEventListener(type, note);
}
video.muted = true;
video.play().catch(err => { probe.textContent = "play() failed: " + err; });
</script>"""


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from cell_calibration import write_cell_calibration

    tmp = tmp_path_factory.mktemp("report")
    calibration = str(write_cell_calibration(tmp / "calibration.json"))
    scenario = load_scenario("default").with_objects(1).replace(detector="oracle", video={"fps": 10.0})
    summary = run_sweep(scenario, [0], tmp / "out", video=True, calibration_file=calibration)
    path = next(p for p in summary["outputs"] if p.endswith("_report.html"))
    return tmp, path


def _chromium(tmp, *args) -> subprocess.CompletedProcess:
    command = [CHROMIUM, "--headless", "--disable-gpu", "--no-sandbox", "--hide-scrollbars",
               f"--user-data-dir={tmp / 'chromium-profile'}", *args]
    return subprocess.run(command, capture_output=True, text=True, timeout=TIMEOUT_S)


def test_the_report_references_only_itself_and_the_videos(report):
    from pathlib import Path

    _, path = report
    page = Path(path).read_text()
    sources = re.findall(r'(?:src|href)="([^"]+)"', page)
    assert sources
    assert not [s for s in sources if re.match(r"[a-z]+://", s)], "no URL outside the page"
    files = [s for s in sources if not s.startswith("data:")]
    assert any(s.endswith(".mp4") for s in files)
    assert all((Path(path).parent / s).is_file() for s in files), files
    assert "<video" in page and page.count("data:image/png;base64,") == 2


def test_the_report_screenshot_is_not_blank(report):
    import imageio.v3 as iio

    tmp, path = report
    shot = tmp / "report.png"
    _chromium(tmp, f"--screenshot={shot}", "--window-size=1280,2000", f"file://{path}")
    image = iio.imread(shot)[..., :3].astype(float)
    assert image.shape[:2] == (2000, 1280)
    assert image.std() > 20, "a page of one colour"
    background = np.median(image.reshape(-1, 3), axis=0)
    assert np.mean(np.abs(image - background).sum(axis=-1) > 30) > 0.05, "almost nothing drawn"


def test_the_reports_video_plays(report):
    from pathlib import Path

    tmp, path = report
    probe = Path(path).with_name("probe.html")
    probe.write_text(Path(path).read_text().replace("</body>", PROBE + "</body>"))
    result = _chromium(tmp, "--autoplay-policy=no-user-gesture-required", "--virtual-time-budget=4000", "--dump-dom",
                       f"file://{probe}")
    text = re.search(r'<pre id="probe">([^<]*)</pre>', result.stdout).group(1)
    state = json.loads(text) if text.startswith("{") else {"failure": text}
    assert state.get("error") is None and state.get("readyState", 0) >= 2, state
    assert (state["width"], state["height"]) == (1280, 720)
    assert state["currentTime"] > 0.5, state
