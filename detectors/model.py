"""The compact Mask R-CNN: torchvision parts, sized to train from random init on 2 CPU cores.

MobileNetV3-large (BatchNorm: FrozenBatchNorm is an identity from random init) with a
feature pyramid over its stride 4, 8, 16 and 32 blocks (torchvision's stock MobileNet FPN takes
two stride-32 maps, too coarse for objects a few tens of pixels wide), a 64-channel FPN, one
anchor size per level with three aspect ratios, a 256-wide two-layer box head and a two-layer
128-wide mask head. Input frames go in at the camera's resolution (min_size/max_size = the
frame's, never upsampled). Measurements behind these choices: docs/detector.md.

Two ways to score what the box head finds (``set_scoring``): "class", torchvision's, one detection
per region and class whose probability clears the threshold, NMS within each class; and
"objectness", one detection per region scored by the probability that it holds *an* object,
1 - p(background), labelled with its most likely class, NMS across classes. "class" is what the
cell and the seen-class metrics use; "objectness" is the detector's class-agnostic output, what
finding objects of no known class asks for (an unfamiliar object spreads its probability over
several classes, none of which may reach the threshold alone, and comes out once per class).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import torch
from torch import nn
from torchvision.models import mobilenet_v3_large
from torchvision.models.detection import MaskRCNN
from torchvision.models.detection.anchor_utils import AnchorGenerator
from torchvision.models.detection.backbone_utils import BackboneWithFPN
from torchvision.models.detection.faster_rcnn import FastRCNNPredictor, TwoMLPHead
from torchvision.models.detection.mask_rcnn import MaskRCNNHeads, MaskRCNNPredictor
from torchvision.models.detection.roi_heads import RoIHeads
from torchvision.ops import MultiScaleRoIAlign
from torchvision.ops import boxes as box_ops
from torchvision.ops.feature_pyramid_network import LastLevelMaxPool

# MobileNetV3-large `features` blocks whose outputs feed the pyramid, and their strides [px].
BACKBONE_STRIDES = {"1": 2, "3": 4, "6": 8, "12": 16, "16": 32}
SCORINGS = ("class", "objectness")  # see the module docstring


class ScoredRoIHeads(RoIHeads):
    """torchvision's RoIHeads with a choice of detection scoring (``scoring``, one of SCORINGS).

    No state of its own: build_from_config turns the RoIHeads torchvision built into one, so the
    state dict and the weights files are unchanged.
    """

    scoring = "class"
    # With "objectness": per image of the last call, each detection's label share, p(label) /
    # (1 - p(background)), in the order of its detections (the predictor reads it after a call).
    class_shares: list = []

    def postprocess_detections(self, class_logits, box_regression, proposals, image_shapes):
        if self.scoring == "class":
            return super().postprocess_detections(class_logits, box_regression, proposals, image_shapes)
        per_image = [len(p) for p in proposals]
        boxes_all = self.box_coder.decode(box_regression, proposals)  # (N, classes, 4)
        probabilities = torch.softmax(class_logits, -1)
        out_boxes, out_scores, out_labels, out_shares = [], [], [], []
        for boxes, prob, shape in zip(boxes_all.split(per_image), probabilities.split(per_image), image_shapes):
            boxes = box_ops.clip_boxes_to_image(boxes, shape)
            labels = prob[:, 1:].argmax(dim=1) + 1
            scores = 1.0 - prob[:, 0]
            rows = torch.arange(len(boxes), device=boxes.device)
            shares = prob[rows, labels] / scores.clamp_min(1e-12)
            boxes = boxes[rows, labels]  # the label's regression
            keep = torch.where(scores > self.score_thresh)[0]
            boxes, scores, labels, shares = boxes[keep], scores[keep], labels[keep], shares[keep]
            keep = box_ops.remove_small_boxes(boxes, min_size=1e-2)
            boxes, scores, labels, shares = boxes[keep], scores[keep], labels[keep], shares[keep]
            keep = box_ops.nms(boxes, scores, self.nms_thresh)[: self.detections_per_img]
            out_boxes.append(boxes[keep])
            out_scores.append(scores[keep])
            out_labels.append(labels[keep])
            out_shares.append(shares[keep])
        self.class_shares = out_shares
        return out_boxes, out_scores, out_labels


def set_scoring(model: MaskRCNN, scoring: str) -> None:
    """Switch ``model``'s detection scoring: "class" or "objectness" (module docstring)."""
    if scoring not in SCORINGS:
        raise ValueError(f"scoring: got {scoring!r}; expected one of {', '.join(SCORINGS)}")
    if not isinstance(model.roi_heads, ScoredRoIHeads):
        raise TypeError("set_scoring: the model's RoI heads are torchvision's own; build it with "
                        "detectors.model.build_from_config")
    model.roi_heads.scoring = scoring


