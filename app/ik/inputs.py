"""Input checks shared by every IK solver: one place, messages that say what was expected."""

from __future__ import annotations

import numpy as np

from app.spatial import as_transform


def check_target(T_target) -> np.ndarray:
    """A finite (4, 4) rigid transform, else ValueError."""
    return as_transform(T_target, name="target")


def check_seed(chain, seed) -> np.ndarray:
    """The seed as (n,) floats; None means the middle of the joint limits."""
    if seed is None:
        return chain.mid_limits.copy()
    return chain.check_q(seed, name="seed")


def check_positive(value: float, name: str) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name}: expected a positive finite number, got {value!r}")
    return value


def check_count(value: int, name: str, minimum: int = 1) -> int:
    if int(value) != value or value < minimum:
        raise ValueError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return int(value)
