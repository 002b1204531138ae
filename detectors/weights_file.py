"""Shipped weights: a safetensors file (no pickle) that names its own architecture, and its model card.

The safetensors metadata holds the format tag, the class names and the ModelConfig, so the
predictor rebuilds the exact network from the file alone; the model card (same stem, ``.json``)
is the human-readable record: data, recipe, metrics, time, hardware, versions.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file

from detectors.model import ModelConfig

FORMAT = "graspdemo-maskrcnn-v1"
MAX_WEIGHTS_BYTES = 25_000_000
REGENERATE = "graspdemo train --data DIR --out FILE"


class WeightsError(ValueError):
    """Missing, unreadable or foreign weights; the message names the file and the command that rebuilds it."""


def card_path(weights_path: str | Path) -> Path:
    return Path(weights_path).with_suffix(".json")


def save_weights(model: torch.nn.Module, path: str | Path, classes: tuple[str, ...], card: dict) -> tuple[Path, Path]:
    """Write ``path`` (safetensors) and its model card; refuses files over MAX_WEIGHTS_BYTES."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    config: ModelConfig = model.config
    tensors = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    size = sum(t.numel() * t.element_size() for t in tensors.values())
    if size > MAX_WEIGHTS_BYTES:
        raise ValueError(f"weights: {size / 1e6:.1f} MB exceeds the {MAX_WEIGHTS_BYTES / 1e6:.0f} MB budget for "
                         "committed weights; choose a smaller ModelConfig")
    metadata = {"format": FORMAT, "classes": json.dumps(list(classes)), "model_config": json.dumps(config.to_dict())}
    tmp = path.with_suffix(path.suffix + ".tmp")
    save_file(tensors, str(tmp), metadata=metadata)
    tmp.chmod(0o644)  # safetensors creates it owner-only
    tmp.replace(path)
    card_file = card_path(path)
    card_file.write_text(json.dumps({"weights": path.name, "format": FORMAT, "classes": list(classes),
                                     "model_config": config.to_dict(), **card}, indent=2) + "\n")
    return path, card_file


def load_weights(path: str | Path) -> tuple[ModelConfig, tuple[str, ...], dict[str, torch.Tensor]]:
    """(config, classes, state_dict) from a weights file; WeightsError when it is missing or corrupt."""
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"weights: {path} not found; produce it with `{REGENERATE}` "
                           f"(e.g. --out {path}) or pass --weights FILE")
    try:
        with safe_open(str(path), framework="pt") as f:
            metadata = f.metadata() or {}
        state = load_file(str(path))
    except (SafetensorError, OSError, ValueError) as exc:
        raise WeightsError(f"weights: {path} is not a readable safetensors file ({exc}); regenerate it with "
                           f"`{REGENERATE}`") from exc
    if metadata.get("format") != FORMAT:
        raise WeightsError(f"weights: {path} has format {metadata.get('format')!r}, expected {FORMAT!r}; "
                           f"regenerate it with `{REGENERATE}`")
    try:
        classes = tuple(json.loads(metadata["classes"]))
        config = ModelConfig.from_dict(json.loads(metadata["model_config"]))
    except (KeyError, TypeError, json.JSONDecodeError, ValueError) as exc:
        raise WeightsError(f"weights: {path}: unreadable metadata ({exc}); regenerate it with `{REGENERATE}`") from exc
    if len(classes) + 1 != config.num_classes:
        raise WeightsError(f"weights: {path}: {len(classes)} classes but the model has {config.num_classes - 1}; "
                           f"regenerate it with `{REGENERATE}`")
    return config, classes, state


def read_card(weights_path: str | Path) -> dict | None:
    """The model card next to ``weights_path``, or None when there is none."""
    p = card_path(weights_path)
    return json.loads(p.read_text()) if p.is_file() else None
