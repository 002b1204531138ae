"""`graspdemo train` and `graspdemo eval-detector` (the learned detector, docs/detector.md).

`graspdemo dataset` and `graspdemo eval-grasp` are in graspdemo/commands/dataset.py.
"""

from __future__ import annotations

import json
from pathlib import Path

from detectors import DEFAULT_WEIGHTS


def register(sub) -> None:
    t = sub.add_parser(
        "train",
        help="train the Mask R-CNN on a dataset directory; writes safetensors weights + model card",
        description="Train the compact Mask R-CNN (detectors/model.py) from random init on a dataset written by "
        "`graspdemo dataset` (COCO per split, docs/detector.md). Seeded, resumable, CUDA when present; evaluates "
        "COCO mask AP on val and test; writes FILE (safetensors) and FILE's .json model card.",
    )
    t.add_argument("--data", required=True, metavar="DIR", help="dataset directory (dataset.json, train/, val/, test/)")
    t.add_argument("--out", required=True, metavar="FILE",
                   help="weights to write (safetensors); the shipped ones: detectors/weights/maskrcnn_cell.safetensors")
    t.add_argument("--epochs", type=int, default=30, help="total epochs, counting resumed ones (default %(default)s)")
    t.add_argument("--batch-size", type=int, default=4, help="frames per step (default %(default)s)")
    t.add_argument("--lr", type=float, default=1e-3, help="peak learning rate (default %(default)s)")
    t.add_argument("--optimizer", choices=("adamw", "sgd"), default="adamw", help="(default %(default)s)")
    t.add_argument("--weight-decay", type=float, default=1e-4, help="(default %(default)s)")
    t.add_argument("--warmup-iters", type=int, default=300, help="linear warm-up steps (default %(default)s)")
    t.add_argument("--resume", action="store_true", help="continue from the checkpoint dir's last.pt")
    t.add_argument("--init", metavar="FILE",
                   help="start from these weights instead of random init (fine-tuning; classes may be appended)")
    t.add_argument("--checkpoint-dir", metavar="DIR",
                   help="where last.pt goes (default out/checkpoints/<out stem>-seed<seed>)")
    t.add_argument("--seed", type=int, default=0, help="(default %(default)s)")
    t.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto", help="(default %(default)s: CUDA "
                   "when present)")
    t.add_argument("--max-minutes", type=float, metavar="M",
                   help="wall-clock budget; stops at the epoch boundary before it would overrun, still writing the "
                   "checkpoint, weights and card")
    t.add_argument("--workers", type=int, help="DataLoader workers (default 0 on CPU, 4 on CUDA)")
    t.add_argument("--eval-every", type=int, default=1, help="validate every N epochs (default %(default)s)")
    t.add_argument("--pyramid-strides", type=int, nargs="+", metavar="S",
                   help="backbone strides feeding the FPN, of 2 4 8 16 32 (default 4 8 16 32; anchors 4 strides wide)")
    t.add_argument("--fpn-channels", type=int, help="FPN width (default 64)")
    t.add_argument("--no-progress", action="store_true", help="no progress bars")
    t.set_defaults(func=run_train)

    e = sub.add_parser(
        "eval-detector",
        help="COCO mask AP and CPU time per frame of the detector weights on a dataset split",
        description="Seen-class mask AP50 and AP@[.5:.95], class-agnostic mask AP50 on held-out objects, and the "
        "median CPU time of one detect() call per frame (docs/detector.md, Metrics).",
    )
    e.add_argument("--weights", metavar="FILE", default=str(DEFAULT_WEIGHTS), help="(default %(default)s)")
    e.add_argument("--data", metavar="DIR", help="dataset directory (default: the one in the weights' model card)")
    e.add_argument("--split", choices=("train", "val", "test"), default="test", help="(default %(default)s)")
    e.add_argument("--device", choices=("auto", "cpu", "cuda"), default="cpu",
                   help="(default %(default)s: the timing target is on CPU)")
    e.add_argument("--max-frames", type=int, metavar="N", help="only the first N frames of the split")
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.set_defaults(func=run_eval_detector)


def run_train(args) -> int:
    from detectors.model import pyramid_options
    from detectors.train import TrainConfig, train

    model = {}
    if args.pyramid_strides is not None:
        model = pyramid_options(tuple(args.pyramid_strides), args.fpn_channels)
    elif args.fpn_channels is not None:
        model = {"fpn_channels": args.fpn_channels}
    cfg = TrainConfig(
        data=Path(args.data), out=Path(args.out), epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
        optimizer=args.optimizer, weight_decay=args.weight_decay, warmup_iters=args.warmup_iters, seed=args.seed,
        device=args.device, max_minutes=args.max_minutes, resume=args.resume,
        checkpoint_dir=None if args.checkpoint_dir is None else Path(args.checkpoint_dir), workers=args.workers,
        eval_every=args.eval_every, progress=not args.no_progress, model=model,
        init=None if args.init is None else Path(args.init),
    )
    card = train(cfg)
    test = card["metrics"].get("test") or card["metrics"].get("val") or {}
    print(json.dumps({k: test.get(k) for k in ("mask_ap50", "mask_ap", "agnostic_mask_ap50_heldout")}))
    return 0


def run_eval_detector(args) -> int:
    from detectors.eval_detector import evaluate_detector, target_lines

    if args.max_frames is not None and args.max_frames < 1:
        raise ValueError(f"--max-frames: got {args.max_frames}; expected >= 1")
    m = evaluate_detector(args.weights, args.data, args.split, args.device, args.max_frames,
                          progress=not args.json)
    if args.json:
        print(json.dumps(m))
        return 0
    print(f"detector {m['weights']} on {m['data']} [{m['split']}]: {m['frames']} frames, "
          f"{m['objects_seen']} seen and {m['objects_heldout']} held-out objects, input {m['input_size_hw']} (H, W)")
    for key in ("mask_ap50_heldout_as_fp", "agnostic_mask_ap_heldout", "agnostic_mask_ap50_heldout_class_scores",
                "objectness_mask_ap50", "inference_ms_p95", "detections_per_frame_mean"):
        v = m.get(key)
        print(f"  {key:40s} {'-' if v is None else f'{v:8.3f}'}")
    print(f"  held-out metrics score the {m['agnostic_scoring']} detections (docs/detector.md, Metrics)")
    for name, tally in m["heldout_found_as"].items():
        ap50 = m["agnostic_mask_ap50_heldout_by_identity"].get(name)
        by_class = m["agnostic_mask_ap50_heldout_by_identity_class_scores"].get(name)
        print(f"  held-out {name}: agnostic AP50 {'-' if ap50 is None else f'{ap50:.3f}'} (class scores "
              f"{'-' if by_class is None else f'{by_class:.3f}'}), recall@0.5 "
              f"{m['heldout_recall50_by_identity'][name]:.3f}, found as {tally}")
    print(f"acceptance limits (docs/detector.md), timing on {m['device']} with {m['torch_threads']} threads:")
    for line in target_lines(m):
        print(line)
    return 0
