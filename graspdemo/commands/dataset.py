"""`graspdemo dataset` (detector training frames from the cell) and `graspdemo eval-grasp`
(grasp-point error of the perception pipeline); docs/perception.md."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path


def register(sub) -> None:
    d = sub.add_parser(
        "dataset",
        help="render the detector's training frames in the cell (COCO, train/val/test, held-out identities)",
        description="Render N frames from the cell camera with domain randomisation (0-10 objects, touching "
        "objects, poses, colours, light, camera jitter, distractors, the arm) and exact instance masks from the "
        "segmentation buffer; write them in the detector's COCO format (docs/detector.md), split 80/10/10, the "
        "test split also holding held-out identities (docs/perception.md). Seeded: the same seed gives "
        "identical files.",
    )
    d.add_argument("--images", type=int, required=True, metavar="N", help="frames in all (>= 3)")
    d.add_argument("--out", required=True, metavar="DIR", help="dataset directory to write")
    d.add_argument("--seed", type=int, default=0, help="(default %(default)s)")
    d.add_argument("--width", type=int, metavar="W", help="frame width [px] (default: the cell camera's)")
    d.add_argument("--height", type=int, metavar="H", help="frame height [px] (default: the cell camera's)")
    d.add_argument("--renderer", choices=("auto", "egl", "tiny"), default="auto", help="(default %(default)s)")
    d.add_argument("--no-generic", action="store_true",
                   help="no random-blob objects of class 'other' in train and val frames (default: 0-3 a frame)")
    d.add_argument("--overwrite", action="store_true", help="replace a dataset already in DIR")
    d.add_argument("--no-progress", action="store_true", help="no progress bar")
    d.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    d.set_defaults(func=run_dataset)

    e = sub.add_parser(
        "eval-grasp",
        help="median / p95 horizontal grasp-point error of the perception pipeline on symmetric primitives",
        description="Spawn boxes, cylinders and spheres at random in the pick zone, detect them, perceive them "
        "with the calibrated camera pose (the calibration file, or an in-cell calibration run first) and measure "
        "the grasp point's horizontal distance to each object's true centre (docs/perception.md).",
    )
    e.add_argument("--objects", type=int, default=200, metavar="N", help="primitives in all (default %(default)s)")
    e.add_argument("--detector", choices=("maskrcnn", "oracle"), default="maskrcnn", help="(default %(default)s)")
    e.add_argument("--weights", metavar="FILE",
                   help="--detector maskrcnn: weights (default detectors/weights/maskrcnn_cell.safetensors)")
    e.add_argument("--calibration", metavar="FILE",
                   help="calibration file (default: run `calibrate --sim` first and use its result)")
    e.add_argument("--calibration-poses", type=int, default=4, metavar="N",
                   help="poses of that in-cell calibration (default %(default)s)")
    e.add_argument("--depth-noise-mm", type=float, default=0.0, help="depth sigma at 1 m [mm] (default 0)")
    e.add_argument("--renderer", choices=("auto", "egl", "tiny"), default="auto", help="(default %(default)s)")
    e.add_argument("--seed", type=int, default=0, help="(default %(default)s)")
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.set_defaults(func=run_eval_grasp)


PROGRAM_EVAL = "graspdemo eval-grasp"
MIN_SIDE_PX, MAX_SIDE_PX = 16, 4096  # app.sim.config.CameraConfig's range for width_px / height_px


def check_dataset_args(args) -> Path:
    """The options of `dataset`, before any frame is rendered; returns --out as a Path."""
    from app.io_paths import check_output_dir

    if args.images < 3:
        raise ValueError(f"--images: got {args.images}; expected an integer >= 3 (train, val and test need one "
                         "frame each)")
    if args.seed < 0:
        raise ValueError(f"--seed: got {args.seed}; expected an integer >= 0")
    if (args.width is None) != (args.height is None):
        raise ValueError(f"--width/--height: got {args.width} x {args.height}; expected both or neither")
    for option, value in (("--width", args.width), ("--height", args.height)):
        if value is not None and not MIN_SIDE_PX <= value <= MAX_SIDE_PX:
            raise ValueError(f"{option}: got {value}; expected an integer in [{MIN_SIDE_PX}, {MAX_SIDE_PX}] pixels")
    out = check_output_dir(args.out, "--out")
    existing = existing_dataset(out)
    if existing and not args.overwrite:
        raise ValueError(f"--out {out}: already holds a dataset ({', '.join(existing)}); pass --overwrite to "
                         "replace it or choose another folder")
    return out


def existing_dataset(out: Path) -> list[str]:
    """The dataset files and split folders already in ``out`` (names)."""
    from detectors.coco_format import DATASET_FILE, SPLITS

    return [name for name in (DATASET_FILE, *SPLITS) if (out / name).exists()]


def run_dataset(args) -> int:
    from pipelines.dataset import generate_dataset
    from pipelines.dataset_config import DatasetConfig

    out = check_dataset_args(args)
    config = DatasetConfig(images=args.images, out=out, seed=args.seed, width_px=args.width,
                           height_px=args.height, renderer=args.renderer, progress=not (args.no_progress or args.json),
                           overwrite=args.overwrite, generic=not args.no_generic)
    s = generate_dataset(config)
    if args.json:
        print(json.dumps(s))
        return 0
    print(f"wrote {s['out']}: {s['images']} frames {s['image_size_hw'][1]}x{s['image_size_hw'][0]} "
          f"({', '.join(f'{k} {v}' for k, v in s['splits'].items())}), renderer {s['renderer']}, seed {s['seed']}")
    for split, c in s["counts"].items():
        print(f"  {split:5s} {c['objects']:>6} instances ({c['heldout']} held-out, {c['generic']} generic), "
              f"{c['dropped_small']} below the visible-pixel minimum left out")
    print(f"{s['frames_per_s']:.2f} frames/s overall ({s['render_frames_per_s']:.2f} frames/s rendering alone), "
          f"{s['wall_s']:.0f} s")
    return 0


def check_eval_grasp_args(args) -> None:
    """The options of `eval-grasp`, before any model is loaded or frame rendered (the weights file is
    checked as it loads, first); the calibration file's sanity warnings go to stderr."""
    if args.objects < 1:
        raise ValueError(f"--objects: got {args.objects}; expected an integer >= 1")
    if args.calibration_poses < 4:
        raise ValueError(f"--calibration-poses: got {args.calibration_poses}; expected an integer >= 4")
    if not (math.isfinite(args.depth_noise_mm) and args.depth_noise_mm >= 0):
        raise ValueError(f"--depth-noise-mm: got {args.depth_noise_mm:g}; expected a finite number >= 0")
    if args.seed < 0:
        raise ValueError(f"--seed: got {args.seed}; expected an integer >= 0")
    if args.calibration is not None:
        from pipelines.cell_setup import read_checked_calibration

        _, warnings = read_checked_calibration(args.calibration, option="--calibration")
        for message in warnings:
            print(f"{PROGRAM_EVAL}: warning: --calibration {args.calibration}: {message}", file=sys.stderr)


def run_eval_grasp(args) -> int:
    from pipelines.eval_grasp import EvalGraspConfig
    from pipelines.eval_grasp import run_eval_grasp as run

    check_eval_grasp_args(args)
    config = EvalGraspConfig(objects=args.objects, detector=args.detector,
                             weights=None if args.weights is None else Path(args.weights),
                             calibration=None if args.calibration is None else Path(args.calibration),
                             seed=args.seed, renderer=args.renderer, depth_noise_mm=args.depth_noise_mm,
                             calibration_poses=args.calibration_poses)
    run(config, as_json=args.json)
    return 0
