"""`graspdemo eval-grasp`: how far the perceived grasp point lands from the object's true centre.

Symmetric primitives (boxes, cylinders upright, spheres), a few per frame, are placed at random
positions and yaws in the belt's pick zone, apart from each other; each frame is rendered,
detected (learned Mask R-CNN or the segmentation-buffer oracle) and turned into grasps by
``pipelines.perception.perceive`` with the *calibrated* T_base_cam: from a calibration file, or,
when none is given, from the in-simulation calibration run first (never the simulator's true
camera pose). Each detection is matched to a true object by mask IoU (Hungarian, IoU >= 0.5
against the object's visible pixels); the error is the horizontal distance between the grasp
point (``T_base_tcp[:2, 3]``) and the object's true centre (x, y). Unmatched true objects are
misses, unmatched detections false positives.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from app.sim.config import CameraConfig, CellConfig
from app.sim.objects import PRIMITIVES, draw_instance, object_class
from pipelines.placement import Layout, PickZone

DETECTORS = ("maskrcnn", "oracle")
OBJECTS_PER_FRAME = (3, 5)
ZONE_HALF_ALONG_M = 0.3
ZONE_HALF_ACROSS_M = 0.2
SEPARATION_M = 0.03  # between footprints: every object stands apart
MATCH_IOU = 0.5
CALIBRATION_POSES = 4
TARGET_MEDIAN_MM = 5.0  # acceptance limit of the median, with the learned detector (docs/perception.md)


@dataclass(frozen=True)
class EvalGraspConfig:
    """objects: primitives spawned in all (>= 1); detector: "maskrcnn" or "oracle"; weights: the
    learned detector's file; calibration: a calibration file (None: calibrate in the cell first);
    renderer: the cell camera's; depth_noise_mm: depth sigma at 1 m [mm] (grows as z^2)."""

    objects: int = 200
    detector: str = "maskrcnn"
    weights: Path | None = None
    calibration: Path | None = None
    seed: int = 0
    renderer: str = "auto"
    depth_noise_mm: float = 0.0
    calibration_poses: int = CALIBRATION_POSES

    def __post_init__(self):
        if not isinstance(self.objects, int) or self.objects < 1:
            raise ValueError(f"objects: got {self.objects!r}; expected an integer >= 1")
        if self.detector not in DETECTORS:
            raise ValueError(f"detector: got {self.detector!r}; expected one of {', '.join(DETECTORS)}")
        if not (self.depth_noise_mm >= 0):
            raise ValueError(f"depth_noise_mm: got {self.depth_noise_mm!r}; expected a number >= 0")


@dataclass(frozen=True)
class Measured:
    """One true object: its class, true centre (2,) [m], what was detected (class, IoU) and the
    grasp point (2,) [m] (None when it was missed or gave no grasp)."""

    frame: int
    class_name: str
    true_xy: np.ndarray
    visible_px: int
    detected_class: str | None
    iou: float
    grasp_xy: np.ndarray | None
    centroid_xy: np.ndarray | None

    @property
    def error_mm(self) -> float | None:
        return None if self.grasp_xy is None else 1000.0 * float(np.linalg.norm(self.grasp_xy - self.true_xy))

    @property
    def centroid_error_mm(self) -> float | None:
        return None if self.centroid_xy is None else 1000.0 * float(np.linalg.norm(self.centroid_xy - self.true_xy))


def match_by_iou(true_masks: list[np.ndarray], detected_masks: list[np.ndarray],
                 min_iou: float = MATCH_IOU) -> list[tuple[int, int, float]]:
    """(true index, detection index, IoU) pairs maximising total IoU, each IoU >= ``min_iou``."""
    from scipy.optimize import linear_sum_assignment

    if not true_masks or not detected_masks:
        return []
    T = np.stack([m.reshape(-1) for m in true_masks]).astype(np.float32)
    D = np.stack([m.reshape(-1) for m in detected_masks]).astype(np.float32)
    inter = (T @ D.T).astype(np.float64)  # pixel counts: exact in float32 below 2**24
    union = T.sum(1, dtype=np.float64)[:, None] + D.sum(1, dtype=np.float64)[None, :] - inter
    iou = np.where(union > 0, inter / np.maximum(union, 1.0), 0.0)
    rows, cols = linear_sum_assignment(-iou)
    return [(int(r), int(c), float(iou[r, c])) for r, c in zip(rows, cols) if iou[r, c] >= min_iou]


