"""The task's ground truth and its guard: what only the task (the belt line and its scorer) reads.

Every ground-truth read of the task itself runs inside :meth:`GroundTruth.truth`. With the guard
on (:meth:`GroundTruth.guard_truth`, the firewall test) the world's ground-truth accessors (object
poses, the object registry, the body between the fingers) raise :class:`GroundTruthAccess`
outside it, so a controller that reached for them would fail the test.

A mixin of :class:`~pipelines.belt_line.BeltLine` (before :class:`~app.sim.world.World`): it
uses the world's ``objects``, ``gripper`` and pose accessors, and the line's ``guard`` flag.
"""

from __future__ import annotations

import contextlib

import numpy as np


class GroundTruthAccess(RuntimeError):
    """Raised (with ``guard=True``) when something outside the task reads the world's ground truth."""


class GuardedObjects(dict):
    """The world's object registry (body -> SpawnedObject) that refuses reads outside the task."""

    def __init__(self, line, items):
        super().__init__(items)
        self._line = line


def _guarded(name: str):
    read = getattr(dict, name)

    def guarded(self, *args, **kwargs):
        self._line.check_truth("objects")
        return read(self, *args, **kwargs)

    guarded.__name__ = name
    return guarded


for _name in ("__getitem__", "get", "__iter__", "__contains__", "__len__", "items", "values", "keys"):
    setattr(GuardedObjects, _name, _guarded(_name))


class GroundTruth:
    _truth_depth = 0
    guard = False

    def guard_truth(self) -> None:
        """Make the world's ground truth refuse reads outside :meth:`truth`."""
        self.objects = GuardedObjects(self, self.objects)
        held_body = self.gripper.held_body

        def guarded_held_body():
            self.check_truth("gripper.held_body")
            return held_body()

        self.gripper.held_body = guarded_held_body

    @contextlib.contextmanager
    def truth(self):
        """The task's own ground-truth reads (scoring, the sensors' simulation) run in here."""
        self._truth_depth += 1
        try:
            yield
        finally:
            self._truth_depth -= 1

    def check_truth(self, what: str) -> None:
        if self.guard and self._truth_depth == 0:
            raise GroundTruthAccess(f"{what}: ground truth read outside the task")

    def object_pose(self, body: int) -> np.ndarray:
        self.check_truth("object_pose")
        return super().object_pose(body)

    def object_position(self, body: int) -> tuple[float, float, float]:
        self.check_truth("object_position")
        return super().object_position(body)
