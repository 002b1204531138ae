"""`graspdemo dataset`, `train`, `eval-detector`, `eval-grasp` (perception; being built)."""

from __future__ import annotations


def register(sub) -> None:
    """No perception commands yet (issue 5)."""
