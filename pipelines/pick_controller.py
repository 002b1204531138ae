"""What both belt modes' controllers share: from sensor readings to tracks, records and bins.

It sees only the :class:`~pipelines.cell_interface.CellInterface`: camera frames through the
detector, the calibrated extrinsics, the belt encoder, the light barrier, the fingers' opening
and the arm's joints. Each frame's detections become perceived objects (masks and depth to
robot-frame clouds through the calibrated extrinsics, pipelines/perception.py) and then tracks
in the belt's frame (pipelines/tracks.py). What it attempts, and why it stops, it reports to the
recorder as :class:`~pipelines.metrics.Attempt` rows; whether an attempt held a real object is
for the scorer to say, not the controller.

Two belt modes (scenario ``belt.mode``), each a :class:`LineController`:

- **stop-and-go** (pipelines/stop_and_go_controller.py): the light barrier at the pick line
  stops the belt for each pick.
- **tracking** (pipelines/tracking_controller.py): the belt never stops; the arm intercepts
  each object and follows it while it closes.
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from app.sim.config import MAX_FINGER_FORCE_N
from app.sim.gripper import CLOSED_EMPTY_M
from app.sim.objects import PRIMITIVES
from app.sim.online_trajectory import axis_limits
from pipelines.bin_fill import BinFill
from pipelines.carry_motion import CarryMotion
from pipelines.class_check import class_heights, class_vote, cloud_plane_share, curved_classes
from pipelines.metrics import Attempt
from pipelines.pick_planner import PickPlanner
from pipelines.tracks import TrackBook

ZONE_BEHIND_M = 0.35  # perceived objects this far upstream of the pick line may still be picked
ZONE_AHEAD_M = 0.6  # ... and this far downstream (where the line's reachable window ends)
IN_VIEW_MARGIN_PX = 12  # a track this far inside the frame's edges should have been seen
OTHER = "other"  # the class of objects the detector knows no class for, and of their bin
# A cloud whose top stands less than this above the belt is the belt itself (a false detection,
# a shadow): the fingertips stop fingertip_clearance_m (12 mm) above the belt, so nothing flatter
# could be held anyway.
FLAT_M = 0.01
EDGE_PX = 2  # a mask with pixels this close to the frame's edge shows part of its object: not tracked yet
REST_SPEED_RAD_S = 0.05  # joint speeds below this, and
REST_ERROR_RAD = 0.005  # joint errors below this: the arm is at rest over the bin
REST_MAX_STEPS = 360  # 1.5 s: a wrist axis lagging its path may need that long
# A release ends once each finger has opened this far beyond its hold; the arm moves on while they
# open the rest of the way (measured, default cell: 5 mm after 5 physics steps, 0.02 s; the whole
# opening to rest took 55 steps).
RELEASE_CLEAR_M = 0.005
# A planned grasp's finger opening narrower than the usual one by at most this [m] is the same
# opening (the planner's stroke is the gripper's in float32).
OPENING_TOLERANCE_M = 1e-4
JAW_CLEARANCE_M = 0.015  # each finger opens this much beyond the object's half side (approach, release)
# An object gripped by a grasp planned on its cloud (a shape the cell has no model of, held where
# its cloud allowed: off its centre of mass, on curved or sloped faces) is gripped with this
# multiple of the scenario's grasp.force_n (at most the fingers' effort limit). At 100 N a teddy
# and L-brackets were shaken out of the fingers in 4 of 100 tracking carries (own-objects, seeds
# 0-1, 50 each); at 150 N in none.
PLANNED_FORCE_SHARE = 1.5
PLACES_TRIED = 3  # the fill pattern's best places tried for a reachable release,
RELEASE_RAISE_M = 0.05  # ... at the pattern's release height, then this much higher each time
RELEASE_CLEARANCE_M = 0.03  # the arm's clearance from the scenery at a release
WALL_CLEARANCE_M = 0.03  # the held object's bottom above a bin's walls while the carry passes over them
WALL_CHECK_STRIDE = 4  # the carry path checked every this many physics steps
BIN_WAIT_STEPS = 48  # with no bin ready, the arm holds the object and looks again after this many steps


def touches_edge(mask: np.ndarray, margin_px: int = EDGE_PX) -> bool:
    """Whether a mask (H, W) bool has pixels within ``margin_px`` of the frame's edge."""
    m = margin_px
    return bool(mask[:m].any() or mask[-m:].any() or mask[:, :m].any() or mask[:, -m:].any())


