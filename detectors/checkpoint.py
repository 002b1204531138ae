"""Training checkpoints: model, optimiser, scheduler, finished epoch, RNG states, recipe and history.

Written with torch.save after every epoch (to a temporary file, then renamed, so an interrupted
write never leaves a broken ``last.pt``), read back with ``weights_only=True``: everything in it
is tensors, numbers, strings, lists and dicts.
"""

from __future__ import annotations

import random
from pathlib import Path

import torch

LAST = "last.pt"


def rng_state(loader_generator: torch.Generator) -> dict:
    state = {"torch": torch.get_rng_state(), "loader": loader_generator.get_state(),
             "python": list(random.getstate()[1]), "python_version": random.getstate()[0],
             "python_gauss": random.getstate()[2]}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng_state(state: dict, loader_generator: torch.Generator) -> None:
    torch.set_rng_state(state["torch"])
    loader_generator.set_state(state["loader"])
    random.setstate((state["python_version"], tuple(state["python"]), state["python_gauss"]))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def save_checkpoint(directory: str | Path, *, model, optimizer, scheduler, epoch: int, loader_generator,
                    recipe: dict, history: list[dict], train_seconds: float) -> Path:
    """``directory``/last.pt after finished epoch ``epoch`` (1-based)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    state = {"model": model.state_dict(), "optimizer": optimizer.state_dict(), "scheduler": scheduler.state_dict(),
             "epoch": int(epoch), "rng": rng_state(loader_generator), "recipe": recipe, "history": history,
             "model_config": model.config.to_dict(), "train_seconds": float(train_seconds)}
    path = directory / LAST
    tmp = directory / (LAST + ".tmp")
    torch.save(state, tmp)
    tmp.replace(path)
    return path


def load_checkpoint(directory: str | Path) -> dict:
    """The state saved by save_checkpoint; ValueError when there is none or it does not load."""
    path = Path(directory) / LAST
    if not path.is_file():
        raise ValueError(f"resume: no checkpoint at {path}; run without --resume to start, or pass the "
                         "--checkpoint-dir of the run to continue")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for truncated or foreign files
        raise ValueError(f"resume: could not load checkpoint {path} ({type(exc).__name__}: {exc})") from exc
