"""Episode recordings: the [video] keys, the overview camera's framing of every shipped cell, one
short episode's MP4 (H.264, yuv420p, +faststart, frames at the video rate of simulated time) and
Rerun file (read back with rerun's own reader), and the recorder as an observer: the metrics are
the same with and without the recordings."""

import json
import re
import subprocess

import numpy as np
import pytest

from pipelines.cell_overview import OVERVIEW_FOVY_DEG, cell_points, frame_points, overview_pose
from pipelines.episode import run_episode
from pipelines.metrics import without_wall_clock
from pipelines.scenario import SCENARIO_DIR, from_dict, load_scenario

FPS = 10.0  # the episode below: fewer frames than the default 30, the same code
CALIBRATION_OFFSET_M = (0.003, -0.002, 0.0)


@pytest.mark.parametrize("data, match", [
    ({"video": {"fps": 0.5}}, r"video\.fps: got 0\.5; expected a number in \[1\.0, 60\.0\]"),
    ({"video": {"fps": "30"}}, r"video\.fps: got '30'; expected number"),
    ({"video": {"every_steps": 24}},
     r"video\.every_steps: unknown key; valid keys in \[video\]: fps, width_px, height_px"),
    ({"video": {"width_px": 1288}}, r"video\.width_px: got 1288; expected a multiple of 16"),
    ({"video": {"height_px": 1200}}, r"video\.height_px: got 1200; expected a number in \[352, 1088\]"),
])
def test_video_keys_are_checked(data, match):
    with pytest.raises(ValueError, match=match):
        from_dict(data)


def test_the_default_video_is_720p30():
    v = load_scenario("default").video
    assert (v.fps, v.width_px, v.height_px) == (30.0, 1280, 720)


def _projected(T_base_view, points, width_px, height_px):
    from app.sim import pinhole

    K = pinhole.intrinsics(width_px, height_px, OVERVIEW_FOVY_DEG)
    return pinhole.project(K, pinhole.transform_points(np.linalg.inv(T_base_view), points))


def test_frame_points_fits_the_points_tightly():
    rng = np.random.default_rng(0)
    points = rng.uniform([-2, -2, 0], [2, 1, 1.5], size=(60, 3))
    direction = np.array([0.3, -0.6, 0.74])
    T = frame_points(points, direction, 864, 676, OVERVIEW_FOVY_DEG, margin=0.04)
    uv, z = _projected(T, points, 864, 676)
    assert np.all(z > 0)
    assert uv[:, 0].min() >= 0 and uv[:, 0].max() <= 864 and uv[:, 1].min() >= 0 and uv[:, 1].max() <= 676
    # Tight: the points reach the margin on at least one side, and are centred.
    edge = min(uv[:, 0].min(), 864 - uv[:, 0].max(), uv[:, 1].min(), 676 - uv[:, 1].max())
    assert edge < 0.05 * 676
    assert abs((uv[:, 0].min() + uv[:, 0].max()) / 2 - 432) < 5 or abs((uv[:, 1].min() + uv[:, 1].max()) / 2 - 338) < 5


@pytest.mark.parametrize("name", sorted(p.stem for p in SCENARIO_DIR.glob("*.toml")))
def test_the_overview_shows_the_whole_cell(name):
    """Belt, bins (4 in some scenarios) and robot of every shipped cell are in the overview."""
    from app.sim import World

    scenario = load_scenario(name)
    with World(scenario.cell, rng=np.random.default_rng(0)) as world:
        points = cell_points(world)
        assert len(points) >= 8 + 8 * len(world.bins)
        uv, z = _projected(overview_pose(world, 864, 676), points, 864, 676)
    assert np.all(z > 0)
    assert np.all((uv >= 0) & (uv <= [864, 676])), name


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    """One short episode with the video and the Rerun file, and the same without them."""
    from cell_calibration import CAMERA, write_cell_calibration

    tmp = tmp_path_factory.mktemp("recordings")
    # The calibration puts the camera CALIBRATION_OFFSET_M off its true pose.
    eye, target = (np.add(CAMERA.eye_m, CALIBRATION_OFFSET_M), np.add(CAMERA.target_m, CALIBRATION_OFFSET_M))
    calibration = str(write_cell_calibration(tmp / "calibration.json", eye=eye, target=target))
    scenario = load_scenario("default").with_objects(1).replace(detector="oracle", video={"fps": FPS})
    recorded = run_episode(scenario, seed=0, out_dir=tmp / "on", video=True, rerun=True,
                           calibration_file=calibration)
    plain = run_episode(scenario, seed=0, out_dir=tmp / "off", video=False, calibration_file=calibration)
    return recorded, plain, tmp


