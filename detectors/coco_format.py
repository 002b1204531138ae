"""The detector's dataset format on disk: COCO instance segmentation per split, plus dataset.json.

Layout (docs/detector.md)::

    DIR/dataset.json                  {"format", "classes", "heldout_classes", "splits", ...metadata}
    DIR/{train,val,test}/images/000000.png        RGB, the camera's resolution
    DIR/{train,val,test}/annotations.json         COCO: images, annotations, categories

Category ids are 1..C for ``classes`` (label = category id; 0 is background), then C+1.. for
``heldout_classes`` (identities only held-out objects use). An annotation's optional
``"heldout": true`` marks an object whose identity never appears in training; the model trains
and is scored per class on the others, and class-agnostically on these (detectors.coco_eval).

Pure numpy + pycocotools; the torch reader is detectors.coco_dataset, the writer below is what
``graspdemo dataset`` and the synthetic smoke generator both use.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
from pycocotools import mask as mask_utils

FORMAT = "graspdemo-coco-v1"
SPLITS = ("train", "val", "test")
DATASET_FILE = "dataset.json"
ANNOTATIONS_FILE = "annotations.json"
IMAGES_DIR = "images"


def encode_mask(mask: np.ndarray) -> dict:
    """(H, W) bool -> COCO RLE {"size": [H, W], "counts": str} (JSON-ready)."""
    rle = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
    return {"size": [int(rle["size"][0]), int(rle["size"][1])], "counts": rle["counts"].decode("ascii")}


def decode_mask(rle: dict) -> np.ndarray:
    """COCO RLE (counts as str or bytes) -> (H, W) bool."""
    counts = rle["counts"]
    r = {"size": list(rle["size"]), "counts": counts.encode("ascii") if isinstance(counts, str) else counts}
    return mask_utils.decode(r).astype(bool)


def mask_bbox_xywh(mask: np.ndarray) -> list[float]:
    """Tight COCO box [x, y, w, h] [px] of a non-empty mask (w = columns spanned)."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        raise ValueError("mask_bbox_xywh: the mask is empty")
    return [float(cols[0]), float(rows[0]), float(cols[-1] - cols[0] + 1), float(rows[-1] - rows[0] + 1)]


def category_list(classes: tuple[str, ...], heldout_classes: tuple[str, ...] = ()) -> list[dict]:
    names = list(classes) + list(heldout_classes)
    if len(set(names)) != len(names):
        raise ValueError(f"classes: names must be unique across classes and heldout_classes; got {names}")
    return [{"id": k + 1, "name": n} for k, n in enumerate(names)]


