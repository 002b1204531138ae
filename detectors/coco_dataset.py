"""A torch Dataset over one split of the detector's COCO dataset (format: detectors.coco_format).

Items are in the torchvision detection format: image (3, H, W) float32 in [0, 1] and a target
with boxes (N, 4) float32 xyxy [px], labels (N,) int64 in 1..C, masks (N, H, W) uint8,
image_id int, area (N,) float32, iscrowd (N,) int64.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch

from detectors.coco_format import decode_mask, read_dataset_json, read_split


class CocoSegmentation(torch.utils.data.Dataset):
    """Split ``split`` of dataset directory ``root``.

    transforms: a callable (image, target) -> (image, target) (detectors.transforms), or None.
    include_heldout: also return annotations flagged heldout (their labels may then exceed C:
    held-out classes follow the trained ones); off by default, as the model never trains on them.
    """

    def __init__(self, root: str | Path, split: str, transforms=None, include_heldout: bool = False):
        self.root = Path(root)
        self.split = split
        self.info = read_dataset_json(root)
        self.coco = read_split(root, split)
        self.classes: tuple[str, ...] = tuple(self.info["classes"])
        self.transforms = transforms
        self.include_heldout = include_heldout
        self.images = sorted(self.coco["images"], key=lambda im: im["id"])
        self._anns: dict[int, list[dict]] = {im["id"]: [] for im in self.images}
        for ann in self.coco["annotations"]:
            if include_heldout or not ann.get("heldout", False):
                self._anns[ann["image_id"]].append(ann)

    def __len__(self) -> int:
        return len(self.images)

    @property
    def image_size_hw(self) -> tuple[int, int]:
        """(H, W) shared by every frame of the split (the camera resolution)."""
        sizes = {(im["height"], im["width"]) for im in self.images}
        if len(sizes) != 1:
            raise ValueError(f"data: {self.root / self.split}: frames of several sizes {sorted(sizes)}; "
                             "expected one camera resolution")
        return sizes.pop()

    def read_rgb(self, index: int) -> np.ndarray:
        """Frame ``index`` as (H, W, 3) uint8 RGB."""
        im = self.images[index]
        path = self.root / self.split / im["file_name"]
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ValueError(f"data: could not read image {path}")
        if bgr.shape[:2] != (im["height"], im["width"]):
            raise ValueError(f"data: {path} is {bgr.shape[1]}x{bgr.shape[0]}; annotations.json says "
                             f"{im['width']}x{im['height']}")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def target(self, index: int) -> dict:
        im = self.images[index]
        anns = self._anns[im["id"]]
        H, W = im["height"], im["width"]
        masks = np.zeros((len(anns), H, W), dtype=np.uint8)
        for k, ann in enumerate(anns):
            masks[k] = decode_mask(ann["segmentation"])
        boxes = np.array([a["bbox"] for a in anns], dtype=np.float32).reshape(-1, 4)
        boxes[:, 2:] += boxes[:, :2]  # xywh -> xyxy
        return {
            "boxes": torch.from_numpy(boxes),
            "labels": torch.tensor([a["category_id"] for a in anns], dtype=torch.int64),
            "masks": torch.from_numpy(masks),
            "image_id": int(im["id"]),
            "area": torch.tensor([a["area"] for a in anns], dtype=torch.float32),
            "iscrowd": torch.tensor([a.get("iscrowd", 0) for a in anns], dtype=torch.int64),
        }

    def __getitem__(self, index: int):
        image = torch.from_numpy(self.read_rgb(index)).permute(2, 0, 1).float().div_(255.0)
        target = self.target(index)
        if self.transforms is not None:
            image, target = self.transforms(image, target)
        return image, target


def collate(batch):
    """Lists of images and targets, as torchvision's detection models take them."""
    return tuple(zip(*batch))