@dataclass(frozen=True)
class ModelConfig:
    """Everything that fixes the architecture (stored with the weights; the predictor rebuilds from it).

    num_classes: object classes + 1 (background), torchvision's convention. image_size_hw: the
    camera resolution (H, W) [px]; frames are neither up- nor downsampled. backbone_layers: which
    MobileNetV3 blocks feed the FPN (see BACKBONE_STRIDES). anchor_sizes: one size [px] per FPN
    level (the backbone layers plus the max-pool level).
    """

    num_classes: int
    image_size_hw: tuple[int, int] = (240, 320)
    backbone_layers: tuple[str, ...] = ("3", "6", "12", "16")
    fpn_channels: int = 64
    anchor_sizes: tuple[int, ...] = (16, 32, 64, 128, 256)
    aspect_ratios: tuple[float, ...] = (0.5, 1.0, 2.0)
    box_head_dim: int = 256
    mask_head_layers: tuple[int, ...] = (128, 128)
    rpn_pre_nms_top_n_train: int = 1000
    rpn_post_nms_top_n_train: int = 500
    rpn_pre_nms_top_n_test: int = 300
    rpn_post_nms_top_n_test: int = 100
    box_batch_size_per_image: int = 256
    box_detections_per_img: int = 30
    box_score_thresh: float = 0.05

    def __post_init__(self):
        if not isinstance(self.num_classes, int) or self.num_classes < 2:
            raise ValueError(f"ModelConfig.num_classes: got {self.num_classes!r}; expected an integer >= 2 "
                             "(object classes + background)")
        if len(self.image_size_hw) != 2 or min(self.image_size_hw) < 32:
            raise ValueError(f"ModelConfig.image_size_hw: got {self.image_size_hw!r}; expected (H, W) >= 32 px")
        unknown = [n for n in self.backbone_layers if n not in BACKBONE_STRIDES]
        if unknown or not self.backbone_layers:
            raise ValueError(f"ModelConfig.backbone_layers: got {self.backbone_layers!r}; expected names from "
                             f"{list(BACKBONE_STRIDES)}")
        if len(self.anchor_sizes) != len(self.backbone_layers) + 1:
            raise ValueError(f"ModelConfig.anchor_sizes: got {len(self.anchor_sizes)} sizes; expected one per FPN "
                             f"level: {len(self.backbone_layers) + 1} (backbone layers + max-pool level)")

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> ModelConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"ModelConfig: unknown keys {unknown}; valid keys are {sorted(known)}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


def pyramid_options(strides: tuple[int, ...], fpn_channels: int | None = None) -> dict:
    """ModelConfig overrides for a pyramid over the backbone blocks at ``strides`` [px], with anchors
    4 strides wide on every level (the max-pool level: 8x the coarsest stride)."""
    by_stride = {s: name for name, s in BACKBONE_STRIDES.items()}
    bad = [s for s in strides if s not in by_stride]
    if bad or not strides or list(strides) != sorted(set(strides)):
        raise ValueError(f"pyramid strides: got {list(strides)}; expected increasing values from {sorted(by_stride)}")
    options = {"backbone_layers": tuple(by_stride[s] for s in strides),
               "anchor_sizes": tuple(4 * s for s in strides) + (8 * max(strides),)}
    if fpn_channels is not None:
        options["fpn_channels"] = fpn_channels
    return options


