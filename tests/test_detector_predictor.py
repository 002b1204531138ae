"""The predictor wrapper and Detection: input checks, weights errors that name the fix, empty results."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from detectors.detection import Detection, Detector, check_rgb
from detectors.model import build_model
from detectors.predictor import MaskRCNNDetector
from detectors.weights_file import REGENERATE, WeightsError, load_weights, save_weights
from graspdemo.cli import main

# Tests share these 2 cores with other jobs: with 2 intra-op threads and one core busy, OpenMP stalls make
# the model several times slower; one thread keeps the suite well under a minute.
torch.set_num_threads(1)

pytestmark = pytest.mark.filterwarnings("ignore:__array__ implementation:DeprecationWarning")  # pycocotools, numpy 2

H, W = 240, 320
CLASSES = ("box", "cylinder")


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("weights") / "untrained.safetensors"
    save_weights(build_model(len(CLASSES) + 1, (H, W)), path, CLASSES, {"note": "untrained, for tests"})
    return path


@pytest.fixture(scope="module")
def detector(weights):
    return MaskRCNNDetector.load(weights)


def test_weights_file_names_its_architecture(weights):
    config, classes, state = load_weights(weights)
    assert classes == CLASSES and config.num_classes == 3 and config.image_size_hw == (H, W)
    assert "backbone.body.0.0.weight" in state


def test_detector_satisfies_the_interface(detector):
    assert isinstance(detector, Detector)
    assert detector.classes == CLASSES and not detector.model.training


@pytest.mark.parametrize("frame, expected", [
    (np.zeros((H, W, 3), dtype=np.float32), "dtype float32"),
    (np.zeros((H, W), dtype=np.uint8), r"shape \(240, 320\)"),
    (np.zeros((H, W, 4), dtype=np.uint8), r"shape \(240, 320, 4\)"),
    (np.zeros((480, 640, 3), dtype=np.uint8), r"expected \(240, 320, 3\).*trained at"),
    ([[0, 0, 0]], "numpy array"),
])
def test_bad_frames_say_what_was_expected(detector, frame, expected):
    with pytest.raises(ValueError, match=expected):
        detector.detect(frame)


def test_no_detections_is_an_empty_list(weights):
    strict = MaskRCNNDetector.load(weights, score_threshold=1.0)
    assert strict.detect(np.zeros((H, W, 3), dtype=np.uint8)) == []


def test_a_frame_may_lower_the_score_threshold_for_itself(weights):
    """An untrained model scores its proposals about evenly over the classes: none reach 1.0, many
    reach 0.05; the lowered threshold holds for that frame only."""
    strict = MaskRCNNDetector.load(weights, score_threshold=1.0)
    frame = np.random.default_rng(0).integers(0, 256, (H, W, 3), dtype=np.uint8)
    lowered = strict.detect(frame, min_score=0.05)
    assert lowered and all(d.score >= 0.05 for d in lowered)
    assert strict.detect(frame) == [] and strict.model.roi_heads.score_thresh == 1.0
    with pytest.raises(ValueError, match="min_score: got 1.5"):
        strict.detect(frame, min_score=1.5)


def test_evaluating_a_model_that_finds_nothing(weights, tmp_path):
    from detectors.coco_dataset import CocoSegmentation
    from detectors.engine import evaluate
    from detectors.synthetic import write_synthetic_dataset

    data = write_synthetic_dataset(tmp_path / "d", {"train": 1, "test": 2}, seed=4)
    strict = MaskRCNNDetector.load(weights, score_threshold=1.0)
    test = CocoSegmentation(data, "test")
    test.classes = CLASSES  # same count as the synthetic classes; names do not matter here
    m = evaluate(strict.model, test, torch.device("cpu"))
    assert m["mask_ap50"] == 0.0 and m["agnostic_mask_ap50_heldout"] == 0.0 and m["frames"] == 2


def test_missing_weights_name_the_file_and_the_command(tmp_path):
    missing = tmp_path / "nope.safetensors"
    with pytest.raises(WeightsError) as info:
        MaskRCNNDetector.load(missing)
    assert str(missing) in str(info.value) and REGENERATE in str(info.value)
    assert REGENERATE == "graspdemo train --data DIR --out FILE"


def test_corrupt_and_foreign_weights_name_the_command(tmp_path):
    corrupt = tmp_path / "corrupt.safetensors"
    corrupt.write_bytes(b"\x00\x01not a safetensors file" * 10)
    foreign = tmp_path / "foreign.safetensors"
    save_file({"w": torch.zeros(2)}, str(foreign))
    for path in (corrupt, foreign):
        with pytest.raises(WeightsError, match="graspdemo train --data DIR --out FILE") as info:
            MaskRCNNDetector.load(path)
        assert str(path) in str(info.value)


def test_truncated_weights_name_the_command(weights, tmp_path):
    cut = tmp_path / "cut.safetensors"
    cut.write_bytes(weights.read_bytes()[:100_000])
    with pytest.raises(WeightsError, match="graspdemo train"):
        MaskRCNNDetector.load(cut)


def test_cli_missing_weights_is_one_line_naming_the_command(tmp_path, capsys):
    assert main(["eval-detector", "--weights", str(tmp_path / "w.safetensors"), "--data", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "graspdemo train --data DIR --out FILE" in err


def test_detection_checks_its_fields():
    mask = np.zeros((4, 5), dtype=bool)
    d = Detection("box", 1, 1.0, [0, 0, 2, 3], mask)  # an oracle twin's score
    assert d.box_xyxy.dtype == np.float64 and d.area_px == 0
    with pytest.raises(ValueError):
        d.box_xyxy[0] = 5  # frozen all the way down
    with pytest.raises(ValueError, match="mask"):
        Detection("box", 1, 0.5, [0, 0, 1, 1], mask.astype(np.uint8))
    with pytest.raises(ValueError, match="box_xyxy"):
        Detection("box", 1, 0.5, [0, 0, 1], mask)
    with pytest.raises(ValueError, match="score"):
        Detection("box", 1, 1.5, [0, 0, 1, 1], mask)
    with pytest.raises(ValueError, match="label"):
        Detection("box", 0, 0.5, [0, 0, 1, 1], mask)


def test_check_rgb_accepts_any_size_without_expectation():
    frame = np.zeros((10, 12, 3), dtype=np.uint8)
    assert check_rgb(frame) is frame


def test_scoring_is_named_in_the_error(weights):
    with pytest.raises(ValueError, match="scoring: got 'best'"):
        MaskRCNNDetector.load(weights, scoring="best")
    assert MaskRCNNDetector.load(weights, scoring="objectness").model.roi_heads.scoring == "objectness"