class LineController:
    """What both modes share: perception into tracks, the record of each attempt, the carry.
    ``track_from_m``: how far upstream of the pick line detections start tracks."""

    track_from_m = ZONE_BEHIND_M

    def __init__(self, scenario, cell, log):
        self.scenario = scenario
        self.cell = cell
        self.log = log
        self.planner = PickPlanner(cell, scenario.grasp)
        c = cell.arm.config
        self.limits = axis_limits(cell.arm.velocity_limits, c.acceleration_time_s, c.jerk_time_s, c.speed_fraction)
        self.motion = CarryMotion(cell, self.limits)  # jerk-limited carries (pipelines/carry_motion.py)
        self.tracks = TrackBook(cell.belt.direction)
        self.view = None  # (K, (H, W)) of the last frame
        self.placed_in: dict[str, int] = {}  # the controller's count of releases per bin (all changes)
        self.fills = {name: BinFill(b.centre_xy, b.inner_size, b.floor_z, b.rim_z, scenario.bins.capacity)
                      for name, b in cell.bins.items()}
        self.changing: set[str] = set()  # bins sent for a change, not yet back
        self.rng = np.random.default_rng(0)  # the grasp planner's sampling (the controller's own)
        self.sorted_classes = {b.class_name for b in cell.bins.values()}  # classes with bins of their own
        # With `other` bins, a detection that does not fit its class goes there (pipelines/class_check.py).
        models = scenario.objects.object_models()
        self.heights = class_heights(self.sorted_classes - {OTHER}, models) if OTHER in self.sorted_classes else {}
        self.curved = curved_classes(self.sorted_classes - {OTHER}, models)

    # -- perception ---------------------------------------------------------------------------
    def observe(self, min_score: float | None = None) -> float:
        """A frame into the tracks (``min_score``: its detections' score threshold, in place of the
        detector's); returns the frame's encoder travel reading [m]."""
        from pipelines.masks import distinct_detections
        from pipelines.perception import perceive

        self.log.phase = "perceive"
        seen = self.cell.detect(min_score)
        # Each object once (a part seen beside its whole, an object in two pieces, a mask over
        # touching objects: pipelines/masks.py); those cut off by the frame start no track (wait
        # for them) but tell that a track there is still on the belt (TrackBook.update).
        distinct = distinct_detections(seen.detections)
        whole = [d for d in distinct if not touches_edge(d.mask)]
        perceived = perceive(whole, seen.depth_m, seen.K, self.cell.T_base_cam, far_m=seen.far_m,
                             plan_for=self._plans_on_cloud, relabel=self._class_vote if self.heights else None,
                             support_z_m=float(self.cell.belt.pick_point[2]), rng=self.rng)
        cut_off = [d for d in distinct if touches_edge(d.mask)]
        partial = perceive(cut_off, seen.depth_m, seen.K, self.cell.T_base_cam, far_m=seen.far_m) if cut_off else []
        self.log.overlay = list(seen.detections)
        belt = self.cell.belt
        in_zone = [o for o in perceived
                   if o.grasp.top_z_m - self.cell.belt_top_z >= FLAT_M
                   and -self.track_from_m <= belt.along(o.grasp.T_base_tcp[:3, 3]) <= ZONE_AHEAD_M
                   and abs(belt.across(o.grasp.T_base_tcp[:3, 3])) <= belt.width_m / 2]
        self.view = (np.asarray(seen.K), seen.depth_m.shape)
        self.tracks.update(in_zone, seen.travel_m, self.in_view, partial=partial)
        return seen.travel_m

    def _class_vote(self, obj) -> tuple[str, dict[str, float]]:
        """The class ``obj`` (a perceived object) is given: its label if it fits it, else ``other``;
        and its votes among its track's sightings (pipelines/class_check.py)."""
        belt = self.cell.belt_top_z
        return class_vote(obj.class_name, obj.class_share, obj.grasp.top_z_m - belt, self.heights, OTHER,
                             plane_share=lambda: cloud_plane_share(obj.points_base, belt), curved=self.curved,
                             binned=self.sorted_classes)

    def _plans_on_cloud(self, class_name: str) -> bool:
        """Whether an object detected as ``class_name`` gets grasps planned on its cloud: all but
        the primitives the cell has bins for (a box, an upright cylinder, a sphere: the top-down
        grasp across the top face fits them). Objects for the ``other`` bins, and meshes such as
        the duck, whose top-down grasp holds only their top (the fingers reach 42 mm below it)."""
        return not (class_name in PRIMITIVES and class_name in self.sorted_classes)

    def in_view(self, T_base_tcp: np.ndarray, margin_px: int = IN_VIEW_MARGIN_PX) -> bool:
        """Whether a grasp point lies in the pick zone and inside the camera's frame (by the
        calibration and the last frame's K and size), ``margin_px`` from its edges: whether the
        next frame should show it."""
        from app.sim import pinhole

        if self.view is None:
            return False
        point = T_base_tcp[:3, 3]
        belt = self.cell.belt
        if not (-self.track_from_m <= belt.along(point) <= ZONE_AHEAD_M):
            return False
        K, (H, W) = self.view
        uv, z = pinhole.project(K, pinhole.transform_points(self.cell.T_cam_base, point[None]))
        u, v = uv[0]
        return bool(z[0] > 0 and margin_px <= u < W - margin_px and margin_px <= v < H - margin_px)

    # -- records ------------------------------------------------------------------------------
    def new_attempt(self, track) -> Attempt:
        self.log.phase = "plan"
        return Attempt(index=len(self.log.attempts), track=track.id,
                       class_name=track.class_among(self.sorted_classes),
                       score=track.score, start_s_sim=self.cell.time_s)

    def finish(self, att: Attempt, start_wall: float, phases: dict) -> None:
        att.cycle_s_sim = self.cell.time_s - att.start_s_sim
        att.cycle_s_wall = time.perf_counter() - start_wall
        att.phases_s_sim = phases
        self.log.overlay = []
        self.log.attempt(att)

    def approach_opening(self, att: Attempt, usual_m: float) -> float:
        """Each finger's opening [m] on the way in: ``usual_m`` within the stroke, or the planned
        grasp's own (``att.jaw_opening_m``, where its pads stay clear of the neighbours' clouds;
        PickPlanner.plan) where that is narrower by more than OPENING_TOLERANCE_M; recorded as
        ``att.approach_opening_m``."""
        usual = min(self.cell.gripper_travel_m, usual_m)
        planned = att.jaw_opening_m
        narrower = np.isfinite(planned) and planned < usual - OPENING_TOLERANCE_M
        att.approach_opening_m = float(planned) if narrower else float(usual)
        return att.approach_opening_m

    @staticmethod
    def jaw_opening(grasp) -> float:
        """Each finger's opening [m] that clears an object: half its larger side, plus margin."""
        return 0.5 * max(grasp.width_m, grasp.length_m) + JAW_CLEARANCE_M

    def grip_force(self, att: Attempt) -> float:
        """The grip force [N] per finger for ``att``'s grasp: the scenario's, PLANNED_FORCE_SHARE
        times that for a grasp planned on the object's cloud."""
        force = self.scenario.grasp.force_n
        return min(MAX_FINGER_FORCE_N, PLANNED_FORCE_SHARE * force) if att.grasp_family else force

    def holding(self) -> bool:
        """The finger opening after a close: fully closed means nothing is between them."""
        return self.cell.finger_opening_m() >= CLOSED_EMPTY_M

    def _come_to_rest(self) -> None:
        """Hold the last target until the measured joints have caught up with it (a release from
        a moving arm throws the object), at most REST_MAX_STEPS."""
        arm = self.cell.arm
        for _ in range(REST_MAX_STEPS):
            if np.max(np.abs(arm.qd())) < REST_SPEED_RAD_S and np.max(np.abs(arm.q() - arm.target)) < REST_ERROR_RAD:
                return
            self.cell.wait(1)

    # -- bins -------------------------------------------------------------------------------
    def bins_for(self, class_name: str) -> list[str]:
        """The bins of the detected class in fill order; a class without a bin goes to the ``other``
        bins where the cell has them, else to the first bin's class."""
        bins = self.cell.bins
        classes = [b.class_name for b in bins.values()]
        name = class_name if class_name in classes else OTHER if OTHER in classes else classes[0]
        return [b.name for b in bins.values() if b.class_name == name]

    def drop_point(self, class_name: str, grasp, check: bool = True) -> tuple[np.ndarray, str]:
        """(TCP release point (3,) [m], bin name) for an object of the detected class held by
        ``grasp`` (the perceived grasp it was picked with: its top, width and length): over the
        next place of the fill pattern (pipelines/bin_fill.py) of the first bin of its class that
        is ready and has room (the first is the nearest in the shipped layouts; the others stand in
        while it is changed, and are sent to be emptied as soon as the first takes over again, so
        that each is empty when it is next needed), as low as :meth:`_can_release_at` accepts (``check``; see
        :meth:`_reachable_place`). A bin found full is sent for a change; with none ready, the arm
        waits holding the object. An object with no place in an empty bin (a cloud wider than any
        of the pattern's places) is released over that bin's centre."""
        footprint = float(max(grasp.width_m, grasp.length_m))
        belt_top = self.cell.belt_top_z
        height = max(float(grasp.top_z_m) - belt_top, 0.0)
        hang = float(grasp.T_base_tcp[2, 3]) - belt_top  # the TCP above the object's bottom
        waited = 0
        while True:
            ranked = self.bins_for(class_name)
            for rank, name in enumerate(ranked):
                if not self._bin_usable(name):
                    continue
                fill = self.fills[name]
                reachable = (lambda point, b=self.cell.bins[name]: self._can_release_at(point, b, hang, footprint)) \
                    if check else None
                found = self._reachable_place(fill, footprint, height, hang, reachable, self.cell.bins[name].drop_point)
                if found is None and fill.count:
                    self._change_bin(name)
                    continue
                if found is None:  # no place even in an empty bin: it is wider, as seen, than the pattern's
                    self.placed_in[name] = self.placed_in.get(name, 0) + 1
                    self.log.bin_wait_s += waited * self.cell.time_step_s
                    return np.asarray(self.cell.bins[name].drop_point, dtype=float), name
                placement, point = found
                fill.commit(placement, height)
                if fill.plan(footprint, height) is None:  # the next one of this size would not fit
                    self._change_bin(name)
                for later in ranked[rank + 1:]:  # a stand-in used during a change goes to be emptied
                    if self._bin_usable(later) and self.fills[later].count:
                        self._change_bin(later)
                self.placed_in[name] = self.placed_in.get(name, 0) + 1
                self.log.bin_wait_s += waited * self.cell.time_step_s
                return point, name
            self.log.phase = "wait for a bin"
            self.cell.wait(BIN_WAIT_STEPS)
            waited += BIN_WAIT_STEPS

    def _can_release_at(self, point, bin_geometry, hang: float, footprint: float) -> bool:
        """Whether the carry reaches ``point`` with the arm RELEASE_CLEARANCE_M clear of the scenery
        (a low release over one bin can swing the forearm over the next) and, along the path it
        would take from here (:meth:`planned_carry`), the held object (``hang`` below the TCP,
        ``footprint`` across) WALL_CLEARANCE_M above the bin's walls."""
        q, _ = self.planner.carry_goal(point)
        if q is None or self.cell.arm_clearance(q) < RELEASE_CLEARANCE_M:
            return False
        path = self.planned_carry(q)
        if path is None:
            return True  # the carry plans its own way there (and is checked as before)
        chain = self.cell.chain
        for q_k in path.positions[::WALL_CHECK_STRIDE]:
            tcp = chain.forward(q_k)[:3, 3]
            if bin_geometry.wall_in_the_way(tcp[:2], footprint / 2, tcp[2] - hang, WALL_CLEARANCE_M):
                return False
        return True

    def planned_carry(self, q_drop):
        """The joint path the carry would take from here to ``q_drop`` (None: not known here)."""
        return None

    @staticmethod
    def _reachable_place(fill, footprint: float, height: float, hang: float, reachable, fallback):
        """(place, TCP release point (3,)): the pattern's best place whose release ``reachable``
        accepts, trying the PLACES_TRIED best at the release height, then RELEASE_RAISE_M higher
        each time up to ``fallback``'s height (the bin's default release point, over its centre),
        then ``fallback`` itself (the model still counts the best place); None when the bin has no
        room."""
        places = list(itertools.islice(fill.plans(footprint, height), PLACES_TRIED))
        if not places:
            return None
        if reachable is None:
            return places[0], np.array([*places[0].xy, places[0].release_z + hang])
        raise_to = float(fallback[2]) - hang
        for k in itertools.count():
            lifted = [p.release_z + k * RELEASE_RAISE_M for p in places]
            if k and min(lifted) > raise_to:
                break
            for placement, z in zip(places, lifted):
                point = np.array([*placement.xy, min(z, raise_to) + hang])
                if reachable(point):
                    return placement, point
        return places[0], np.asarray(fallback, dtype=float)

    def _bin_usable(self, name: str) -> bool:
        """Ready and not waiting for its change; a bin back from a change starts empty."""
        if name in self.changing:
            if not self.cell.bin_ready(name):
                return False
            self.changing.discard(name)
            self.fills[name].reset()
        return self.cell.bin_ready(name)

    def _change_bin(self, name: str) -> None:
        self.cell.request_bin_change(name)
        self.changing.add(name)
