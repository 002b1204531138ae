"""The learned detector behind the Detector interface: owns eval mode, no-grad, device and input format."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from detectors import DEFAULT_WEIGHTS
from detectors.detection import Detection, check_rgb
from detectors.model import ModelConfig, build_from_config, device_for, set_scoring
from detectors.weights_file import REGENERATE, WeightsError, load_weights


class MaskRCNNDetector:
    """Mask R-CNN inference on (H, W, 3) uint8 RGB frames at the resolution it was trained at.

    score_threshold: detections below it are dropped (also inside the network, so their masks are
    never computed); mask_threshold: per-pixel probability above which a pixel is in the mask;
    scoring: "class" (the default: one detection per class, scored by that class' probability) or
    "objectness" (one per object, scored by the probability that it is an object at all, labelled
    with its most likely class: for finding objects of classes the model does not know; see
    detectors.model).
    """

    def __init__(self, model: torch.nn.Module, classes: tuple[str, ...], device: torch.device | str = "cpu",
                 score_threshold: float = 0.5, mask_threshold: float = 0.5, source: str | None = None,
                 scoring: str = "class"):
        if not 0.0 <= score_threshold <= 1.0 or not 0.0 < mask_threshold < 1.0:
            raise ValueError(f"thresholds: got score {score_threshold}, mask {mask_threshold}; expected score in "
                             "[0, 1] and mask in (0, 1)")
        set_scoring(model, scoring)
        self.scoring = scoring
        self.config: ModelConfig = model.config
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.model.roi_heads.score_thresh = score_threshold
        self._classes = tuple(classes)
        self.score_threshold = score_threshold
        self.mask_threshold = mask_threshold
        self.source = source

    @classmethod
    def load(cls, path: str | Path = DEFAULT_WEIGHTS, device: str = "cpu", **options) -> MaskRCNNDetector:
        """From a weights file written by ``graspdemo train``; WeightsError (a ValueError) names the file
        and the command that regenerates it when it is missing, corrupt or does not fit the model."""
        config, classes, state = load_weights(path)
        model = build_from_config(config)
        try:
            model.load_state_dict(state)
        except RuntimeError as exc:
            raise WeightsError(f"weights: {path} does not fit the architecture it names ({str(exc)[:200]}...); "
                               f"regenerate it with `{REGENERATE}`") from exc
        return cls(model, classes, device_for(device), source=str(path), **options)

    @property
    def classes(self) -> tuple[str, ...]:
        return self._classes

    @property
    def input_size_hw(self) -> tuple[int, int]:
        return tuple(self.config.image_size_hw)

    @torch.inference_mode()
    def detect(self, rgb: np.ndarray, min_score: float | None = None) -> list[Detection]:
        """Detections in ``rgb`` (H, W, 3) uint8 RGB, best score first; [] when there are none.
        ``min_score``: this frame's score threshold, in place of ``score_threshold``."""
        check_rgb(rgb, self.input_size_hw)
        threshold = self.score_threshold if min_score is None else float(min_score)
        if not 0.0 <= threshold <= 1.0:
            raise ValueError(f"min_score: got {min_score!r}; expected a score in [0, 1]")
        image = torch.from_numpy(np.ascontiguousarray(rgb)).to(self.device).permute(2, 0, 1).float().div_(255.0)
        self.model.roi_heads.score_thresh = threshold
        try:
            out = self.model([image])[0]
        finally:
            self.model.roi_heads.score_thresh = self.score_threshold
        scores = out["scores"].cpu().numpy()
        labels = out["labels"].cpu().numpy()
        boxes = out["boxes"].cpu().numpy().astype(np.float64)
        masks = (out["masks"][:, 0] > self.mask_threshold).cpu().numpy()
        shares = self.model.roi_heads.class_shares[0].cpu().numpy() if self.scoring == "objectness" \
            else np.ones(len(scores))
        detections = []
        for k in np.argsort(-scores, kind="stable"):
            if scores[k] < threshold or not masks[k].any():
                continue
            detections.append(Detection(class_name=self._classes[labels[k] - 1], label=int(labels[k]),
                                        score=float(scores[k]), box_xyxy=boxes[k], mask=masks[k],
                                        class_share=float(shares[k])))
        return detections
