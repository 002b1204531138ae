"""Smoke-test data only: random coloured shapes on a noisy background, written in the detector's format.

Not the cell: it exists so the reader, training, evaluation and predictor can be tested without
the simulator (the real frames come from ``graspdemo dataset``). Classes "rectangle" and
"ellipse"; the test split also holds "triangle" objects flagged heldout (an identity never seen in
training). Masks are exact (later shapes occlude earlier ones). Seeded and reproducible.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from detectors.coco_format import SplitWriter, write_dataset_json

CLASSES = ("rectangle", "ellipse")
HELDOUT_CLASSES = ("triangle",)


def _draw(label_map: np.ndarray, shape: str, value: int, rng: np.random.Generator, size_px: tuple[int, int]) -> None:
    H, W = label_map.shape
    a, b = (float(s) / 2 for s in rng.uniform(size_px[0], size_px[1], size=2))
    cx, cy = rng.uniform(a, W - a), rng.uniform(b, H - b)
    angle = float(rng.uniform(0, 180))
    if shape == "ellipse":
        cv2.ellipse(label_map, (round(cx), round(cy)), (round(a), round(b)), angle, 0, 360, value, -1)
        return
    if shape == "rectangle":
        corners = np.array([[-a, -b], [a, -b], [a, b], [-a, b]])
    else:  # triangle
        corners = np.array([[0.0, -b], [a, b], [-a, b]])
    t = np.deg2rad(angle)
    R = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    pts = corners @ R.T + [cx, cy]
    cv2.fillPoly(label_map, [np.round(pts).astype(np.int32)], value)


def synthetic_frame(rng: np.random.Generator, size_hw: tuple[int, int], shapes: list[str],
                    size_px: tuple[int, int] = (20, 70)) -> tuple[np.ndarray, list[np.ndarray]]:
    """One frame: rgb (H, W, 3) uint8 and one (H, W) bool mask per entry of ``shapes`` (may be empty)."""
    H, W = size_hw
    label_map = np.zeros((H, W), dtype=np.int32)
    for k, shape in enumerate(shapes, start=1):
        _draw(label_map, shape, k, rng, size_px)
    background = rng.uniform(60, 190, size=3)
    rgb = np.empty((H, W, 3), dtype=np.float64)
    rgb[:] = background
    for k in range(1, len(shapes) + 1):
        rgb[label_map == k] = rng.uniform(0, 255, size=3)
    rgb += rng.normal(0.0, 8.0, size=rgb.shape)
    masks = [label_map == k for k in range(1, len(shapes) + 1)]
    return np.clip(rgb, 0, 255).astype(np.uint8), masks


def write_synthetic_dataset(root: str | Path, images: dict[str, int] | None = None,
                            size_hw: tuple[int, int] = (240, 320), seed: int = 0, max_objects: int = 4,
                            size_px: tuple[int, int] = (20, 70)) -> Path:
    """Write a tiny dataset to ``root`` (splits -> number of frames); returns ``root``."""
    images = {"train": 8, "val": 2, "test": 2} if images is None else images
    rng = np.random.default_rng(seed)
    root = Path(root)
    for split, n in images.items():
        writer = SplitWriter(root, split, CLASSES, HELDOUT_CLASSES)
        for _ in range(n):
            count = int(rng.integers(1, max_objects + 1))
            names = [CLASSES[int(rng.integers(len(CLASSES)))] for _ in range(count)]
            if split == "test":
                names.append(HELDOUT_CLASSES[0])
            rgb, masks = synthetic_frame(rng, size_hw, names, size_px)
            writer.add(rgb, masks, names, [n in HELDOUT_CLASSES for n in names])
        writer.close()
    write_dataset_json(root, CLASSES, images, HELDOUT_CLASSES, generator="detectors.synthetic (smoke test only)",
                       seed=seed, image_size_hw=list(size_hw), max_objects=max_objects, size_px=list(size_px))
    return root
