"""`graspdemo dataset`: the detector's training frames, rendered in the cell with domain randomisation.

One :class:`~app.sim.world.World` is built once and reused: each frame spawns its objects,
renders, and removes them again (spawning costs 1-5 ms an object against ~60-100 ms a render).
What a frame holds is drawn first, as a :class:`Scene`, from that frame's own generator
``default_rng([seed, index])``, so frame k is the same whatever N is, and the same seed gives
byte-identical files. Masks are the segmentation buffer's visible pixels of each object, exactly;
instances with fewer than MIN_VISIBLE_PX visible pixels are left out. Written in the detector's
COCO format (detectors/coco_format.py; docs/perception.md describes contents and choices).

Identities (what "never seen in training" means here): an identity is one object model, a
pybullet_data mesh or a procedural primitive family. The cell's classes (box, cylinder, sphere,
duck) are the seen identities, in every split. The test split also holds the mug, the lego brick
and the teddy bear, meshes that appear in no train or val frame, under categories of their own
(``heldout_classes``) and flagged ``"heldout": true``. Distractors (thin tiles, sticks) are never
annotated: they are background.

Generic objects (what makes the model find objects it never saw, as SD Mask R-CNN's random
shapes do): train and val frames also hold pybullet_data's ``random_urdfs`` blobs (1,000
procedural convex shapes, none of them a mug, a lego brick or a teddy), scaled to 4-10 cm, in any
colour, annotated under one extra class, ``other`` (GENERIC_CLASS, appended after the cell's
classes). Test frames hold none, so the seen-class metrics measure the cell's own objects and the
held-out ones stay the only unseen shapes there.

The few PyBullet calls this needs beyond World's API (a pose with roll, a tint, a jittered
view with its own light) sit in :class:`CellStage`, through the world's client id.

World restarts: PyBullet's EGL renderer stops drawing *every* newly created body once about 300
textured meshes (the duck: a texture per load, not freed by removeBody) have been loaded into one
client (measured: the 301st duck renders blank; 4,000 boxes or 1,200 mugs do not). The generator
therefore builds a fresh World before a frame could pass ``mesh_loads_per_world`` mesh loads.
The restart points follow from the seed, so runs stay byte-identical. A frame's scene does not
depend on history, but EGL's draw order does (removed bodies reorder its instance list), and
that decides depth ties: a frame rendered after a restart differs from the same frame rendered
mid-run in a few hundred background pixels (measured over 10 frames: 0-1 % of the pixels, mostly
the camera mast against the belt frame; annotations unchanged).
"""

from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path

import numpy as np

from app.sim.config import CellConfig
from app.sim.objects import ObjectClass, object_class
from detectors.coco_format import DATASET_FILE, SPLITS, SplitWriter, write_dataset_json
from pipelines.cell_stage import MIN_VISIBLE_PX, CellStage, render_frame
from pipelines.dataset_catalogue import DISTRACTORS, GENERIC_CLASS, HELDOUT_IDENTITIES
from pipelines.dataset_config import DatasetConfig

# -- the command ----------------------------------------------------------------------------


def _prepare_out(out: Path, overwrite: bool) -> None:
    existing = [out / name for name in (DATASET_FILE, *SPLITS) if (out / name).exists()]
    if existing and not overwrite:
        raise ValueError(f"out: {out} already holds a dataset ({', '.join(p.name for p in existing)}); "
                         "pass --overwrite to replace it or choose another directory")
    for path in existing:
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()
    out.mkdir(parents=True, exist_ok=True)


