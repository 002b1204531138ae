"""COCO mask AP with pycocotools, per seen class and class-agnostic on held-out objects.

Two evaluations of one split's predictions (docs/detector.md, "Metrics"):

* seen classes (``mask_ap50``, ``mask_ap``): every frame; ground truth = the non-heldout
  annotations; each held-out object's mask becomes an ignore region (iscrowd) in every class, so a
  detection on an object the model never trained on is neither a hit nor a false positive.
  ``mask_ap50_heldout_as_fp`` repeats AP50 without that allowance.
* held-out, class-agnostic (``agnostic_mask_ap50_heldout``, ``agnostic_mask_ap_heldout``): only
  frames holding at least one held-out object; every category merged into one; ground truth =
  the held-out objects, with the seen objects as ignore regions, so the score says whether the
  model finds objects it has never seen, and pays for hallucinated ones, but not for also finding
  the seen objects beside them. ``agnostic_mask_ap50_heldout_by_identity`` repeats AP50 for each
  held-out identity alone (the other held-out objects become ignore regions too). These score the
  detector's class-agnostic output, its "objectness" detections (detectors.model), when given;
  the ``*_class_scores`` keys score the per-class detections with their labels merged instead
  (one detection per class a region clears the threshold in, scored by that class' probability).
  ``objectness_mask_ap50`` / ``objectness_mask_ap`` are the seen-class metrics of the objectness
  detections (one label each).

Metrics that cannot be measured (no ground truth of that kind) are None.
"""

from __future__ import annotations

import contextlib
import copy
import io

import numpy as np
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from detectors.coco_format import encode_mask


def prediction_records(image_id: int, masks: np.ndarray, labels: np.ndarray, scores: np.ndarray) -> list[dict]:
    """One frame's detections as COCO result records: masks (N, H, W) bool, labels (N,), scores (N,)."""
    return [{"image_id": int(image_id), "category_id": int(label), "score": float(score),
             "segmentation": encode_mask(mask)} for mask, label, score in zip(masks, labels, scores)]


def _coco(dataset: dict) -> COCO:
    coco = COCO()
    coco.dataset = dataset
    with contextlib.redirect_stdout(io.StringIO()):
        coco.createIndex()
    return coco


def _results_coco(gt: dict, results: list[dict]) -> COCO:
    """Detections as a COCO object (what COCO.loadRes builds, without its empty-list failure)."""
    anns = []
    for k, r in enumerate(results, start=1):
        rle = {"size": r["segmentation"]["size"], "counts": r["segmentation"]["counts"]}
        if isinstance(rle["counts"], str):
            rle["counts"] = rle["counts"].encode("ascii")
        anns.append({**r, "id": k, "iscrowd": 0, "area": float(mask_utils.area(rle)),
                     "bbox": [float(v) for v in mask_utils.toBbox(rle)]})
    return _coco({"images": gt["images"], "categories": gt["categories"], "annotations": anns})


def mask_ap(gt: dict, results: list[dict], image_ids: list[int] | None = None) -> dict:
    """pycocotools segm AP: {"ap": AP@[.50:.95], "ap50": AP@.50}, None where no ground truth counts."""
    coco_gt = _coco(gt)
    coco_dt = _results_coco(gt, results)
    ev = COCOeval(coco_gt, coco_dt, iouType="segm")
    if image_ids is not None:
        ev.params.imgIds = sorted(image_ids)
    with contextlib.redirect_stdout(io.StringIO()):
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    ap, ap50 = (float(v) for v in ev.stats[:2])
    return {"ap": None if ap < 0 else ap, "ap50": None if ap50 < 0 else ap50}


def _ignore(ann: dict, category_id: int, new_id: int) -> dict:
    return {**ann, "id": new_id, "category_id": category_id, "iscrowd": 1}


def seen_class_ground_truth(gt: dict, num_classes: int, heldout_ignored: bool = True) -> dict:
    """Ground truth for the per-class metric: categories 1..C, held-out objects as ignore regions in each."""
    cats = [c for c in gt["categories"] if 1 <= c["id"] <= num_classes]
    anns = [copy.deepcopy(a) for a in gt["annotations"] if not a.get("heldout", False)]
    next_id = max((a["id"] for a in gt["annotations"]), default=0) + 1
    if heldout_ignored:
        for a in gt["annotations"]:
            if a.get("heldout", False):
                for c in cats:
                    anns.append(_ignore(a, c["id"], next_id))
                    next_id += 1
    return {"images": gt["images"], "categories": cats, "annotations": anns}