def test_the_recorder_only_observes(episode):
    recorded, plain, _ = episode
    keys = ("outputs", "video_frames", "video_wall_s", "rerun_wall_s", "render_fps")
    a = {k: v for k, v in without_wall_clock(recorded).items() if k not in keys}
    b = {k: v for k, v in without_wall_clock(plain).items() if k not in keys}
    assert json.dumps(a, sort_keys=True, default=str) == json.dumps(b, sort_keys=True, default=str)
    assert recorded["placed_correct"] == 1


def test_the_video_is_browser_h264_at_the_video_rate_of_simulated_time(episode):
    from imageio_ffmpeg import get_ffmpeg_exe

    recorded, _, tmp = episode
    video = tmp / "on" / "default_seed0.mp4"
    probe = subprocess.run([get_ffmpeg_exe(), "-hide_banner", "-i", str(video)], capture_output=True, text=True).stderr
    assert re.search(r"Video: h264 .*yuv420p.*1280x720", probe), probe
    assert re.search(rf"\b{FPS:g} fps\b", probe), probe
    # Frames at FPS per simulated second, so the file lasts as long as the episode's simulated time.
    assert abs(recorded["video_frames"] - recorded["sim_s"] * FPS) <= 2
    h, m, s = re.search(r"Duration: (\d+):(\d+):([\d.]+)", probe).groups()
    assert abs(int(h) * 3600 + int(m) * 60 + float(s) - recorded["sim_s"]) < 2 / FPS
    data = video.read_bytes()
    assert 0 < data.find(b"moov") < data.find(b"mdat"), "+faststart: the index comes before the frames"


def test_the_rerun_file_has_every_entity(episode):
    from rerun.chunk import RrdReader

    recorded, _, tmp = episode
    path = tmp / "on" / "default_seed0.rrd"
    assert recorded["outputs"]["rerun"] == str(path)
    store = RrdReader(path).store()
    entities = set(store.schema().entity_paths())
    for entity in ("/world/belt", "/world/bins/box", "/world/bins/cylinder", "/world/camera", "/world/camera_true",
                   "/world/camera/rgb", "/world/camera/depth", "/world/camera/segmentation",
                   "/world/perceived/clouds", "/world/perceived/jaws", "/world/grasp", "/world/grasp/jaws",
                   "/world/robot/tcp", "/world/robot/tcp_path", "/robot/joints/joint1", "/robot/joints/joint6",
                   "/events"):
        assert entity in entities, entity
    columns = set(store.schema().column_names())
    for column in ("sim_time", "/world/camera:Pinhole:image_from_camera", "/world/camera_true:Transform3D:translation",
                   "/world/camera/segmentation:SegmentationImage:buffer", "/world/perceived/clouds:Points3D:positions",
                   "/robot/joints/joint1:Scalars:scalars"):
        assert column in columns, column
    texts = []
    for chunk in store.stream():
        if chunk.entity_path == "/events":
            texts += [t for row in chunk.to_record_batch().column("TextLog:text").to_pylist() for t in row]
    assert any("placed in bin cylinder" in t or "placed in bin box" in t for t in texts), texts
    assert texts[-1] == "episode over: 1 of 1 placed in the right bin"


def test_the_rerun_cameras_are_the_calibrated_and_the_true_pose(episode):
    from rerun.chunk import RrdReader

    _, _, tmp = episode
    store = RrdReader(tmp / "on" / "default_seed0.rrd").store()
    translations = {}
    for chunk in store.stream():
        if chunk.entity_path in ("/world/camera", "/world/camera_true"):
            batch = chunk.to_record_batch()
            if "Transform3D:translation" in batch.schema.names:
                translations[chunk.entity_path] = np.array(batch.column("Transform3D:translation").to_pylist()[0][0])
    assert set(translations) == {"/world/camera", "/world/camera_true"}
    assert np.allclose(translations["/world/camera_true"], load_scenario("default").cell.camera.eye_m, atol=1e-6)
    # The calibrated camera is where the calibration put it.
    assert np.allclose(translations["/world/camera"] - translations["/world/camera_true"], CALIBRATION_OFFSET_M,
                       atol=1e-6)
