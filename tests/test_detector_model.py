"""The real compact Mask R-CNN, built without weights: a 240x320 forward pass in train and eval mode."""

from __future__ import annotations

import math

import pytest
import torch
from torchvision.ops import FrozenBatchNorm2d

from detectors.model import (
    BACKBONE_STRIDES,
    ModelConfig,
    ScoredRoIHeads,
    build_from_config,
    build_model,
    count_parameters,
    pyramid_options,
    set_scoring,
)

# Tests share these 2 cores with other jobs: with 2 intra-op threads and one core busy, OpenMP stalls make
# the model several times slower; one thread keeps the suite well under a minute.
torch.set_num_threads(1)

H, W = 240, 320


def one_frame_target():
    masks = torch.zeros(2, H, W, dtype=torch.uint8)
    masks[0, 40:100, 30:90] = 1
    masks[1, 150:200, 200:300] = 1
    boxes = torch.tensor([[30.0, 40.0, 90.0, 100.0], [200.0, 150.0, 300.0, 200.0]])
    return {"boxes": boxes, "labels": torch.tensor([1, 2]), "masks": masks}


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    return build_model(num_classes=3, image_size_hw=(H, W))


def test_train_mode_gives_finite_losses(model):
    model.train()
    losses = model([torch.rand(3, H, W)], [one_frame_target()])
    assert set(losses) == {"loss_classifier", "loss_box_reg", "loss_mask", "loss_objectness", "loss_rpn_box_reg"}
    assert all(math.isfinite(float(v.detach())) for v in losses.values())
    sum(losses.values()).backward()
    assert all(p.grad is not None for p in model.backbone.body.parameters())  # nothing frozen


def test_train_mode_accepts_a_frame_without_objects(model):
    model.train()
    empty = {"boxes": torch.zeros(0, 4), "labels": torch.zeros(0, dtype=torch.int64),
             "masks": torch.zeros(0, H, W, dtype=torch.uint8)}
    losses = model([torch.rand(3, H, W)], [empty])
    assert all(math.isfinite(float(v.detach())) for v in losses.values())


def test_eval_mode_returns_the_documented_structure(model):
    model.eval()
    with torch.inference_mode():
        out = model([torch.rand(3, H, W)])
    assert len(out) == 1
    o = out[0]
    n = len(o["scores"])
    assert n <= model.config.box_detections_per_img
    assert o["boxes"].shape == (n, 4) and o["labels"].dtype == torch.int64
    assert o["masks"].shape == (n, 1, H, W)  # at the frame's resolution: no resize on the way out
    assert torch.all((o["labels"] >= 1) & (o["labels"] <= 2))


def test_frames_go_in_at_camera_resolution(model):
    t = model.transform
    assert (min(t.min_size), t.max_size) == (H, W)
    images, _ = t([torch.rand(3, H, W)])
    assert images.image_sizes == [(H, W)]  # neither up- nor downsampled (only padded to /32)


