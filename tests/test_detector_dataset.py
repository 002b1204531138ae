"""The dataset format: writer -> reader round trip on a tiny synthetic dataset, transforms, format checks."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from detectors.coco_dataset import CocoSegmentation, collate
from detectors.coco_format import SplitWriter, decode_mask, encode_mask, mask_bbox_xywh, read_split
from detectors.synthetic import CLASSES, synthetic_frame, write_synthetic_dataset
from detectors.transforms import ColorJitter, RandomHorizontalFlip

# pycocotools 2.0.x decode under numpy 2: a DeprecationWarning about __array__(copy=...), harmless.
pytestmark = pytest.mark.filterwarnings("ignore:__array__ implementation:DeprecationWarning")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return write_synthetic_dataset(tmp_path_factory.mktemp("tiny"), {"train": 4, "val": 1, "test": 2}, seed=3)


def test_rle_round_trip(rng):
    mask = rng.random((24, 32)) > 0.6
    rle = encode_mask(mask)
    assert isinstance(rle["counts"], str) and rle["size"] == [24, 32]
    json.dumps(rle)
    np.testing.assert_array_equal(decode_mask(rle), mask)


def test_mask_bbox_is_the_tight_pixel_extent():
    mask = np.zeros((24, 32), dtype=bool)
    mask[5:9, 10:20] = True  # rows 5..8, columns 10..19
    assert mask_bbox_xywh(mask) == [10.0, 5.0, 10.0, 4.0]
    with pytest.raises(ValueError, match="empty"):
        mask_bbox_xywh(np.zeros((4, 4), dtype=bool))


def test_reader_returns_torchvision_detection_format(tiny):
    ds = CocoSegmentation(tiny, "train")
    assert len(ds) == 4 and ds.classes == CLASSES and ds.image_size_hw == (240, 320)
    image, target = ds[0]
    assert image.dtype == torch.float32 and image.shape == (3, 240, 320)
    assert 0.0 <= float(image.min()) and float(image.max()) <= 1.0
    n = len(target["labels"])
    assert n >= 1 and target["labels"].dtype == torch.int64
    assert torch.all((target["labels"] >= 1) & (target["labels"] <= len(CLASSES)))
    assert target["boxes"].shape == (n, 4) and target["boxes"].dtype == torch.float32
    assert target["masks"].shape == (n, 240, 320) and target["masks"].dtype == torch.uint8
    assert isinstance(target["image_id"], int)
    for box, mask in zip(target["boxes"], target["masks"]):  # boxes are the masks' tight xyxy extents
        ys, xs = np.nonzero(mask.numpy())
        np.testing.assert_array_equal(box.numpy(), [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])
    images, targets = collate([ds[0], ds[1]])
    assert len(images) == len(targets) == 2


def test_round_trip_keeps_pixels_and_masks(tmp_path):
    rng = np.random.default_rng(0)
    rgb, masks = synthetic_frame(rng, (48, 64), ["rectangle", "ellipse"], size_px=(10, 20))
    w = SplitWriter(tmp_path, "train", CLASSES)
    w.add(rgb, masks + [np.zeros((48, 64), bool)], ["rectangle", "ellipse", "ellipse"])  # empty mask: skipped
    w.close()
    (tmp_path / "dataset.json").write_text(json.dumps({"classes": list(CLASSES)}))
    ds = CocoSegmentation(tmp_path, "train")
    np.testing.assert_array_equal(ds.read_rgb(0), rgb)  # PNG is lossless, RGB order kept
    _, target = ds[0]
    kept = [m for m in masks if m.any()]
    np.testing.assert_array_equal(target["masks"].numpy().astype(bool), np.stack(kept))
    assert target["labels"].tolist() == [1, 2][: len(kept)]


def test_heldout_objects_only_in_eval_splits_and_excluded_by_default(tiny):
    test = CocoSegmentation(tiny, "test")
    with_heldout = CocoSegmentation(tiny, "test", include_heldout=True)
    n_heldout = sum(a.get("heldout", False) for a in test.coco["annotations"])
    assert n_heldout == 2  # one triangle per test frame
    total = sum(len(test[i][1]["labels"]) for i in range(len(test)))
    assert sum(len(with_heldout[i][1]["labels"]) for i in range(len(test))) == total + n_heldout
    assert not any(a.get("heldout", False) for a in read_split(tiny, "train")["annotations"])


def test_format_errors_name_the_problem(tiny, tmp_path):
    with pytest.raises(ValueError, match="dataset.json not found"):
        CocoSegmentation(tmp_path, "train")
    with pytest.raises(ValueError, match="split"):
        CocoSegmentation(tiny, "holdout")
    bad = json.loads((tiny / "test" / "annotations.json").read_text())
    for a in bad["annotations"]:
        a.pop("heldout", None)
    d = tmp_path / "bad"
    (d / "test").mkdir(parents=True)
    (d / "dataset.json").write_text((tiny / "dataset.json").read_text())
    (d / "test" / "annotations.json").write_text(json.dumps(bad))
    with pytest.raises(ValueError, match="heldout"):
        read_split(d, "test")


def test_horizontal_flip_moves_boxes_with_masks(tiny):
    image, target = CocoSegmentation(tiny, "train")[1]
    flipped, t = RandomHorizontalFlip(p=1.0)(image, target)
    torch.testing.assert_close(flipped, image.flip(-1))
    for box, mask in zip(t["boxes"], t["masks"]):
        ys, xs = np.nonzero(mask.numpy())
        np.testing.assert_array_equal(box.numpy(), [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])
    same, t2 = RandomHorizontalFlip(p=0.0)(image, target)
    assert same is image and t2 is target


def test_colour_jitter_touches_the_image_only(tiny):
    image, target = CocoSegmentation(tiny, "train")[0]
    torch.manual_seed(0)
    out, t = ColorJitter()(image.clone(), target)
    assert t is target and out.shape == image.shape
    assert 0.0 <= float(out.min()) and float(out.max()) <= 1.0


def test_synthetic_dataset_is_deterministic(tmp_path):
    a = write_synthetic_dataset(tmp_path / "a", {"train": 2}, seed=5)
    b = write_synthetic_dataset(tmp_path / "b", {"train": 2}, seed=5)
    assert (a / "train" / "annotations.json").read_text() == (b / "train" / "annotations.json").read_text()
    np.testing.assert_array_equal(CocoSegmentation(a, "train").read_rgb(1), CocoSegmentation(b, "train").read_rgb(1))
