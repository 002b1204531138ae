"""Training augmentations in the torchvision detection convention: each takes and returns (image, target).

image: (3, H, W) float in [0, 1]; target: boxes (N, 4) xyxy [px], labels (N,), masks (N, H, W).
Geometry transforms move boxes and masks with the image; photometric ones touch the image only.
"""

from __future__ import annotations

import torch
from torchvision.transforms import ColorJitter as _ImageColorJitter


class Compose:
    def __init__(self, transforms):
        self.transforms = list(transforms)

    def __call__(self, image, target):
        for t in self.transforms:
            image, target = t(image, target)
        return image, target

    def __repr__(self):
        return f"Compose({', '.join(repr(t) for t in self.transforms)})"


class RandomHorizontalFlip:
    """Mirror left-right with probability p (draws from torch's global generator, seeded by the trainer)."""

    def __init__(self, p: float = 0.5):
        self.p = p

    def __call__(self, image, target):
        if torch.rand(()) >= self.p:
            return image, target
        W = image.shape[-1]
        image = image.flip(-1)
        target = dict(target)
        if target["boxes"].numel():
            boxes = target["boxes"].clone()
            boxes[:, [0, 2]] = W - target["boxes"][:, [2, 0]]
            target["boxes"] = boxes
        target["masks"] = target["masks"].flip(-1)
        return image, target

    def __repr__(self):
        return f"RandomHorizontalFlip(p={self.p})"


class ColorJitter:
    """Brightness, contrast, saturation and hue jitter of the image (torchvision.transforms.ColorJitter)."""

    def __init__(self, brightness=0.3, contrast=0.3, saturation=0.3, hue=0.03):
        self.jitter = _ImageColorJitter(brightness=brightness, contrast=contrast, saturation=saturation, hue=hue)

    def __call__(self, image, target):
        return self.jitter(image).clamp_(0.0, 1.0), target

    def __repr__(self):
        j = self.jitter
        return f"ColorJitter(brightness={j.brightness}, contrast={j.contrast}, saturation={j.saturation}, hue={j.hue})"


def training_transforms() -> Compose:
    """The recipe's augmentations (recorded in the model card)."""
    return Compose([RandomHorizontalFlip(0.5), ColorJitter()])
