"""graspdemo dataset: reproducible files, exact masks, held-out identities only in test, COCO readers; placement."""

import json

import numpy as np
import pytest

from app.sim.config import CellConfig
from app.sim.world import World
from detectors.coco_format import decode_mask, read_dataset_json, read_split
from graspdemo.cli import main
from pipelines.cell_stage import MIN_VISIBLE_PX, CellStage, render_frame
from pipelines.dataset import generate_dataset
from pipelines.dataset_catalogue import (
    DISTRACTORS,
    GENERIC_CLASS,
    HELDOUT_IDENTITIES,
    blob_class,
    blob_extent,
    usable_blobs,
)
from pipelines.dataset_config import DatasetConfig, Randomisation
from pipelines.placement import Layout, PickZone, circle_footprint, overlap, posed, rectangle_footprint
from pipelines.scene_draw import draw_scene, frame_rng

IMAGES = 6  # train 4, val 1, test 1
SEED = 3


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("dataset") / "a"
    summary = generate_dataset(DatasetConfig(images=IMAGES, out=root, seed=SEED, progress=False))
    return root, summary


def _files(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_seed_gives_identical_files(dataset, tmp_path):
    root, summary = dataset
    assert summary["splits"] == {"train": 4, "val": 1, "test": 1} and summary["worlds"] == 1
    again = tmp_path / "b"
    generate_dataset(DatasetConfig(images=IMAGES, out=again, seed=SEED, progress=False))
    a, b = _files(root), _files(again)
    assert sorted(a) == sorted(b)
    assert len([k for k in a if k.endswith(".png")]) == IMAGES
    assert all(a[k] == b[k] for k in a), [k for k in a if a[k] != b[k]]


def test_world_restarts_change_no_annotation(dataset, tmp_path):
    import cv2

    root, _ = dataset
    again = tmp_path / "c"
    # the smallest mesh budget rebuilds the world every frame or two
    restarted = generate_dataset(DatasetConfig(images=IMAGES, out=again, seed=SEED, progress=False,
                                               mesh_loads_per_world=19))
    assert restarted["worlds"] > 1
    for split in ("train", "val", "test"):
        a, b = read_split(root, split), read_split(again, split)
        assert [x["segmentation"] for x in a["annotations"]] == [x["segmentation"] for x in b["annotations"]]
        for image in a["images"]:  # EGL's draw order (history) only decides depth ties in the background
            pa, pb = (cv2.imread(str(r / split / image["file_name"])) for r in (root, again))
            assert np.mean(np.any(pa != pb, axis=2)) < 0.03


def test_masks_are_the_segmentation_buffers_visible_pixels(dataset):
    root, _ = dataset
    classes = tuple(read_dataset_json(root)["classes"])
    assert classes == (*CellConfig().classes, GENERIC_CLASS)
    classes = classes[:-1]  # the cell's; "other" is what generic blobs are written as
    with World(CellConfig(), rng=np.random.default_rng(0)) as world:
        stage = CellStage(world)
        for split in ("train", "test"):
            coco = read_split(root, split)
            names = {c["id"]: c["name"] for c in coco["categories"]}
            for image in coco["images"]:
                frame = render_frame(stage, SEED, image["frame"], split, classes, generic=True)
                anns = [a for a in coco["annotations"] if a["image_id"] == image["id"]]
                kept = frame.annotated()
                assert len(anns) == len(kept)
                for ann, inst in zip(anns, kept):
                    mask = decode_mask(ann["segmentation"])
                    assert np.array_equal(mask, np.isin(frame.segmentation, inst.bodies or (inst.body,)))
                    assert names[ann["category_id"]] == (GENERIC_CLASS if inst.kind == "generic" else inst.name)
                    assert ann["area"] == int(mask.sum()) >= MIN_VISIBLE_PX
                    assert ann.get("heldout", False) == (inst.kind == "heldout")
                assert all(i.name in DISTRACTORS for i in frame.instances if i.kind == "distractor")
                assert not any(a for a in anns if names[a["category_id"]] in DISTRACTORS)


def test_heldout_identities_only_in_test(dataset):
    root, summary = dataset
    info = read_dataset_json(root)
    assert tuple(info["heldout_classes"]) == tuple(HELDOUT_IDENTITIES)
    assert tuple(info["classes"]) == (*CellConfig().classes, GENERIC_CLASS)
    for split in ("train", "val"):
        coco = read_split(root, split)
        assert not any(a.get("heldout") for a in coco["annotations"])
        assert all(a["category_id"] <= len(info["classes"]) for a in coco["annotations"])
    test = read_split(root, "test")
    held = [a for a in test["annotations"] if a.get("heldout")]
    assert held and summary["counts"]["test"]["heldout"] == len(held)
    assert all(a["category_id"] > len(info["classes"]) for a in held)


def test_coco_file_loads_with_pycocotools_and_the_torch_reader(dataset):
    from pycocotools.coco import COCO

    from detectors.coco_dataset import CocoSegmentation

    root, _ = dataset
    coco = COCO(str(root / "train" / "annotations.json"))
    ann = coco.loadAnns(coco.getAnnIds())[0]
    assert np.array_equal(coco.annToMask(ann).astype(bool), decode_mask(ann["segmentation"]))
    data = CocoSegmentation(root, "train")
    H, W = CellConfig().camera.height_px, CellConfig().camera.width_px
    assert data.image_size_hw == (H, W)
    image, target = data[0]
    assert tuple(image.shape) == (3, H, W)
    assert target["masks"].shape[1:] == (H, W)
    assert all(1 <= int(v) <= len(data.classes) for v in target["labels"])
    test = CocoSegmentation(root, "test", include_heldout=True)
    assert sum(len(test.target(i)["labels"]) for i in range(len(test))) >= 1


def test_cli_writes_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "small"
    args = ["dataset", "--images", "3", "--out", str(out), "--width", "160", "--height", "120", "--json"]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["image_size_hw"] == [120, 160] and summary["frames_per_s"] > 0
    assert main(args) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert main([*args, "--overwrite"]) == 0
    assert main(["dataset", "--images", "2", "--out", str(tmp_path / "x")]) == 2
    assert "images" in capsys.readouterr().err
    with pytest.raises(ValueError, match="mesh_loads_per_world"):
        DatasetConfig(images=3, out=tmp_path / "y", mesh_loads_per_world=18)


def test_touching_placement_touches_without_overlap(rng):
    zone = PickZone((0.0, 0.0), (0.0, 1.0), 0.5, 0.25)
    layout = Layout(zone, margin_m=0.004)
    square = rectangle_footprint((-0.03, -0.03), (0.03, 0.03))
    assert layout.place_free(square, 0.3, rng) is not None
    disc = circle_footprint(0.02)
    for _ in range(20):
        yaw = float(rng.uniform(-np.pi, np.pi))
        xy = layout.place_touching(disc, yaw, rng, gap_m=(0.001, 0.002))
        if xy is None:
            continue
        poly = posed(disc, xy, yaw)
        assert zone.contains(poly)
        assert not any(overlap(poly, other) for other in layout.polygons[:-1])
        assert any(overlap(poly, other, margin_m=0.0025) for other in layout.polygons[:-1])  # within the gap
    assert len(layout.polygons) > 5


def test_free_placement_keeps_the_margin(rng):
    zone = PickZone((1.0, 0.0), (0.0, 1.0), 0.3, 0.2)
    layout = Layout(zone, margin_m=0.03)
    box = rectangle_footprint((-0.04, -0.02), (0.04, 0.02))
    for _ in range(30):
        layout.place_free(box, float(rng.uniform(-np.pi, np.pi)), rng)
    polys = layout.polygons
    assert len(polys) >= 4
    for i in range(len(polys)):
        for j in range(i):
            assert not overlap(polys[i], polys[j], margin_m=0.029)


def test_generic_blobs_only_in_train_and_val_as_other(dataset):
    root, summary = dataset
    assert summary["counts"]["test"]["generic"] == 0
    assert summary["counts"]["train"]["generic"] > 0
    coco = read_split(root, "test")
    other = next(c["id"] for c in coco["categories"] if c["name"] == GENERIC_CLASS)
    assert not any(a["category_id"] == other for a in coco["annotations"])


def test_usable_blobs_exclude_broken_meshes():
    blobs = usable_blobs()
    assert 168 not in blobs and 824 not in blobs  # NaN vertices; 8 mm across
    assert len(blobs) > 900
    for index in blobs[:20]:
        lo, hi = blob_extent(index)
        side = float(np.max(hi - lo))
        cls = blob_class(index)
        assert cls.size_low[0] * side == pytest.approx(0.04) and cls.size_high[0] * side == pytest.approx(0.10)


def test_limbed_objects_are_one_connected_instance_of_all_their_parts():
    import cv2

    only = Randomisation(objects=(0, 0), generic_objects=(3, 3), compound_probability=0.0, limbed_probability=1.0,
                         distractors=(0, 0), generic_distractors=(0, 0), arm_probability=0.0)
    seen = 0
    with World(CellConfig(), rng=np.random.default_rng(0)) as world:
        stage = CellStage(world, randomisation=only)
        for index in range(4):
            frame = render_frame(stage, SEED, index, "train", CellConfig().classes, only, generic=True)
            for item, inst in zip(frame.scene.items, frame.instances):
                assert item.name == "limbed" and len(inst.bodies) == len(item.primitives) >= 2
                if inst.area_px < 200:  # at the edge of the view
                    continue
                # appendages touch their body: the mask is one piece (but for a pixel or two of a
                # rod seen edge-on)
                _, labels, stats, _ = cv2.connectedComponentsWithStats(inst.mask.astype(np.uint8), connectivity=8)
                assert stats[1:, cv2.CC_STAT_AREA].max() >= 0.97 * inst.area_px
                seen += 1
    assert seen >= 6


def test_test_split_frames_ignore_the_generic_settings():
    """Held-out metrics stay comparable across generator versions: what a test frame holds does
    not depend on the train-only generic objects, compounds, limbed objects or their distractors."""
    zone = PickZone((1.6, 0.0), (0.0, 1.0), 0.3, 0.2)
    bounds = {"duck": (np.array([-0.03, -0.03]), np.array([0.03, 0.03])),
              "mug": (np.array([-0.04, -0.04]), np.array([0.05, 0.04])),
              "lego": (np.array([-0.01, -0.01]), np.array([0.01, 0.01])),
              "teddy": (np.array([-0.04, -0.03]), np.array([0.04, 0.03]))}
    other = Randomisation(generic_objects=(2, 5), compound_probability=0.1, limbed_probability=0.8,
                          generic_distractors=(3, 4))
    for index in range(20):
        a, b = (draw_scene(frame_rng(SEED, index), index, "test", CellConfig().classes, zone, np.eye(4), bounds, r,
                           generic=True) for r in (Randomisation(), other))
        assert a.items == b.items and a.light_direction == b.light_direction