def agnostic_heldout_ground_truth(gt: dict) -> tuple[dict, list[int]]:
    """Ground truth for the class-agnostic held-out metric, and the frames it covers."""
    frames = sorted({a["image_id"] for a in gt["annotations"] if a.get("heldout", False)})
    keep = set(frames)
    anns = []
    for a in gt["annotations"]:
        if a["image_id"] in keep:
            b = {**copy.deepcopy(a), "category_id": 1}
            if not a.get("heldout", False):
                b["iscrowd"] = 1
            anns.append(b)
    images = [im for im in gt["images"] if im["id"] in keep]
    return {"images": images, "categories": [{"id": 1, "name": "object"}], "annotations": anns}, frames


def _agnostic(gt: dict, results: list[dict]) -> dict:
    """Held-out class-agnostic AP (all frames with a held-out object, and per identity)."""
    agnostic_gt, frames = agnostic_heldout_ground_truth(gt)
    if frames:
        keep = set(frames)
        agnostic = mask_ap(agnostic_gt, [{**r, "category_id": 1} for r in results if r["image_id"] in keep], frames)
    else:
        agnostic = {"ap": None, "ap50": None}
    by_identity = {}
    names = {c["id"]: c["name"] for c in gt["categories"]}
    for identity in sorted({names[a["category_id"]] for a in gt["annotations"] if a.get("heldout", False)}):
        # The other held-out identities become ignore regions, like the seen objects.
        only = {**gt, "annotations": [a if names[a["category_id"]] == identity or not a.get("heldout", False)
                                      else {**a, "heldout": False} for a in gt["annotations"]]}
        only_gt, only_frames = agnostic_heldout_ground_truth(only)
        keep = set(only_frames)
        by_identity[identity] = mask_ap(only_gt, [{**r, "category_id": 1} for r in results if r["image_id"] in keep],
                                        only_frames)["ap50"]
    return {"ap50": agnostic["ap50"], "ap": agnostic["ap"], "by_identity": by_identity, "frames": len(frames)}


def split_metrics(gt: dict, results: list[dict], num_classes: int,
                  objectness_results: list[dict] | None = None) -> dict:
    """All of the split's mask metrics (see the module docstring) from its COCO dict and result
    records: ``results`` the per-class detections, ``objectness_results`` the class-agnostic ones
    (None: the held-out metrics score ``results``)."""
    seen_gt = seen_class_ground_truth(gt, num_classes)

    def seen_ap(records: list[dict]) -> dict:
        return mask_ap(seen_gt, [r for r in records if 1 <= r["category_id"] <= num_classes])

    seen = seen_ap(results)
    strict = mask_ap(seen_class_ground_truth(gt, num_classes, heldout_ignored=False), results)
    by_class = _agnostic(gt, results)
    agnostic = by_class if objectness_results is None else _agnostic(gt, objectness_results)
    heldout = [a for a in gt["annotations"] if a.get("heldout", False)]
    metrics = {
        "mask_ap50": seen["ap50"],
        "mask_ap": seen["ap"],
        "mask_ap50_heldout_as_fp": strict["ap50"],
        "agnostic_mask_ap50_heldout": agnostic["ap50"],
        "agnostic_mask_ap_heldout": agnostic["ap"],
        "agnostic_mask_ap50_heldout_by_identity": agnostic["by_identity"],
        "agnostic_scoring": "class" if objectness_results is None else "objectness",
        "agnostic_mask_ap50_heldout_class_scores": by_class["ap50"],
        "agnostic_mask_ap_heldout_class_scores": by_class["ap"],
        "agnostic_mask_ap50_heldout_by_identity_class_scores": by_class["by_identity"],
        "frames": len(gt["images"]),
        "objects_seen": len(gt["annotations"]) - len(heldout),
        "objects_heldout": len(heldout),
        "frames_heldout": by_class["frames"],
    }
    if objectness_results is not None:
        seen_objectness = seen_ap(objectness_results)
        metrics["objectness_mask_ap50"] = seen_objectness["ap50"]
        metrics["objectness_mask_ap"] = seen_objectness["ap"]
    return metrics
