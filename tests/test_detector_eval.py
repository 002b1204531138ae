"""COCO plumbing: ground truth fed back as predictions scores AP = 1; the held-out rules do what they say."""

from __future__ import annotations

import numpy as np
import pytest

from detectors.coco_dataset import CocoSegmentation
from detectors.coco_eval import mask_ap, split_metrics
from detectors.coco_format import decode_mask, encode_mask
from detectors.synthetic import CLASSES, write_synthetic_dataset

# pycocotools 2.0.x decode under numpy 2: a DeprecationWarning about __array__(copy=...), harmless.
pytestmark = pytest.mark.filterwarnings("ignore:__array__ implementation:DeprecationWarning")


@pytest.fixture(scope="module")
def test_split(tmp_path_factory):
    root = write_synthetic_dataset(tmp_path_factory.mktemp("eval"), {"train": 1, "test": 4}, seed=11)
    return CocoSegmentation(root, "test").coco


def as_predictions(annotations, score=1.0, category=None):
    return [{"image_id": a["image_id"], "category_id": category or a["category_id"], "score": score,
             "segmentation": a["segmentation"]} for a in annotations]


def test_ground_truth_as_predictions_scores_one(test_split):
    m = split_metrics(test_split, as_predictions(test_split["annotations"]), num_classes=len(CLASSES))
    assert m["mask_ap50"] == pytest.approx(1.0)
    assert m["mask_ap"] == pytest.approx(1.0)
    assert m["agnostic_mask_ap50_heldout"] == pytest.approx(1.0)
    assert m["agnostic_mask_ap_heldout"] == pytest.approx(1.0)
    assert m["frames"] == 4 and m["frames_heldout"] == 4 and m["objects_heldout"] == 4
    assert m["agnostic_mask_ap50_heldout_by_identity"] and all(
        v == pytest.approx(1.0) for v in m["agnostic_mask_ap50_heldout_by_identity"].values())


def test_no_predictions_score_zero(test_split):
    m = split_metrics(test_split, [], num_classes=len(CLASSES))
    assert m["mask_ap50"] == 0.0 and m["agnostic_mask_ap50_heldout"] == 0.0


def test_seen_objects_only_finds_nothing_held_out(test_split):
    seen = [a for a in test_split["annotations"] if not a.get("heldout")]
    m = split_metrics(test_split, as_predictions(seen), num_classes=len(CLASSES))
    assert m["mask_ap50"] == pytest.approx(1.0)
    assert m["agnostic_mask_ap50_heldout"] == 0.0  # seen objects are ignore regions there, not hits
    assert all(v == 0.0 for v in m["agnostic_mask_ap50_heldout_by_identity"].values())


def test_detections_on_heldout_objects_are_ignored_for_seen_classes_only(test_split):
    seen = [a for a in test_split["annotations"] if not a.get("heldout")]
    heldout = [a for a in test_split["annotations"] if a.get("heldout")]
    # The model calls every held-out triangle a "rectangle", more confidently than its real finds.
    preds = as_predictions(seen, score=0.5) + as_predictions(heldout, score=0.9, category=1)
    m = split_metrics(test_split, preds, num_classes=len(CLASSES))
    assert m["mask_ap50"] == pytest.approx(1.0)  # ignore regions: neither hits nor false positives
    assert m["mask_ap50_heldout_as_fp"] < 0.9  # the strict variant pays for them
    assert m["agnostic_mask_ap50_heldout"] == pytest.approx(1.0)  # class-agnostic: a hit whatever the label


def test_wrong_class_and_shifted_masks_lose_ap(test_split):
    seen = [a for a in test_split["annotations"] if not a.get("heldout")]
    wrong = as_predictions(seen, category=None)
    for p in wrong:
        p["category_id"] = 3 - p["category_id"]  # swap rectangle <-> ellipse
    gt = {**test_split, "annotations": seen, "categories": test_split["categories"][:2]}
    assert mask_ap(gt, wrong)["ap50"] == 0.0
    # A mask cut to a fraction of its area is a miss at IoU 0.5.
    shrunk = []
    for a in seen:
        m = decode_mask(a["segmentation"])
        ys, xs = np.nonzero(m)
        keep = np.zeros_like(m)
        keep[ys[: len(ys) // 3], xs[: len(xs) // 3]] = True
        shrunk.append({**as_predictions([a])[0], "segmentation": encode_mask(keep)})
    assert mask_ap(gt, shrunk)["ap50"] < 0.1


def test_heldout_metrics_score_the_objectness_detections_when_given(test_split):
    seen = [a for a in test_split["annotations"] if not a.get("heldout")]
    m = split_metrics(test_split, as_predictions(seen), num_classes=len(CLASSES),
                      objectness_results=as_predictions(test_split["annotations"], score=0.8, category=1))
    assert m["agnostic_scoring"] == "objectness"
    assert m["agnostic_mask_ap50_heldout"] == pytest.approx(1.0)  # from the objectness detections
    assert m["agnostic_mask_ap50_heldout_class_scores"] == 0.0  # from the per-class ones
    assert m["mask_ap50"] == pytest.approx(1.0)  # seen classes: the per-class detections
    assert m["objectness_mask_ap50"] < 0.9  # every objectness detection labelled class 1
    plain = split_metrics(test_split, as_predictions(seen), num_classes=len(CLASSES))
    assert plain["agnostic_scoring"] == "class" and "objectness_mask_ap50" not in plain