def test_backbone_is_batchnorm_and_pyramid_reaches_stride_4(model):
    modules = list(model.backbone.body.modules())
    assert not any(isinstance(m, FrozenBatchNorm2d) for m in modules)  # an identity from random init
    assert sum(isinstance(m, torch.nn.BatchNorm2d) for m in modules) > 20
    with torch.inference_mode():
        feats = model.backbone(torch.zeros(1, 3, 256, 320))
    strides = sorted(256 // f.shape[-2] for f in feats.values())
    assert strides == [BACKBONE_STRIDES[n] for n in model.config.backbone_layers] + [64]
    # One anchor size per pyramid level, the same number per location everywhere.
    assert len(model.rpn.anchor_generator.sizes) == len(feats)
    assert len(set(model.rpn.anchor_generator.num_anchors_per_location())) == 1


def test_compact_size_fits_the_weights_budget(model):
    assert count_parameters(model) * 4 < 25e6


def test_pyramid_options_pick_layers_and_anchors():
    assert pyramid_options((4, 8, 16, 32)) == {"backbone_layers": ("3", "6", "12", "16"),
                                               "anchor_sizes": (16, 32, 64, 128, 256)}
    assert ModelConfig(num_classes=3).backbone_layers == pyramid_options((4, 8, 16, 32))["backbone_layers"]
    o = pyramid_options((8, 16, 32), fpn_channels=128)
    assert o["anchor_sizes"] == (32, 64, 128, 256) and o["fpn_channels"] == 128
    ModelConfig(num_classes=3, **o)
    for bad in ((3, 8), (16, 8), ()):
        with pytest.raises(ValueError, match="pyramid strides"):
            pyramid_options(bad)


def test_config_round_trips_and_rejects_bad_fields():
    c = ModelConfig(num_classes=7, image_size_hw=(480, 640), fpn_channels=128)
    assert ModelConfig.from_dict(c.to_dict()) == c
    assert count_parameters(build_from_config(c)) > count_parameters(build_model(7, (480, 640)))
    with pytest.raises(ValueError, match="num_classes"):
        ModelConfig(num_classes=1)
    with pytest.raises(ValueError, match="anchor_sizes"):
        ModelConfig(num_classes=3, anchor_sizes=(16, 32))
    with pytest.raises(ValueError, match="unknown keys"):
        ModelConfig.from_dict({"num_classes": 3, "fpn_width": 64})


def _postprocess(model, probabilities, boxes, scoring):
    """The box head's detections for proposals ``boxes`` whose class probabilities are given (zero
    box regression: every class' box is its proposal)."""
    heads = model.roi_heads
    set_scoring(model, scoring)
    try:
        logits = torch.log(torch.tensor(probabilities))
        regression = torch.zeros(len(boxes), 4 * logits.shape[1])
        out = heads.postprocess_detections(logits, regression, [torch.tensor(boxes)], [(H, W)])
    finally:
        set_scoring(model, "class")
    return [t[0].tolist() for t in out]


def test_objectness_scoring_gives_one_detection_per_object():
    torch.manual_seed(0)
    model = build_model(num_classes=4, image_size_hw=(H, W))  # background + 3 classes
    assert isinstance(model.roi_heads, ScoredRoIHeads) and model.roi_heads.scoring == "class"
    model.roi_heads.score_thresh = 0.5
    probabilities = [[0.1, 0.35, 0.30, 0.25],  # an unfamiliar object: no class reaches 0.5
                     [0.4, 0.1, 0.45, 0.05],  # the same object, a slightly shifted proposal
                     [0.2, 0.0001, 0.0001, 0.7998]]  # a familiar one elsewhere
    boxes = [[10.0, 10.0, 60.0, 60.0], [12.0, 12.0, 62.0, 62.0], [150.0, 100.0, 200.0, 160.0]]
    b, scores, labels = _postprocess(model, probabilities, boxes, "class")
    assert labels == [3] and scores == pytest.approx([0.7998])  # the unfamiliar object is lost
    b, scores, labels = _postprocess(model, probabilities, boxes, "objectness")
    assert labels == [1, 3]  # its most likely class; the shifted proposal is suppressed across classes
    assert scores == pytest.approx([0.9, 0.8]) and b == [boxes[0], boxes[2]]
    shares = model.roi_heads.class_shares[0].tolist()  # p(label) / p(any object), per detection
    assert shares == pytest.approx([0.35 / 0.9, 0.7998 / 0.8])


def test_scoring_is_checked_and_leaves_the_weights_alone():
    torch.manual_seed(0)
    model = build_model(num_classes=3, image_size_hw=(H, W))
    keys = sorted(model.state_dict())
    with pytest.raises(ValueError, match="scoring: got 'agnostic'; expected one of class, objectness"):
        set_scoring(model, "agnostic")
    set_scoring(model, "objectness")
    assert sorted(model.state_dict()) == keys
