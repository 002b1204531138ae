"""``graspdemo eval-detector``: shipped weights on a dataset split, COCO mask AP and CPU time per frame.

Two passes over the split: the AP pass runs the network at the COCO evaluation setting (score
threshold 0.05, up to box_detections_per_img detections), once per scoring (per-class detections
for the seen-class metrics, objectness detections for the held-out class-agnostic ones: see
detectors.model and detectors.coco_eval); the timing pass runs
MaskRCNNDetector.detect() as the application does (score threshold 0.5, input conversion and
mask thresholding included), one frame at a time, and reports the median [ms]; the same
detections say, per held-out identity, what each object was found as (``heldout_found_as``: the
class of the detection with the best mask IoU >= 0.5, or "missed") and the resulting recall.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np
import torch

from detectors.coco_dataset import CocoSegmentation
from detectors.coco_eval import split_metrics
from detectors.coco_format import decode_mask
from detectors.engine import predict_both
from detectors.predictor import MaskRCNNDetector
from detectors.weights_file import read_card

# The detector's acceptance limits (docs/detector.md), on the test split at the camera's resolution.
TARGETS = {"mask_ap50": (">=", 0.95), "mask_ap": (">=", 0.75), "agnostic_mask_ap50_heldout": (">=", 0.90),
           "inference_ms_median": ("<=", 150.0)}
EVAL_SCORE_THRESHOLD = 0.05


def evaluate_detector(weights: str | Path, data: str | Path | None = None, split: str = "test", device: str = "cpu",
                      max_frames: int | None = None, progress: bool = False) -> dict:
    """Metrics of the weights file on ``split`` of ``data`` (default: the data dir in the model card)."""
    detector = MaskRCNNDetector.load(weights, device=device)
    if data is None:
        card = read_card(weights) or {}
        data = card.get("data", {}).get("dir")
        if data is None:
            raise ValueError(f"data: {weights} has no model card naming its dataset; pass --data DIR")
    dataset = CocoSegmentation(data, split)
    # Labels are positions in the class list, so one list must start with the other (e.g. weights
    # trained before the "other" class was appended, scored on data that has it, or the reverse).
    shared = min(len(dataset.classes), len(detector.classes))
    if tuple(dataset.classes)[:shared] != tuple(detector.classes)[:shared]:
        raise ValueError(f"data: {data} has classes {list(dataset.classes)}, the weights {list(detector.classes)}; "
                         "one list must start with the other")
    if len(dataset) and dataset.image_size_hw != detector.input_size_hw:
        raise ValueError(f"data: {data}/{split} frames are {dataset.image_size_hw} (H, W); the weights were trained "
                         f"at {detector.input_size_hw}")
    if max_frames is not None:
        keep = {im["id"] for im in dataset.images[:max_frames]}
        dataset.images = dataset.images[:max_frames]
        dataset.coco = {**dataset.coco, "images": dataset.images,
                        "annotations": [a for a in dataset.coco["annotations"] if a["image_id"] in keep]}

    deployed = detector.model.roi_heads.score_thresh
    detector.model.roi_heads.score_thresh = EVAL_SCORE_THRESHOLD
    try:
        results, objectness, model_ms = predict_both(detector.model, dataset, detector.device,
                                                     detector.mask_threshold, progress=progress, desc="AP pass")
    finally:
        detector.model.roi_heads.score_thresh = deployed
    metrics = split_metrics(dataset.coco, results, num_classes=len(dataset.classes), objectness_results=objectness)

    times_ms, counts = [], []
    names = {c["id"]: c["name"] for c in dataset.coco["categories"]}
    heldout: dict[int, list[dict]] = {}
    for ann in dataset.coco["annotations"]:
        if ann.get("heldout", False):
            heldout.setdefault(ann["image_id"], []).append(ann)
    found_as: dict[str, dict[str, int]] = {}  # held-out identity -> the class it was found as (or "missed")
    for index in range(len(dataset)):
        rgb = dataset.read_rgb(index)
        t0 = time.perf_counter()
        found = detector.detect(rgb)
        times_ms.append((time.perf_counter() - t0) * 1000.0)
        counts.append(len(found))
        for ann in heldout.get(dataset.images[index]["id"], []):
            label = _best_match(decode_mask(ann["segmentation"]), found)
            tally = found_as.setdefault(names[ann["category_id"]], {})
            tally[label] = tally.get(label, 0) + 1
    metrics.update({
        "heldout_found_as": found_as,
        "heldout_recall50_by_identity": {k: 1.0 - v.get("missed", 0) / sum(v.values()) for k, v in found_as.items()},
        "inference_ms_median": statistics.median(times_ms) if times_ms else None,
        "inference_ms_p95": float(np.percentile(times_ms, 95)) if times_ms else None,
        "detections_per_frame_mean": float(np.mean(counts)) if counts else None,
        "model_ms_median_ap_pass": statistics.median(model_ms) if model_ms else None,
        "weights": str(weights), "data": str(data), "split": split, "device": str(detector.device),
        "torch_threads": torch.get_num_threads(), "input_size_hw": list(detector.input_size_hw),
    })
    return metrics


def _best_match(mask: np.ndarray, detections, iou: float = 0.5) -> str:
    """The class of the deployed detection that best overlaps ``mask`` at IoU >= ``iou``, else "missed"."""
    best, label = iou, "missed"
    for d in detections:
        union = np.logical_or(mask, d.mask).sum()
        overlap = np.logical_and(mask, d.mask).sum() / union if union else 0.0
        if overlap >= best:
            best, label = overlap, d.class_name
    return label


def target_lines(metrics: dict) -> list[str]:
    lines = []
    for key, (op, bound) in TARGETS.items():
        v = metrics.get(key)
        if v is None:
            lines.append(f"  {key:28s}        -   target {op} {bound}: not measurable on this split")
            continue
        ok = v >= bound if op == ">=" else v <= bound
        lines.append(f"  {key:28s} {v:8.3f}   target {op} {bound}: {'met' if ok else 'NOT met'}")
    return lines