def _percentile(values, q: float) -> float | None:
    return float(np.percentile(values, q)) if len(values) else None


def summarise(measured: list[Measured], false_positives: int) -> dict:
    """Median / p95 / mean / max horizontal errors [mm], overall and per class, and the counts."""
    errors = [m.error_mm for m in measured if m.error_mm is not None]
    signed = [1000.0 * (m.grasp_xy - m.true_xy) for m in measured if m.grasp_xy is not None]
    centroid = [m.centroid_error_mm for m in measured if m.centroid_error_mm is not None]
    per_class = {}
    for name in sorted({m.class_name for m in measured}):
        e = [m.error_mm for m in measured if m.class_name == name and m.error_mm is not None]
        per_class[name] = {"objects": len(e), "spawned": sum(m.class_name == name for m in measured),
                           "median_mm": _percentile(e, 50), "p95_mm": _percentile(e, 95),
                           "max_mm": max(e) if e else None}
    return {
        "median_horizontal_error_mm": _percentile(errors, 50),
        "p95_horizontal_error_mm": _percentile(errors, 95),
        "mean_horizontal_error_mm": float(np.mean(errors)) if errors else None,
        "max_horizontal_error_mm": max(errors) if errors else None,
        "objects": len(errors),
        "objects_spawned": len(measured),
        "misses": len(measured) - len(errors),
        "false_positives": false_positives,
        "class_errors": sum(m.detected_class is not None and m.detected_class != m.class_name for m in measured),
        "median_centroid_error_mm": _percentile(centroid, 50),
        "mean_error_xy_mm": np.mean(signed, axis=0).tolist() if signed else None,  # bias, base frame x, y
        "per_class": per_class,
    }


def evaluate_grasps(config: EvalGraspConfig, progress: bool = False) -> dict:
    """Run the measurement; returns the summary (see :func:`summarise`) with the set-up and timing."""
    from tqdm import tqdm

    from app.sim.world import World
    from pipelines.cell_setup import extrinsic_errors, extrinsics, load_learned_detector, make_detector
    from pipelines.perception import perceive
    from pipelines.scene_draw import footprint

    camera = CameraConfig(renderer=config.renderer, depth_noise_m_at_1m=config.depth_noise_mm / 1000.0)
    learned = None
    if config.detector == "maskrcnn":  # first: a missing weights file fails before anything runs
        learned = load_learned_detector(config.weights)
        H, W = learned.input_size_hw
        camera = replace(camera, width_px=int(W), height_px=int(H))
    start = time.perf_counter()
    estimate = extrinsics(config.calibration, camera=camera, seed=config.seed, poses=config.calibration_poses,
                          renderer=config.renderer)
    T_base_cam = estimate.T_base_cam
    source = (str(config.calibration) if estimate.source == "file" else
              f"sim (graspdemo calibrate --sim, {config.calibration_poses} poses, seed {config.seed})")
    calibration_info = {"source": source, "method": estimate.method}
    rng = np.random.default_rng(config.seed)
    measured: list[Measured] = []
    false_positives = frames = 0
    with World(CellConfig(camera=camera), rng=np.random.default_rng(config.seed)) as world:
        detector = make_detector(config.detector, world, learned)
        classes = tuple(c for c in PRIMITIVES if c in detector.classes)
        if not classes:
            raise ValueError(f"detector: its classes {detector.classes} hold none of the primitives {PRIMITIVES}")
        T_true = world.camera.T_base_cam
        calibration_info.update(extrinsic_errors(T_base_cam, T_true))
        pick, along = world.conveyor.pick_point, world.conveyor.direction
        zone = PickZone((float(pick[0]), float(pick[1])), (float(along[0]), float(along[1])), ZONE_HALF_ALONG_M,
                        ZONE_HALF_ACROSS_M)
        belt_top = world.conveyor.config.top_height_m
        bar = tqdm(total=config.objects, desc="eval-grasp", unit="object", disable=not progress)
        while len(measured) < config.objects:
            want = min(int(rng.integers(OBJECTS_PER_FRAME[0], OBJECTS_PER_FRAME[1] + 1)),
                       config.objects - len(measured))
            layout = Layout(zone, margin_m=SEPARATION_M)
            spawned = []
            for _ in range(want):
                name = classes[int(rng.integers(len(classes)))]
                size, mass, rgb = draw_instance(object_class(name), rng)
                yaw = float(rng.uniform(-np.pi, np.pi))
                xy = layout.place_free(footprint(object_class(name), size, False, {}), yaw, rng)
                if xy is not None:
                    spawned.append(world.spawn(name, xy, yaw, bottom_z=belt_top, size=size, mass_kg=mass, rgb=rgb))
            frame = world.camera.render(world.steps)
            detections = detector.detect(frame)
            true_masks = [frame.segmentation == o.body for o in spawned]
            pairs = {t: (d, iou) for t, d, iou in match_by_iou(true_masks, [d.mask for d in detections])}
            false_positives += len(detections) - len(pairs)
            for t, obj in enumerate(spawned):
                det, iou = pairs.get(t, (None, 0.0))
                grasp_xy = centroid_xy = None
                if det is not None:
                    found = perceive([detections[det]], frame.depth_m, frame.K, T_base_cam,
                                     far_m=camera.far_m)
                    if found:
                        grasp_xy = found[0].grasp.T_base_tcp[:2, 3].copy()
                        centroid_xy = found[0].centroid_base[:2].copy()
                measured.append(Measured(frames, obj.class_name, world.object_pose(obj.body)[:2, 3].copy(),
                                         int(true_masks[t].sum()),
                                         None if det is None else detections[det].class_name, iou, grasp_xy,
                                         centroid_xy))
                world.remove(obj.body)
            bar.update(len(spawned))
            frames += 1
        bar.close()
        renderer = world.renderer
    summary = summarise(measured, false_positives)
    median = summary["median_horizontal_error_mm"]
    return {**summary, "detector": config.detector,
            "weights": None if learned is None else learned.source,
            "frames": frames, "seed": config.seed, "renderer": renderer,
            "image_size_hw": [camera.height_px, camera.width_px], "depth_noise_mm_at_1m": config.depth_noise_mm,
            "calibration": calibration_info, "match_iou": MATCH_IOU,
            "target": {"median_mm": TARGET_MEDIAN_MM, "detector": "maskrcnn",
                       "met": None if median is None else bool(median <= TARGET_MEDIAN_MM)},
            "wall_s": time.perf_counter() - start}


