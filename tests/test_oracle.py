"""The oracle detector: detections are the segmentation buffer's instances of the cell's classes."""

import numpy as np
import pytest

from app.sim.config import CellConfig
from app.sim.world import World
from detectors.detection import Detection
from detectors.oracle import OracleDetector, RGBFrameDetector, frame_detector


@pytest.fixture(scope="module")
def scene():
    with World(CellConfig(), rng=np.random.default_rng(7)) as world:
        top = world.conveyor.config.top_height_m
        box = world.spawn("box", (1.0, -0.1), 0.4, bottom_z=top)
        sphere = world.spawn("sphere", (1.0, 0.1), 0.0, bottom_z=top)
        mug = world.spawn("mug", (1.1, 0.2), 0.0, bottom_z=top)  # a class the cell does not sort
        frame = world.camera.render(world.steps)
        oracle = OracleDetector.for_world(world)
        detections = oracle.detect(frame)
        yield world, frame, detections, {"box": box.body, "sphere": sphere.body, "mug": mug.body}


def test_detections_are_the_visible_pixels_of_each_class_object(scene):
    world, frame, detections, bodies = scene
    assert [d.class_name for d in detections] == ["box", "sphere"]
    for d in detections:
        mask = frame.segmentation == bodies[d.class_name]
        assert np.array_equal(d.mask, mask) and d.mask.sum() > 100
        assert d.score == 1.0
        assert d.label == world.config.classes.index(d.class_name) + 1
        v, u = np.nonzero(mask)
        assert d.box_xyxy.tolist() == [u.min(), v.min(), u.max() + 1, v.max() + 1]
    # the robot, the belt and the mug (not a cell class) are in view but not detected
    assert (frame.segmentation == world.robot).any() and (frame.segmentation == bodies["mug"]).any()


def test_mapping_classes_and_minimum_area(scene):
    world, frame, _, bodies = scene
    oracle = OracleDetector(("sphere", "mug"), {bodies["mug"]: "mug", bodies["sphere"]: "sphere"})
    found = oracle.detect(frame)
    assert sorted((d.class_name, d.label) for d in found) == [("mug", 2), ("sphere", 1)]
    big = int(max(d.area_px for d in found))
    assert OracleDetector(("sphere", "mug"), {bodies["mug"]: "mug"}, min_area_px=big + 1).detect(frame) == []
    empty = np.full(frame.segmentation.shape, -1, dtype=np.int32)
    assert oracle.detect_segmentation(empty) == []


def test_bad_input_is_rejected(scene):
    _, frame, _, _ = scene
    oracle = OracleDetector(("box",), {})
    with pytest.raises(ValueError, match="segmentation"):
        oracle.detect_segmentation(frame.segmentation.astype(np.float32))
    with pytest.raises(ValueError, match="classes"):
        OracleDetector((), {})
    with pytest.raises(ValueError, match="min_area_px"):
        OracleDetector(("box",), {}, min_area_px=0)
    with pytest.raises(ValueError, match="Detector"):
        frame_detector(object())


class _RGBOnly:
    """A Detector (detect(rgb)) that records what it was given."""

    classes = ("box",)

    def __init__(self):
        self.seen = []

    def detect(self, rgb):
        self.seen.append(rgb)
        mask = np.zeros(rgb.shape[:2], dtype=bool)
        mask[:2, :2] = True
        return [Detection("box", 1, 0.9, np.array([0.0, 0.0, 2.0, 2.0]), mask)]


def test_both_detectors_are_driven_by_frames(scene):
    world, frame, detections, _ = scene
    oracle = OracleDetector.for_world(world)
    assert frame_detector(oracle) is oracle
    learned = _RGBOnly()
    wrapped = frame_detector(learned)
    assert isinstance(wrapped, RGBFrameDetector) and wrapped.classes == ("box",)
    assert frame_detector(wrapped) is wrapped
    assert len(wrapped.detect(frame)) == 1 and learned.seen[0] is frame.rgb
    assert [d.class_name for d in oracle.detect(frame)] == [d.class_name for d in detections]
