"""Train the compact Mask R-CNN on a dataset directory; reads top-down like torchvision's references/detection.

data -> model -> optimiser and schedule -> resume -> epochs (train, validate, checkpoint, time
budget) -> test metrics -> safetensors weights + model card. Entry point: ``graspdemo train``.
"""

from __future__ import annotations

import datetime
import hashlib
import math
import os
import platform
import random
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torchvision

from detectors import DEFAULT_WEIGHTS
from detectors.checkpoint import load_checkpoint, restore_rng_state, save_checkpoint
from detectors.coco_dataset import CocoSegmentation, collate
from detectors.engine import evaluate, train_one_epoch
from detectors.model import ModelConfig, build_from_config, device_for
from detectors.transforms import training_transforms
from detectors.weights_file import load_weights, read_card, save_weights

OPTIMIZERS = ("adamw", "sgd")


@dataclass(frozen=True)
class TrainConfig:
    """The recipe. lr: peak learning rate after warm-up; warmup_iters: linear ramp from lr/1000
    (at most a tenth of the run); then cosine decay to zero at the last epoch. max_minutes: wall-clock
    budget for this invocation, checked at epoch boundaries (None: no limit). checkpoint_dir:
    None -> out/checkpoints/<out stem>-seed<seed>. model: ModelConfig overrides (e.g. fpn_channels).
    init: a weights file to start from instead of random init (fine-tuning; see init_from_weights).
    """

    data: Path
    out: Path = DEFAULT_WEIGHTS
    epochs: int = 30
    batch_size: int = 4
    lr: float = 1e-3
    optimizer: str = "adamw"
    weight_decay: float = 1e-4
    warmup_iters: int = 300
    grad_clip: float | None = 10.0
    seed: int = 0
    device: str = "auto"
    max_minutes: float | None = None
    checkpoint_dir: Path | None = None
    resume: bool = False
    workers: int | None = None
    eval_every: int = 1
    progress: bool = True
    model: dict = field(default_factory=dict)
    init: Path | None = None

    def __post_init__(self):
        for name in ("epochs", "batch_size", "eval_every"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}: got {v!r}; expected an integer >= 1")
        if not (isinstance(self.lr, float | int) and math.isfinite(self.lr) and self.lr > 0):
            raise ValueError(f"lr: got {self.lr!r}; expected a positive number")
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"optimizer: got {self.optimizer!r}; expected one of {', '.join(OPTIMIZERS)}")
        if self.max_minutes is not None and not self.max_minutes > 0:
            raise ValueError(f"max_minutes: got {self.max_minutes!r}; expected a positive number of minutes")

    @property
    def checkpoints(self) -> Path:
        if self.checkpoint_dir is not None:
            return Path(self.checkpoint_dir)
        return Path("out") / "checkpoints" / f"{Path(self.out).stem}-seed{self.seed}"

    def recipe(self) -> dict:
        d = asdict(self)
        for k in ("data", "out", "checkpoint_dir", "init"):
            d[k] = None if d[k] is None else str(d[k])
        for k in ("progress", "resume", "max_minutes", "workers", "device"):
            d.pop(k)
        return d


def seed_everything(seed: int) -> torch.Generator:
    """Seed torch, numpy and random; returns the DataLoader's own shuffling generator."""
    torch.manual_seed(seed)
    np.random.seed(seed)
    random.seed(seed)
    return torch.Generator().manual_seed(seed)


def init_from_weights(model: torch.nn.Module, classes: tuple[str, ...], path: Path) -> dict:
    """Load a weights file into ``model`` before training (fine-tuning); returns its provenance for the card.

    Same architecture required. The classes of the file must be a prefix of ``classes``: the
    class-dependent layers (box classifier, box regressor, mask logits), whose first dimension
    grows with the classes appended, take the file's rows for the old classes and keep their
    random init for the new ones. Every other tensor must match in shape.
    """
    config, old_classes, state = load_weights(path)
    if tuple(classes[:len(old_classes)]) != tuple(old_classes):
        raise ValueError(f"init: {path} has classes {list(old_classes)}; the data's classes {list(classes)} must "
                         "start with them (new classes appended at the end)")
    own = model.state_dict()
    mine = {k: v for k, v in model.config.to_dict().items() if k != "num_classes"}
    theirs = {k: v for k, v in config.to_dict().items() if k != "num_classes"}
    if mine != theirs:
        raise ValueError(f"init: {path} was built as {theirs}, this run builds {mine}")
    grown = []
    for name, tensor in state.items():
        target = own[name]
        if tensor.shape == target.shape:
            target.copy_(tensor)
        elif tensor.shape[1:] == target.shape[1:] and tensor.shape[0] < target.shape[0]:
            target[:tensor.shape[0]].copy_(tensor)
            grown.append(name)
        else:
            raise ValueError(f"init: {path}: tensor {name} has shape {tuple(tensor.shape)}, this model "
                             f"{tuple(target.shape)}")
    with open(path, "rb") as f:
        digest = hashlib.sha256(f.read()).hexdigest()
    card = read_card(path) or {}
    return {"file": _portable(path), "sha256": digest, "classes": list(old_classes), "grown_tensors": grown,
            "card": {k: card.get(k) for k in ("data", "recipe", "metrics", "training", "hardware", "date", "init")}}


