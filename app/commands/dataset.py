"""`graspdemo dataset` and `graspdemo eval-grasp` (being built)."""

from __future__ import annotations


def register(sub) -> None:
    """Nothing registered yet."""