def build_backbone(config: ModelConfig) -> BackboneWithFPN:
    """MobileNetV3-large features (random init, BatchNorm) + FPN over ``config.backbone_layers``."""
    features = mobilenet_v3_large(weights=None, norm_layer=nn.BatchNorm2d).features
    last = max(int(n) for n in config.backbone_layers)
    body = nn.Sequential(*list(features.children())[: last + 1])  # drop blocks nothing reads
    return_layers = {name: str(k) for k, name in enumerate(config.backbone_layers)}
    in_channels = [features[int(name)].out_channels for name in config.backbone_layers]
    return BackboneWithFPN(body, return_layers, in_channels, config.fpn_channels, extra_blocks=LastLevelMaxPool())


def build_model(num_classes: int, image_size_hw: tuple[int, int] = (240, 320), **options) -> MaskRCNN:
    """The compact Mask R-CNN, randomly initialised; ``options`` override ModelConfig fields."""
    return build_from_config(ModelConfig(num_classes=num_classes, image_size_hw=tuple(image_size_hw), **options))


def build_from_config(config: ModelConfig) -> MaskRCNN:
    backbone = build_backbone(config)
    C = config.fpn_channels
    levels = [str(k) for k in range(len(config.backbone_layers))]  # RoI pooling skips the max-pool level
    anchors = AnchorGenerator(sizes=tuple((s,) for s in config.anchor_sizes),
                              aspect_ratios=(tuple(config.aspect_ratios),) * len(config.anchor_sizes))
    box_roi_pool = MultiScaleRoIAlign(featmap_names=levels, output_size=7, sampling_ratio=2)
    mask_roi_pool = MultiScaleRoIAlign(featmap_names=levels, output_size=14, sampling_ratio=2)
    box_head = TwoMLPHead(C * 7 * 7, config.box_head_dim)
    box_predictor = FastRCNNPredictor(config.box_head_dim, config.num_classes)
    mask_head = MaskRCNNHeads(C, list(config.mask_head_layers), dilation=1)
    mask_predictor = MaskRCNNPredictor(config.mask_head_layers[-1], config.mask_head_layers[-1], config.num_classes)
    H, W = config.image_size_hw
    model = MaskRCNN(
        backbone,
        num_classes=None,  # the predictors below fix it
        min_size=min(H, W),
        max_size=max(H, W),
        rpn_anchor_generator=anchors,
        rpn_pre_nms_top_n_train=config.rpn_pre_nms_top_n_train,
        rpn_post_nms_top_n_train=config.rpn_post_nms_top_n_train,
        rpn_pre_nms_top_n_test=config.rpn_pre_nms_top_n_test,
        rpn_post_nms_top_n_test=config.rpn_post_nms_top_n_test,
        box_roi_pool=box_roi_pool,
        box_head=box_head,
        box_predictor=box_predictor,
        box_batch_size_per_image=config.box_batch_size_per_image,
        box_detections_per_img=config.box_detections_per_img,
        box_score_thresh=config.box_score_thresh,
        mask_roi_pool=mask_roi_pool,
        mask_head=mask_head,
        mask_predictor=mask_predictor,
    )
    model.roi_heads.__class__ = ScoredRoIHeads  # adds behaviour only (see ScoredRoIHeads)
    model.config = config
    return model


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def state_dict_bytes(model: nn.Module) -> int:
    """Size of the float32 state dict (parameters and buffers) [bytes]: what the weights file holds."""
    return sum(t.numel() * t.element_size() for t in model.state_dict().values())


def device_for(choice: str) -> torch.device:
    """"auto" (CUDA when present), "cpu" or "cuda"."""
    if choice == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if choice == "cuda" and not torch.cuda.is_available():
        raise ValueError("device: 'cuda' asked for, but torch sees no CUDA device; use 'auto' or 'cpu'")
    if choice not in ("cpu", "cuda"):
        raise ValueError(f"device: got {choice!r}; expected one of auto, cpu, cuda")
    return torch.device(choice)