def warmup_cosine(total_iters: int, warmup_iters: int):
    """LR multiplier per iteration: linear 1e-3 -> 1 over warmup_iters, then cosine 1 -> 0 at total_iters."""
    def factor(it: int) -> float:
        if it < warmup_iters:
            return 1e-3 + (1 - 1e-3) * it / warmup_iters
        t = (it - warmup_iters) / max(1, total_iters - warmup_iters)
        return 0.5 * (1.0 + math.cos(math.pi * min(1.0, t)))
    return factor


def build_optimizer(name: str, model, lr: float, weight_decay: float):
    """AdamW by default (see docs/detector.md: faster start from random init); SGD as in the references."""
    params = [p for p in model.parameters() if p.requires_grad]
    if name == "adamw":
        return torch.optim.AdamW(params, lr=lr, weight_decay=weight_decay)
    return torch.optim.SGD(params, lr=lr, momentum=0.9, weight_decay=weight_decay)


def hardware(device: torch.device) -> dict:
    info = {"device": str(device), "cpu": platform.processor() or platform.machine(), "cpu_count": os.cpu_count(),
            "torch_threads": torch.get_num_threads()}
    if device.type == "cuda":
        info["gpu"] = torch.cuda.get_device_name(device)
    return info


def train(cfg: TrainConfig) -> dict:
    """Run the recipe; returns the model card (also written next to the weights)."""
    t_start = time.perf_counter()
    device = device_for(cfg.device)
    loader_generator = seed_everything(cfg.seed)

    # Data.
    train_set = CocoSegmentation(cfg.data, "train", transforms=training_transforms())
    val_set = CocoSegmentation(cfg.data, "val") if (Path(cfg.data) / "val").is_dir() else None
    test_set = CocoSegmentation(cfg.data, "test") if (Path(cfg.data) / "test").is_dir() else None
    if len(train_set) == 0:
        raise ValueError(f"data: {cfg.data}/train holds no frames")
    workers = cfg.workers if cfg.workers is not None else (0 if device.type == "cpu" else min(4, os.cpu_count() or 1))
    loader = torch.utils.data.DataLoader(train_set, batch_size=cfg.batch_size, shuffle=True, collate_fn=collate,
                                         num_workers=workers, generator=loader_generator,
                                         pin_memory=device.type == "cuda")

    # Model.
    classes = train_set.classes
    model_config = ModelConfig(num_classes=len(classes) + 1, image_size_hw=train_set.image_size_hw, **cfg.model)
    model = build_from_config(model_config)
    init = None
    if cfg.init is not None and not cfg.resume:
        with torch.no_grad():
            init = init_from_weights(model, classes, Path(cfg.init))
        print(f"initialised from {cfg.init} (classes {init['classes']}; grown: {', '.join(init['grown_tensors'])})")
    model = model.to(device)

    # Optimiser and schedule (stepped per iteration).
    optimizer = build_optimizer(cfg.optimizer, model, cfg.lr, cfg.weight_decay)
    total_iters = cfg.epochs * len(loader)
    warmup = min(cfg.warmup_iters, max(1, total_iters // 10))
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, warmup_cosine(total_iters, warmup))

    # Resume.
    start_epoch, history, train_seconds = 0, [], 0.0
    if cfg.resume:
        ckpt = load_checkpoint(cfg.checkpoints)
        if ckpt["model_config"] != model_config.to_dict():
            raise ValueError(f"resume: {cfg.checkpoints} was trained with model {ckpt['model_config']}, "
                             f"this run builds {model_config.to_dict()} (other data or --model options?)")
        if ckpt["recipe"]["optimizer"] != cfg.optimizer:
            raise ValueError(f"resume: checkpoint used optimizer {ckpt['recipe']['optimizer']!r}, this run "
                             f"{cfg.optimizer!r}")
        model.load_state_dict(ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        scheduler.load_state_dict(ckpt["scheduler"])
        restore_rng_state(ckpt["rng"], loader_generator)
        start_epoch, history, train_seconds = ckpt["epoch"], list(ckpt["history"]), ckpt["train_seconds"]
        print(f"resumed from {cfg.checkpoints / 'last.pt'} after epoch {start_epoch}")

    # Epochs.
    budget_s = None if cfg.max_minutes is None else 60.0 * cfg.max_minutes
    stopped = None
    for epoch in range(start_epoch + 1, cfg.epochs + 1):
        t_epoch = time.perf_counter()
        stats = train_one_epoch(model, optimizer, scheduler, loader, device, epoch, progress=cfg.progress,
                                max_grad_norm=cfg.grad_clip)
        record = {"epoch": epoch, **{k: round(v, 5) for k, v in stats.items()}}
        if val_set is not None and (epoch % cfg.eval_every == 0 or epoch == cfg.epochs):
            record["val"] = evaluate(model, val_set, device, progress=cfg.progress, desc="val")
        epoch_s = time.perf_counter() - t_epoch
        train_seconds += epoch_s
        history.append(record)
        save_checkpoint(cfg.checkpoints, model=model, optimizer=optimizer, scheduler=scheduler, epoch=epoch,
                        loader_generator=loader_generator, recipe=cfg.recipe(), history=history,
                        train_seconds=train_seconds)
        val = record.get("val", {})
        print(f"epoch {epoch}/{cfg.epochs}: loss {stats['loss']:.4f}, {stats['s_per_iteration']:.2f} s/it, "
              f"val mask AP50 {_fmt(val.get('mask_ap50'))} AP {_fmt(val.get('mask_ap'))}, {epoch_s:.0f} s", flush=True)
        if budget_s is not None and epoch < cfg.epochs and time.perf_counter() - t_start + epoch_s > budget_s:
            stopped = f"time budget of {cfg.max_minutes} min: another epoch (~{epoch_s:.0f} s) would overrun it"
            print(f"stopping after epoch {epoch}: {stopped}", flush=True)
            break
    epochs_done = history[-1]["epoch"] if history else start_epoch

    # Test metrics, weights and card.
    metrics = {}
    if val_set is not None:
        metrics["val"] = evaluate(model, val_set, device, progress=cfg.progress, desc="val")
    if test_set is not None:
        metrics["test"] = evaluate(model, test_set, device, progress=cfg.progress, desc="test")
    iterations = sum(h["iterations"] for h in history)
    step_seconds = sum(h["seconds"] for h in history)  # optimiser steps only, without validation
    card = {
        "input_size_hw": list(model_config.image_size_hw),
        "data": {"dir": str(cfg.data), "dataset": train_set.info,
                 "frames": {s.split: len(s) for s in (train_set, val_set, test_set) if s is not None}},
        "recipe": {**cfg.recipe(), "epochs_done": epochs_done, "schedule": f"linear warm-up over {warmup} "
                   "iterations from lr/1000, then cosine to 0", "augmentations": repr(train_set.transforms),
                   "iterations_per_epoch": len(loader)},
        "metrics": metrics,
        "init": init,
        "training": {"complete": epochs_done >= cfg.epochs, "stopped": stopped, "seconds": round(train_seconds, 1),
                     "iterations": iterations, "s_per_iteration": round(step_seconds / max(1, iterations), 3),
                     "checkpoint": _portable(cfg.checkpoints / "last.pt"), "history": history},
        "hardware": hardware(device),
        "versions": {"torch": torch.__version__, "torchvision": torchvision.__version__,
                     "python": platform.python_version()},
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }
    weights, card_file = save_weights(model, cfg.out, classes, card)
    print(f"wrote {weights} and {card_file}")
    return card


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.3f}"


def _portable(path: Path) -> str:
    """``path`` relative to the working folder (the repository, for `make` and the docs' commands) when it
    lies inside it: no machine paths in model cards."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)