class SplitWriter:
    """Writes one split: PNG frames and, on close(), annotations.json.

    classes / heldout_classes: as in dataset.json. add() takes one frame and its instances;
    instances whose mask is empty (fully occluded, out of view) are skipped.
    """

    def __init__(self, root: str | Path, split: str, classes: tuple[str, ...], heldout_classes: tuple[str, ...] = ()):
        if split not in SPLITS:
            raise ValueError(f"split: got {split!r}; expected one of {SPLITS}")
        self.dir = Path(root) / split
        (self.dir / IMAGES_DIR).mkdir(parents=True, exist_ok=True)
        self.categories = category_list(tuple(classes), tuple(heldout_classes))
        self._cat_id = {c["name"]: c["id"] for c in self.categories}
        self.images: list[dict] = []
        self.annotations: list[dict] = []

    def add(self, rgb: np.ndarray, masks: list[np.ndarray], class_names: list[str],
            heldout: list[bool] | None = None) -> int:
        """Write frame ``rgb`` (H, W, 3) uint8 with instance ``masks`` ((H, W) bool each); returns its image id."""
        if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
            raise ValueError(f"rgb: got {rgb.dtype} {rgb.shape}; expected (H, W, 3) uint8")
        heldout = [False] * len(masks) if heldout is None else list(heldout)
        if not len(masks) == len(class_names) == len(heldout):
            raise ValueError(f"masks, class_names, heldout: lengths {len(masks)}, {len(class_names)}, "
                             f"{len(heldout)} differ")
        image_id = len(self.images)
        name = f"{IMAGES_DIR}/{image_id:06d}.png"
        H, W = rgb.shape[:2]
        if not cv2.imwrite(str(self.dir / name), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
            raise OSError(f"could not write {self.dir / name}")
        self.images.append({"id": image_id, "file_name": name, "width": int(W), "height": int(H)})
        for mask, cls, held in zip(masks, class_names, heldout):
            if cls not in self._cat_id:
                raise ValueError(f"class name: got {cls!r}; expected one of {list(self._cat_id)}")
            mask = np.asarray(mask, dtype=bool)
            if mask.shape != (H, W):
                raise ValueError(f"mask: got shape {mask.shape}; expected the frame's ({H}, {W})")
            area = int(mask.sum())
            if area == 0:
                continue
            ann = {"id": len(self.annotations) + 1, "image_id": image_id, "category_id": self._cat_id[cls],
                   "bbox": mask_bbox_xywh(mask), "area": area, "iscrowd": 0, "segmentation": encode_mask(mask)}
            if held:
                ann["heldout"] = True
            self.annotations.append(ann)
        return image_id

    def close(self) -> Path:
        path = self.dir / ANNOTATIONS_FILE
        coco = {"images": self.images, "annotations": self.annotations, "categories": self.categories}
        path.write_text(json.dumps(coco))
        return path


def write_dataset_json(root: str | Path, classes: tuple[str, ...], splits: dict[str, int],
                       heldout_classes: tuple[str, ...] = (), **metadata) -> Path:
    """DIR/dataset.json: format tag, classes, split sizes and the generator's metadata (seed, camera, ...)."""
    info = {"format": FORMAT, "classes": list(classes), "heldout_classes": list(heldout_classes),
            "splits": dict(splits), **metadata}
    path = Path(root) / DATASET_FILE
    path.write_text(json.dumps(info, indent=2) + "\n")
    return path


def read_dataset_json(root: str | Path) -> dict:
    """DIR/dataset.json, checked: a dict with a non-empty list of unique ``classes``."""
    path = Path(root) / DATASET_FILE
    if not path.is_file():
        raise ValueError(f"data: {path} not found; expected a dataset directory written by "
                         "`graspdemo dataset --out DIR` (docs/detector.md)")
    try:
        info = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"data: {path} is not valid JSON ({exc})") from exc
    classes = info.get("classes") if isinstance(info, dict) else None
    if not isinstance(classes, list) or not classes or not all(isinstance(c, str) for c in classes):
        raise ValueError(f"data: {path}: 'classes' must be a non-empty list of names; got {classes!r}")
    category_list(tuple(classes), tuple(info.get("heldout_classes", ())))
    return info


def read_split(root: str | Path, split: str) -> dict:
    """DIR/split/annotations.json as a COCO dict, checked against dataset.json's classes."""
    if split not in SPLITS:
        raise ValueError(f"split: got {split!r}; expected one of {SPLITS}")
    info = read_dataset_json(root)
    path = Path(root) / split / ANNOTATIONS_FILE
    if not path.is_file():
        raise ValueError(f"data: {path} not found; the dataset has no {split!r} split")
    coco = json.loads(path.read_text())
    for key in ("images", "annotations", "categories"):
        if not isinstance(coco.get(key), list):
            raise ValueError(f"data: {path}: missing COCO list {key!r}")
    expected = category_list(tuple(info["classes"]), tuple(info.get("heldout_classes", ())))
    got = [{"id": c["id"], "name": c["name"]} for c in coco["categories"]]
    if got != expected:
        raise ValueError(f"data: {path}: categories {got} do not match dataset.json's classes "
                         f"(expected {expected})")
    n_classes = len(info["classes"])
    image_ids = {im["id"] for im in coco["images"]}
    for ann in coco["annotations"]:
        if ann["image_id"] not in image_ids:
            raise ValueError(f"data: {path}: annotation {ann['id']} refers to unknown image {ann['image_id']}")
        if not ann.get("heldout", False) and not 1 <= ann["category_id"] <= n_classes:
            raise ValueError(f"data: {path}: annotation {ann['id']} has category {ann['category_id']}, a held-out "
                             f"class, but no \"heldout\": true flag")
    if split == "train" and any(a.get("heldout", False) for a in coco["annotations"]):
        raise ValueError(f"data: {path}: the train split holds annotations flagged heldout; held-out "
                         "identities belong to val/test only")
    return coco
