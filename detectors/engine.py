"""One training epoch and one evaluation pass (after torchvision's references/detection/engine.py)."""

from __future__ import annotations

import math
import time

import numpy as np
import torch
from tqdm import tqdm

from detectors.coco_eval import prediction_records, split_metrics
from detectors.model import set_scoring


class NonFiniteLossError(FloatingPointError):
    """A loss went NaN or infinite: the run stops here rather than train on garbage."""


def _to_device(images, targets, device):
    images = [im.to(device, non_blocking=True) for im in images]
    targets = [{k: v.to(device, non_blocking=True) if torch.is_tensor(v) else v for k, v in t.items()}
               for t in targets]
    return images, targets


def train_one_epoch(model, optimizer, scheduler, loader, device, epoch: int, progress: bool = True,
                    max_grad_norm: float | None = 10.0) -> dict:
    """One pass over ``loader``; ``scheduler`` steps every iteration. Returns mean losses and timing.

    Raises NonFiniteLossError naming the epoch, iteration and every loss term when the summed loss
    is not finite. max_grad_norm: gradient-norm clip (None: off), against early spikes from random init.
    """
    model.train()
    sums: dict[str, float] = {}
    n = 0
    t0 = time.perf_counter()
    bar = tqdm(loader, desc=f"epoch {epoch}", unit="it", disable=not progress, leave=False, dynamic_ncols=True)
    for iteration, (images, targets) in enumerate(bar):
        images, targets = _to_device(images, targets, device)
        loss_dict = model(images, targets)
        loss = sum(loss_dict.values())
        value = float(loss.detach())
        if not math.isfinite(value):
            terms = {k: float(v.detach()) for k, v in loss_dict.items()}
            raise NonFiniteLossError(f"non-finite loss {value} at epoch {epoch}, iteration {iteration} "
                                     f"(lr {optimizer.param_groups[0]['lr']:.3g}): {terms}; stopping")
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(model.parameters(), max_grad_norm)
        optimizer.step()
        scheduler.step()
        n += 1
        sums["loss"] = sums.get("loss", 0.0) + value
        for k, v in loss_dict.items():
            sums[k] = sums.get(k, 0.0) + float(v.detach())
        bar.set_postfix(loss=f"{value:.3f}", lr=f"{optimizer.param_groups[0]['lr']:.2g}")
    seconds = time.perf_counter() - t0
    return {**{k: v / max(n, 1) for k, v in sums.items()}, "iterations": n, "seconds": seconds,
            "s_per_iteration": seconds / max(n, 1)}


@torch.inference_mode()
def predict(model, dataset, device, mask_threshold: float = 0.5, progress: bool = False,
            desc: str = "eval") -> tuple[list[dict], list[float]]:
    """COCO result records for every frame of ``dataset`` and each frame's model time [ms] (batch of one)."""
    model.eval()
    results: list[dict] = []
    times_ms: list[float] = []
    for index in tqdm(range(len(dataset)), desc=desc, unit="frame", disable=not progress, leave=False):
        image, target = dataset[index]
        image = image.to(device)
        if device.type == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        out = model([image])[0]
        if device.type == "cuda":
            torch.cuda.synchronize()
        times_ms.append((time.perf_counter() - t0) * 1000.0)
        masks = (out["masks"][:, 0] > mask_threshold).cpu().numpy()
        keep = masks.any(axis=(1, 2))  # a mask that thresholds to nothing is no object
        results += prediction_records(target["image_id"], masks[keep], out["labels"].cpu().numpy()[keep],
                                      out["scores"].cpu().numpy()[keep])
    return results, times_ms


def predict_both(model, dataset, device, mask_threshold: float = 0.5, progress: bool = False,
                 desc: str = "eval") -> tuple[list[dict], list[dict], list[float]]:
    """The per-class and the objectness detections of every frame (detectors.model.set_scoring),
    and the per-class pass's model time per frame [ms]; the model is left scoring as it was."""
    was = getattr(model.roi_heads, "scoring", "class")
    try:
        set_scoring(model, "class")
        results, times_ms = predict(model, dataset, device, mask_threshold, progress, desc)
        set_scoring(model, "objectness")
        objectness, _ = predict(model, dataset, device, mask_threshold, progress, desc + " (objectness)")
    finally:
        set_scoring(model, was)
    return results, objectness, times_ms


def evaluate(model, dataset, device, progress: bool = False, desc: str = "eval") -> dict:
    """Mask metrics of ``model`` on a CocoSegmentation split (detectors.coco_eval: seen classes from
    the per-class detections, held-out objects from the objectness ones) plus model time per frame."""
    results, objectness, times_ms = predict_both(model, dataset, device, progress=progress, desc=desc)
    metrics = split_metrics(dataset.coco, results, num_classes=len(dataset.classes), objectness_results=objectness)
    metrics["model_ms_median"] = float(np.median(times_ms)) if times_ms else None
    return metrics
