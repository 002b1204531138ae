"""Objects on the belt as the controller knows them: tracks in the belt's frame (pure numpy).

A detection's grasp pose, seen at encoder reading ``travel_m``, moves with the belt: in the belt
frame (the base frame shifted back by the belt's travel along its direction) it stays put. A
track is one object in that frame: its latest grasp pose, the class votes of its detections and
how often it was seen. Detections are associated with tracks by distance in the belt frame;
what the controller gave up on stays remembered by position, so seeing it again does not start
a new track.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

ASSOCIATION_M = 0.05  # a detection within this of a track (belt frame, floor plan) is that track
DUPLICATE_M = 0.10  # an open track this close to one just picked: that object seen elsewhere, or a neighbour
MAX_UNSEEN = 2  # frames in a row that should have shown a track and did not: the object is gone
# A grasp within this of one that closed on nothing, its closing axis and approach within this
# angle of that one's, is the same grasp (a retry goes for another).
SAME_GRASP_M = 0.03
SAME_GRASP_DEG = 30.0
FORGET_BEYOND_M = 0.5  # closed tracks this far past the end of the reachable window are dropped


@dataclass
class Track:
    """One object on the belt. ``T_belt_tcp``: the latest perceived grasp pose (4, 4) in the belt
    frame; ``grasp``: the latest :class:`~app.grasp.GraspPose` (base frame, at its frame's time);
    ``seen_travel_m``: the encoder reading of that frame; ``state``: "open", "given_up" or "done"."""

    id: int
    T_belt_tcp: np.ndarray
    grasp: object
    seen_travel_m: float
    votes: Counter = field(default_factory=Counter)
    scores: list = field(default_factory=list)
    detections: int = 0
    attempts: int = 0
    unseen: int = 0  # frames in a row that should have shown it and did not
    retry_after: int = 0  # after an empty grasp: attempt again only once detected this many times
    state: str = "open"
    planned: tuple = ()  # the latest sighting's planned grasps, relative to T_belt_tcp (perception)
    failed: list = field(default_factory=list)  # belt-frame TCP poses of its grasps that closed on nothing
    hemmed_in: bool = False  # the latest sighting's (perception.PerceivedObject.hemmed_in)
    crowded: bool = False  # the latest sighting's (perception.PerceivedObject.crowded)

    @property
    def class_name(self) -> str:
        """The most voted class (votes weighted: pipelines/class_check.py; ties: the first seen)."""
        return self.votes.most_common(1)[0][0] if self.votes else ""

    def class_among(self, classes) -> str:
        """The most voted of ``classes`` (the classes the cell has bins for), else :attr:`class_name`:
        a cylinder voted cylinder twice and ``other`` three times goes to the cylinder bin."""
        voted = [(n, c) for c, n in self.votes.most_common() if c in classes]
        return voted[0][1] if voted else self.class_name

    @property
    def score(self) -> float:
        return float(np.mean(self.scores)) if self.scores else float("nan")

    def T_base_tcp(self, travel_m: float) -> np.ndarray:
        """The grasp pose in the base frame when the belt has travelled ``travel_m``."""
        T = self.T_belt_tcp.copy()
        T[:3, 3] += travel_m * self._direction
        return T

    def repeats_failure(self, T_belt_tcp: np.ndarray) -> bool:
        """Whether a grasp pose (belt frame) is one that already closed on nothing here: within
        SAME_GRASP_M of it, its closing axis within SAME_GRASP_DEG (either sense: the jaw is
        symmetric) and its approach too."""
        T = np.asarray(T_belt_tcp, dtype=float)
        cos = np.cos(np.radians(SAME_GRASP_DEG))
        return any(np.linalg.norm(F[:3, 3] - T[:3, 3]) < SAME_GRASP_M and abs(F[:3, 1] @ T[:3, 1]) > cos
                   and F[:3, 2] @ T[:3, 2] > cos for F in self.failed)

    _direction: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]), repr=False)


class TrackBook:
    """Tracks of one belt (``direction`` (3,), unit), updated from perceived objects."""

    def __init__(self, direction):
        self.direction = np.asarray(direction, dtype=float)
        self.tracks: list[Track] = []  # open tracks and the closed ones still within reach
        self.started = 0  # tracks started so far (the next track's id)

    def to_belt(self, T_base_tcp: np.ndarray, travel_m: float) -> np.ndarray:
        T = np.asarray(T_base_tcp, dtype=float).copy()
        T[:3, 3] -= travel_m * self.direction
        return T

    def nearest(self, T_belt_tcp: np.ndarray) -> Track | None:
        """The track within ASSOCIATION_M of a detection (belt frame), nearest first. A picked
        track ("done": held when lifted, gone with the carry) is not among them: what is seen at
        its place afterwards is another object (a neighbour the picked one's mask covered)."""
        best, best_d = None, ASSOCIATION_M
        for t in self.tracks:
            if t.state == "done":
                continue
            d = float(np.linalg.norm(t.T_belt_tcp[:2, 3] - T_belt_tcp[:2, 3]))
            if d < best_d:
                best, best_d = t, d
        return best

    def _associate(self, poses: list[np.ndarray]) -> list[Track | None]:
        """One frame's detections (belt-frame poses) to tracks, one to one: the nearest pairs within
        ASSOCIATION_M first; two objects of one frame are two objects, however near their grasps
        (touching balls, a grasp pulled towards a neighbour by a mask that spans both)."""
        pairs = []
        for i, T in enumerate(poses):
            for t in self.tracks:
                if t.state != "done":
                    d = float(np.linalg.norm(t.T_belt_tcp[:2, 3] - T[:2, 3]))
                    if d < ASSOCIATION_M:
                        pairs.append((d, i, t))
        matched: list[Track | None] = [None] * len(poses)
        taken: set[int] = set()
        for _, i, t in sorted(pairs, key=lambda p: (p[0], p[1])):
            if matched[i] is None and t.id not in taken:
                matched[i] = t
                taken.add(t.id)
        return matched

    def update(self, perceived, travel_m: float, in_view=None, partial=()) -> list[Track]:
        """Associate perceived objects (each with ``grasp``, ``class_name``, ``score``) seen at
        encoder reading ``travel_m``; returns the tracks they updated or started. ``partial``:
        objects of the same frame cut off by its edge (their clouds, and their grasps, show part of
        the object): one within ASSOCIATION_M of an open track not seen whole in this frame is a
        sighting of it (``detections``, ``unseen``) that leaves its pose, grasp and votes as its
        last whole sighting gave them; it starts no track. ``in_view`` (T_base_tcp -> bool):
        whether the frame should have shown a track; an open track it should have shown
        MAX_UNSEEN frames in a row and did not is closed as "lost"."""
        touched = []
        poses = [self.to_belt(obj.grasp.T_base_tcp, travel_m) for obj in perceived]
        for obj, T_belt, track in zip(perceived, poses, self._associate(poses)):
            if track is None:
                track = Track(self.started, T_belt, obj.grasp, travel_m, _direction=self.direction)
                self.tracks.append(track)
                self.started += 1
            elif track.state != "open":
                continue  # given up, lost or passed: remembered, not refreshed
            else:
                track.T_belt_tcp, track.grasp, track.seen_travel_m = T_belt, obj.grasp, travel_m
            track.planned = getattr(obj, "planned", ())
            track.hemmed_in = bool(getattr(obj, "hemmed_in", False))
            track.crowded = bool(getattr(obj, "crowded", track.hemmed_in))
            track.votes.update(getattr(obj, "votes", None) or {obj.class_name: 1.0})
            track.scores.append(float(obj.score))
            track.detections += 1
            track.unseen = 0
            touched.append(track)
        for obj in partial:
            track = self.nearest(self.to_belt(obj.grasp.T_base_tcp, travel_m))
            if track is not None and track.state == "open" and all(track is not u for u in touched):
                track.detections += 1
                track.unseen = 0
                touched.append(track)
        if in_view is not None:
            for track in self.open_tracks():
                if track not in touched and in_view(track.T_base_tcp(travel_m)):
                    track.unseen += 1
                    if track.unseen >= MAX_UNSEEN:
                        track.state = "lost"
        return touched

    def doubt_neighbours(self, picked: Track) -> None:
        """Open tracks within DUPLICATE_M of a track just picked may have been that object, seen
        elsewhere, or may be a neighbour touching it: each is attempted only once seen again
        (``retry_after``). The picked object has gone by the next frame, so a track of it is not
        seen again (it is lost or passes) while a neighbour is."""
        for t in self.open_tracks():
            if t is not picked and np.linalg.norm(t.T_belt_tcp[:2, 3] - picked.T_belt_tcp[:2, 3]) < DUPLICATE_M:
                t.retry_after = max(t.retry_after, t.detections + 1)

    def deferred(self, track: Track) -> bool:
        """Whether ``track`` waits for a neighbour (an open track within DUPLICATE_M) to be picked
        first: its latest sighting had no feasible grasp, its cloud touching another's
        (``crowded``), and the neighbour is not crowded; or it was a narrow pinch as well
        (``hemmed_in``) and the neighbour is not hemmed in. If the hemmed-in one was a part of the
        neighbour (a mug's handle beside its body), it leaves with it; else it is seen again
        without the neighbour (:meth:`doubt_neighbours`) and planned afresh, where the grasps the
        neighbour blocked are free."""
        def waits_for(t: Track) -> bool:
            if t is track or np.linalg.norm(t.T_belt_tcp[:2, 3] - track.T_belt_tcp[:2, 3]) >= DUPLICATE_M:
                return False
            return (track.crowded and not t.crowded) or (track.hemmed_in and not t.hemmed_in)

        return (track.crowded or track.hemmed_in) and any(waits_for(t) for t in self.open_tracks())

    def ready_tracks(self) -> list[Track]:
        """Open tracks that may be attempted now: not waiting to be seen again (``retry_after``)
        nor for a neighbour (:meth:`deferred`)."""
        return [t for t in self.open_tracks() if t.detections >= t.retry_after and not self.deferred(t)]

    def open_tracks(self) -> list[Track]:
        return [t for t in self.tracks if t.state == "open"]

    def forget_passed(self, travel_m: float, beyond_along_m: float, pick_point) -> None:
        """Tracks now further than ``beyond_along_m`` downstream of ``pick_point`` are out of reach:
        closed (they are the task's misses; the controller only stops considering them). Closed
        tracks FORGET_BEYOND_M further on are dropped: nothing there can be seen again."""
        kept = []
        for t in self.tracks:
            along = float((t.T_base_tcp(travel_m)[:3, 3] - pick_point) @ self.direction)
            if t.state == "open" and along > beyond_along_m:
                t.state = "passed"
            if t.state == "open" or along <= beyond_along_m + FORGET_BEYOND_M:
                kept.append(t)
        self.tracks = kept
