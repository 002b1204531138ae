"""Architecture measurements for docs/detector.md: params, weights size, CPU inference and training step times.

    python -m detectors.model_bench [--variants compact stock-resnet50 ...] [--threads 2] [--json FILE]

Untrained models (random init, seeded): every proposal clears the 0.05 score threshold, so each
frame carries exactly the allowed number of detections: 30 (box_detections_per_img, the worst
case for the mask head and mask pasting) and 10 (a scene of up to 10 objects under the deployed
0.5 score threshold). Training steps use synthetic frames with 4 objects each.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
import torch
from torch import nn
from torchvision.models.detection import MaskRCNN, maskrcnn_resnet50_fpn
from torchvision.models.detection.anchor_utils import AnchorGenerator
from torchvision.models.detection.backbone_utils import mobilenet_backbone
from torchvision.models.detection.rpn import RPNHead
from torchvision.ops import MultiScaleRoIAlign

from detectors.model import ModelConfig, build_from_config, count_parameters, state_dict_bytes
from detectors.synthetic import synthetic_frame

NUM_CLASSES = 7  # 6 cell classes + background


def _stock_mobilenet_fpn(size_hw):
    """torchvision's own MobileNetV3 FPN (two stride-32 maps + pool) under the compact heads."""
    c = ModelConfig(NUM_CLASSES, size_hw, fpn_channels=256)  # mobilenet_backbone's FPN is 256 wide
    model = build_from_config(c)
    backbone = mobilenet_backbone(backbone_name="mobilenet_v3_large", weights=None, fpn=True, trainable_layers=6,
                                  norm_layer=nn.BatchNorm2d)
    model.backbone = backbone
    model.rpn.anchor_generator = AnchorGenerator(((32, 64, 128, 256, 512),) * 3, ((0.5, 1.0, 2.0),) * 3)
    model.rpn.head = RPNHead(256, 15)
    model.roi_heads.box_roi_pool = MultiScaleRoIAlign(["0", "1"], 7, 2)
    model.roi_heads.mask_roi_pool = MultiScaleRoIAlign(["0", "1"], 14, 2)
    return model


def _stock_resnet50(size_hw):
    H, W = size_hw
    return maskrcnn_resnet50_fpn(weights=None, weights_backbone=None, num_classes=NUM_CLASSES, min_size=min(H, W),
                                 max_size=max(H, W), box_detections_per_img=30)


VARIANTS = {
    "compact": lambda hw: build_from_config(ModelConfig(NUM_CLASSES, hw)),  # the shipped build: FPN 64 wide
    "compact-fpn128": lambda hw: build_from_config(ModelConfig(NUM_CLASSES, hw, fpn_channels=128)),
    "compact-fpn128-stride8": lambda hw: build_from_config(ModelConfig(
        NUM_CLASSES, hw, fpn_channels=128, backbone_layers=("6", "12", "16"), anchor_sizes=(32, 64, 128, 256))),
    "stock-mobilenet-fpn": _stock_mobilenet_fpn,
    "stock-resnet50": _stock_resnet50,
}


def time_inference(model: MaskRCNN, size_hw, frames: int, detections: int = 30) -> tuple[list[float], list[float]]:
    """Per-frame wall and process-CPU times [ms] of model([frame]) in eval mode with ``detections``
    masks per frame (an untrained model fills every slot), after one warm-up frame. With one
    thread, CPU time is the cost on a dedicated core even when other jobs share the machine."""
    model.eval()
    model.roi_heads.detections_per_img = detections
    x = torch.rand(3, *size_hw)
    wall, cpu = [], []
    with torch.inference_mode():
        model([x])
        for _ in range(frames):
            t0, c0 = time.perf_counter(), time.process_time()
            model([x])
            wall.append((time.perf_counter() - t0) * 1000.0)
            cpu.append((time.process_time() - c0) * 1000.0)
    return wall, cpu


def time_training(model: MaskRCNN, size_hw, batch: int, steps: int, seed: int = 0) -> tuple[list[float], list[float]]:
    """Wall and process-CPU time [s] per SGD step (forward, backward, update) on synthetic frames,
    after one warm-up step."""
    rng = np.random.default_rng(seed)
    images, targets = [], []
    for _ in range(batch):
        rgb, masks = synthetic_frame(rng, size_hw, ["rectangle"] * 4)
        m = np.stack(masks).astype(np.uint8)
        boxes = []
        for k in range(len(m)):
            ys, xs = np.nonzero(m[k])
            boxes.append([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])
        images.append(torch.from_numpy(rgb).permute(2, 0, 1).float() / 255)
        targets.append({"boxes": torch.tensor(boxes, dtype=torch.float32), "labels": torch.ones(4, dtype=torch.int64),
                        "masks": torch.from_numpy(m)})
    model.train()
    opt = torch.optim.SGD(model.parameters(), lr=1e-3, momentum=0.9)
    wall, cpu = [], []
    for k in range(steps + 1):
        t0, c0 = time.perf_counter(), time.process_time()
        loss = sum(model(images, targets).values())
        opt.zero_grad()
        loss.backward()
        opt.step()
        if k:
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
    return wall, cpu


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--threads", type=int, default=torch.get_num_threads())
    ap.add_argument("--frames", type=int, default=10, help="timed frames per size (stock-resnet50: 3)")
    ap.add_argument("--train-steps", type=int, default=3, help="timed steps per batch size (stock-resnet50: 1)")
    ap.add_argument("--no-train", action="store_true")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)
    rows = []
    for name in args.variants:
        heavy = name == "stock-resnet50"
        row = {"variant": name, "threads": args.threads}
        for hw in ((240, 320), (480, 640)):
            torch.manual_seed(0)
            model = VARIANTS[name](hw)
            row["params"] = count_parameters(model)
            row["weights_mb"] = round(state_dict_bytes(model) / 1e6, 1)
            for n in (30, 10):
                wall, cpu = time_inference(model, hw, 3 if heavy else args.frames, detections=n)
                row[f"infer_ms_{hw[1]}x{hw[0]}_det{n}"] = round(statistics.median(wall), 1)
                row[f"infer_cpu_ms_{hw[1]}x{hw[0]}_det{n}"] = round(statistics.median(cpu), 1)
        if not args.no_train:
            for batch in (2, 4):
                if heavy and batch == 4:
                    continue
                torch.manual_seed(0)
                steps = 1 if heavy else args.train_steps
                wall, cpu = time_training(VARIANTS[name]((240, 320)), (240, 320), batch, steps)
                row[f"train_s_per_step_b{batch}"] = round(statistics.median(wall), 2)
                row[f"train_cpu_s_per_step_b{batch}"] = round(statistics.median(cpu), 2)
        rows.append(row)
        print(json.dumps(row), flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
