"""The task's scorer: which object a grasp was aimed at, and where each object ended.

Reads the ground truth (inside :meth:`~pipelines.ground_truth.GroundTruth.truth`) at the gripper's
close and release, and when an object is let go or the episode ends: the outcome "placed" (in a
bin) or "dropped", the bin, and whether the bin is one of the object's true class.

A mixin of :class:`~pipelines.belt_line.BeltLine`: it uses the line's world (objects, bins, arm,
gripper), what the feeder spawned (``spawned``, ``fed_s``, serials) and the bins emptied by a
change (``emptied``).
"""

from __future__ import annotations

import numpy as np

from pipelines.metrics import PickRecord

SAME_OBJECT_M = 0.1  # a grasp aimed within this of a body's centre (floor plan) was aimed at that body


class Scorer:
    def on_close(self) -> None:
        with self.truth():
            self.grasped = self.gripper.held_body()
            tcp_xy = self.arm.tcp_pose()[:2, 3]
            self.aimed = self.grasped if self.grasped is not None else self.body_aimed_at(tcp_xy)
            if self.aimed is not None:
                self.aim_error_m = float(np.linalg.norm(self.object_pose(self.aimed)[:2, 3] - tcp_xy))

    def on_release(self) -> None:
        with self.truth():
            self.released = self.gripper.held_body()

    def body_aimed_at(self, grasp_xy) -> int | None:
        """The object nearest (floor plan) to a grasp point (2,) [m], within SAME_OBJECT_M."""
        with self.truth():
            best, best_d = None, SAME_OBJECT_M
            for body in sorted(self.objects):
                d = float(np.linalg.norm(self.object_pose(body)[:2, 3] - np.asarray(grasp_xy)[:2]))
                if d < best_d:
                    best, best_d = body, d
            return best

    def _spawned(self, body: int):
        with self.truth():
            obj = self.objects.get(body)
        return obj if obj is not None else next((o for o in reversed(self.spawned) if o.body == body), None)

    def true_class(self, body: int) -> str:
        obj = self._spawned(body)
        return obj.class_name if obj is not None else ""

    def record(self, index: int, body: int | None, serial: int | None = None, **fields) -> PickRecord:
        """A row for ``body`` with its true class and model; ``serial``: the object of that spawn
        (its body id may belong to a later object by now)."""
        known = serial is not None and 0 <= serial < len(self.by_serial)
        obj = self.by_serial[serial] if known else self._spawned(body)
        if obj is not None:
            body = obj.body
        serial = self.serial(body) if serial is None else serial
        return PickRecord(index=index, body=body, true_class=obj.class_name if obj is not None else "",
                          model=(obj.model or "") if obj is not None else "",
                          fed_s_sim=self.fed_s.get(serial, float("nan")), **fields)

    def grasp_error_m(self, body: int, T_base_tcp: np.ndarray) -> float:
        """Horizontal distance [m] of a grasp from the body's centre."""
        with self.truth():
            return float(np.linalg.norm(self.object_pose(body)[:2, 3] - T_base_tcp[:2, 3]))

    def score_placement(self, rec: PickRecord, body: int, falling: bool = False) -> None:
        """Where ``body`` lies now: outcome "placed" (in a bin) or "dropped", the bin's name, and
        whether it is a bin of its true class. ``falling``: just let go, so over a bin's opening
        counts as in it (until :meth:`score_bins` reads where it came to rest)."""
        with self.truth():
            position = self.object_pose(body)[:3, 3] if body in self.objects else np.full(3, np.nan)
        inside = [name for name, b in self.bins.items()
                  if b.contains(position) or (falling and b.above_opening(position))]
        self._score(rec, inside[0] if inside else "")

    def _score(self, rec: PickRecord, bin_name: str) -> None:
        rec.placed_bin = bin_name
        rec.outcome = "placed" if bin_name else "dropped"
        rec.correct = bool(bin_name) and self.bins[bin_name].class_name == rec.true_class

    def in_bins_unrecorded(self, rows: dict[int, PickRecord]) -> list[int]:
        """The serials of objects in a bin with no row in ``rows`` (serial -> record): lifted into
        it with another object in one grasp (or knocked in), never attempted themselves; lying in
        a bin now, or carried away in one by a bin change; in spawn order."""
        with self.truth():
            lying = {self.serial(body) for body in self.objects
                     if any(b.contains(self.object_pose(body)[:3, 3]) for b in self.bins.values())}
        return sorted((lying | set(self.emptied)) - set(rows))

    def score_bins(self, rows: dict[int, PickRecord]) -> None:
        """Read the bins at the end (``rows``: serial -> record): an object counts where it finally
        lies, or in the bin it was carried away in by a bin change."""
        with self.truth():
            for serial, p in rows.items():
                if p.outcome not in ("placed", "dropped"):
                    continue
                if serial in self.emptied:
                    self._score(p, self.emptied[serial])
                elif p.body in self.objects and self.serial(p.body) == serial:
                    self.score_placement(p, p.body)