def run_eval_grasp(config: EvalGraspConfig, as_json: bool = False) -> dict:
    """Measure and print (one JSON object with ``as_json``)."""
    r = evaluate_grasps(config, progress=not as_json)
    if as_json:
        print(json.dumps(r))
        return r

    def mm(v):
        return "-" if v is None else f"{v:.2f}"

    c = r["calibration"]
    print(f"eval-grasp: detector {r['detector']}, {r['objects_spawned']} primitives over {r['frames']} frames "
          f"({r['image_size_hw'][1]}x{r['image_size_hw'][0]}, {r['renderer']}), seed {r['seed']}")
    print(f"calibration: {c['source']}; against the simulator's pose {c['translation_error_mm']:.3f} mm, "
          f"{c['rotation_error_deg']:.4f} deg")
    print(f"horizontal grasp-point error: median {mm(r['median_horizontal_error_mm'])} mm, "
          f"p95 {mm(r['p95_horizontal_error_mm'])} mm, max {mm(r['max_horizontal_error_mm'])} mm over "
          f"{r['objects']} objects (centroid instead: median {mm(r['median_centroid_error_mm'])} mm)")
    bias = "-" if r["mean_error_xy_mm"] is None else "({:.2f}, {:.2f}) mm".format(*r["mean_error_xy_mm"])
    print(f"mean signed error (base x, y): {bias}; misses {r['misses']}, false positives {r['false_positives']}, "
          f"wrong class {r['class_errors']}")
    for name, s in r["per_class"].items():
        print(f"  {name:9s} {s['objects']:>4} objects  median {mm(s['median_mm'])} mm  p95 {mm(s['p95_mm'])} mm")
    t = r["target"]
    verdict = "-" if t["met"] is None else ("met" if t["met"] else "NOT met")
    print(f"acceptance limit (learned detector): median <= {t['median_mm']} mm: {verdict}"
          + ("" if r["detector"] == "maskrcnn" else " (oracle: the reference, not the limit's detector)"))
    print(f"{r['wall_s']:.1f} s")
    return r