def generate_dataset(config: DatasetConfig) -> dict:
    """Render and write the dataset; returns a summary (counts, frames/s) that is not written to disk."""
    from tqdm import tqdm

    from app.sim.world import World

    out = Path(config.out)
    _prepare_out(out, config.overwrite)
    sizes = config.split_sizes()
    bounds = np.cumsum([sizes[s] for s in SPLITS])
    heldout_names = tuple(HELDOUT_IDENTITIES)
    writers = {s: SplitWriter(out, s, config.model_classes, heldout_names) for s in SPLITS}
    counts = {s: {"frames": 0, "objects": 0, "heldout": 0, "generic": 0, "dropped_small": 0} for s in SPLITS}
    cell = CellConfig(camera=config.camera(), classes=config.classes)
    render_s = 0.0
    worlds = 0
    world = stage = None
    max_meshes = config.randomisation.objects[1]
    try:
        start = time.perf_counter()
        for k in tqdm(range(config.images), desc="dataset", unit="frame", disable=not config.progress,
                      file=sys.stderr):
            if stage is None or stage.mesh_loads + max_meshes > config.mesh_loads_per_world:
                if world is not None:
                    world.close()
                world = World(cell, rng=np.random.default_rng(config.seed))
                stage = CellStage(world, randomisation=config.randomisation)
                stage.render(stage.T_base_cam, (0.0, 0.0, 1.0))  # the renderer's one-off set-up
                worlds += 1
            split = SPLITS[int(np.searchsorted(bounds, k, side="right"))]
            frame = render_frame(stage, config.seed, k, split, config.classes, config.randomisation, config.generic)
            render_s += frame.render_s
            keep = frame.annotated()
            image_id = writers[split].add(frame.rgb, [i.mask for i in keep],
                                          [GENERIC_CLASS if i.kind == "generic" else i.name for i in keep],
                                          [i.kind == "heldout" for i in keep])
            writers[split].images[image_id].update({
                "frame": k, "T_base_cam": np.round(frame.scene.T_base_cam, 9).tolist(),
                "light_direction": [round(v, 9) for v in frame.scene.light_direction],
                "arm_target": frame.scene.arm_target is not None})
            c = counts[split]
            c["frames"] += 1
            c["objects"] += len(keep)
            c["heldout"] += sum(i.kind == "heldout" for i in keep)
            c["generic"] += sum(i.kind == "generic" for i in keep)
            c["dropped_small"] += sum(i.kind != "distractor" and 0 < i.area_px < MIN_VISIBLE_PX
                                      for i in frame.instances)
        wall_s = time.perf_counter() - start
        renderer, K, T_nominal = world.renderer, stage.K, stage.T_base_cam
    finally:
        if world is not None:
            world.close()
    for writer in writers.values():
        writer.close()
    cam = cell.camera
    write_dataset_json(
        out, config.model_classes, sizes, heldout_names, generator="pipelines.dataset (graspdemo dataset)",
        seed=config.seed, image_size_hw=[cam.height_px, cam.width_px], min_visible_px=MIN_VISIBLE_PX,
        camera={"width_px": cam.width_px, "height_px": cam.height_px, "fovy_deg": cam.fovy_deg,
                "near_m": cam.near_m, "far_m": cam.far_m, "renderer": renderer, "K": np.round(K, 9).tolist(),
                "T_base_cam_nominal": np.round(T_nominal, 9).tolist()},
        identities={
            "seen": {n: _describe(object_class(n)) for n in config.classes},
            "heldout": {n: _describe(c) for n, c in HELDOUT_IDENTITIES.items()},
            "heldout_rule": "mug, lego and teddy meshes appear only in the test split (flagged heldout)",
            "distractors": {n: _describe(c) for n, c in DISTRACTORS.items()},
            "distractor_rule": "never annotated (background)",
            **({"generic": {"class": GENERIC_CLASS, "urdf": "pybullet_data/random_urdfs/000..999",
                            "largest_side_m": [0.04, 0.10], "colour": "uniform 0.03..1 per channel"},
                "generic_rule": "train and val frames only, annotated as class 'other'"} if config.generic else {}),
        },
        randomisation=config.randomisation.as_json(), counts=counts)
    return {"out": str(out), "images": config.images, "splits": sizes, "counts": counts, "renderer": renderer,
            "image_size_hw": [cam.height_px, cam.width_px], "seed": config.seed, "wall_s": wall_s, "worlds": worlds,
            "frames_per_s": config.images / wall_s if wall_s > 0 else float("nan"),
            "render_frames_per_s": config.images / render_s if render_s > 0 else float("nan")}


def _describe(cls: ObjectClass) -> dict:
    d = {"shape": cls.shape, "size_low": list(cls.size_low), "size_high": list(cls.size_high)}
    if cls.urdf is not None:
        d["urdf"] = f"pybullet_data/{cls.urdf}"
    if cls.rgb_low is not None:
        d["rgb_low"], d["rgb_high"] = list(cls.rgb_low), list(cls.rgb_high)
    return d

