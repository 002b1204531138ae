"""One headless pick-and-place episode: calibrate, feed the belt, perceive, pick, sort, record.

    metrics = run_episode(load_scenario("default"), seed=0, out_dir="out/episodes")

Order of an episode (every loop bounded in simulation steps, one seeded generator):

1. **Calibrate** (scenario ``[calibration]``): in the cell with the sphere tool
   (pipelines/sim_calibration.py, the scenario's camera) or read a calibration file. Perception
   uses this estimate of T_base_cam, never the simulator's true camera pose.
2. **Belt**: a feeder puts the scenario's objects on the belt's upstream end, one every
   ``spacing_m`` of belt travel; a light barrier stops the belt when an object reaches the pick
   zone. Objects that get ``MISS_ALONG_M`` past the pick zone are recorded as missed and removed.
3. **Pick cycle** (belt stopped): camera frame -> detector -> ``perceive`` (calibrated
   extrinsics) -> the most downstream object in the pick zone -> production IK for the pose above
   it, joint move, linear descend, close, lift; the grasp is checked by the gripper's contacts
   after the lift, a failed grasp is retried ``grasp.retries`` times from a fresh frame; the belt
   restarts once the object is up; carry to the bin of the *detected* class, release, back home.
4. **Records** (pipelines/metrics.py): a row per object, written after every pick, so a partial
   run keeps what it finished; the video and a summary PNG at the end.

Names carry the scenario and seed: ``<scenario>_seed<S>.json`` / ``.mp4`` / ``.png``.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

# torchvision must be imported before PyBullet's EGL renderer plugin loads: importing it afterwards
# segfaults (torchvision pulls in triton, whose LLVM clashes with the renderer's Mesa LLVM).
import detectors.predictor  # noqa: F401, I001
from app.sim.config import ArmConfig, BeltConfig, BinLayout, CameraConfig, CellConfig, GripperConfig, RobotConfig
from app.sim.gripper import FINGERTIP_BEYOND_TCP_M
from app.sim.objects import SpawnSchedule, plan_spawns
from app.sim.world import World
from app.spatial import rot_z
from pipelines.metrics import PickRecord, episode_totals, pick_dict, write_json
from pipelines.scenario import Scenario

MISS_ALONG_M = 0.6  # past the pick zone by this much [m] along the belt: out of reach, missed
ZONE_BEHIND_M = 0.35  # perceived objects this far upstream of the pick line may still be picked
ON_BELT_M = 0.12  # an object's base within this height above the belt top is "on the belt"
BELT_CHUNK_STEPS = 6  # while the belt runs, time passes in chunks this long (the barrier acts every step)
RELEASE_SETTLE_STEPS = 120  # after the last release, before the bins are read
# The wrist (link5's housing) reaches 25 mm below the TCP in a top-down pose (measured from its
# AABB at the pick zone): the TCP may go at most this far below an object's top, or the wrist
# knocks the object over (seen: tall cylinders tipped during the descend).
MAX_TCP_BELOW_TOP_M = 0.012
MIN_ARM_CLEARANCE_M = 0.01  # arm links to belt, bins and floor at the grasp configuration
YAW_STEP_RAD = np.radians(15.0)  # jaw-yaw continuation step of the grasp planning
CARRY_IK_STEP_M = 0.05  # continuation step of the drop pose's IK
CARRY_BELT_MARGIN_M = 0.15  # the held object stays lifted until the TCP is this far off the belt
JAW_MARGIN_M = 0.02  # open jaws this much wider than the side they close across (perception errors)
MAX_TCP_LAG_M = 0.005  # TCP distance from the grasp pose after the descend (no settling waited for)


def cell_config(scenario: Scenario) -> CellConfig:
    """The cell a scenario describes (app.sim validates it once more); the arm starts at its
    robot's home (app.sim.config.ROBOT_PROFILES)."""
    s = scenario
    camera = CameraConfig(eye_m=s.camera.eye_m, target_m=s.camera.target_m, fovy_deg=s.camera.fovy_deg,
                          width_px=s.camera.width_px, height_px=s.camera.height_px,
                          depth_noise_m_at_1m=s.camera.depth_noise_m_at_1m, rgb_noise_std=s.camera.rgb_noise_std,
                          renderer=s.camera.renderer)
    return CellConfig(
        belt=BeltConfig(speed_mps=s.belt.speed_mps, pick_offset_m=s.belt.pick_offset_m, centre_xy_m=s.belt.centre_xy_m,
                        top_height_m=s.belt.top_height_m),
        camera=camera,
        bins=BinLayout(radius_m=s.bins.radius_m, angles_deg=s.bins.angles_deg,
                       size_m=(*BinLayout.size_m[:2], s.bins.height_m)),
        classes=s.bin_classes,
        arm=ArmConfig(speed_fraction=s.robot.speed_fraction),
        gripper=GripperConfig(force_n=s.grasp.force_n),
        robot=RobotConfig(model=s.robot.model),
    )


def output_paths(scenario: Scenario, seed: int, out_dir: Path, video: bool) -> dict[str, str]:
    stem = Path(out_dir) / f"{scenario.name}_seed{seed}"
    paths = {"metrics": f"{stem}.json", "summary_png": f"{stem}.png"}
    if video:
        paths["video"] = f"{stem}.mp4"
    return paths


# -- calibration -----------------------------------------------------------------------------
def calibrate(scenario: Scenario, cell: CellConfig, seed: int, calibration_file: str | None = None) -> tuple:
    """(T_base_cam estimate (4, 4), report dict) per the scenario's [calibration] (or a file)."""
    start = time.perf_counter()
    c = scenario.calibration
    T_base_cam_true = _true_T_base_cam(cell.camera)
    path = calibration_file or (c.file if c.mode == "file" else None)
    if path:
        from app.calibration import read_calibration

        record = read_calibration(path)
        T = record.T_base_cam
        report = {"mode": "file", "file": str(path), "method": record.method}
    else:
        from pipelines.sim_calibration import SimCalibrationConfig, calibrate_in_sim

        config = SimCalibrationConfig(poses=c.poses, depth_noise_mm=c.depth_noise_mm, method=c.method, seed=seed,
                                      renderer=cell.camera.renderer, camera=replace(cell.camera,
                                                                                    depth_noise_m_at_1m=0.0),
                                      cell=cell)
        sim_report, _, _, calibration = calibrate_in_sim(config)
        T = np.linalg.inv(calibration.T_cam_base)
        report = {"mode": "sim", "poses": sim_report["poses_used"], "method": c.method,
                  "depth_noise_mm": c.depth_noise_mm}
    from app.calibration import rotation_error_deg, translation_error_mm

    T_cam_base, T_cam_base_true = np.linalg.inv(T), np.linalg.inv(T_base_cam_true)
    report["translation_error_mm"] = translation_error_mm(T_cam_base, T_cam_base_true)
    report["rotation_error_deg"] = rotation_error_deg(T_cam_base, T_cam_base_true)
    report["calibration_wall_s"] = time.perf_counter() - start
    return T, report


def _true_T_base_cam(camera: CameraConfig) -> np.ndarray:
    from app.sim import pinhole

    return pinhole.look_at(camera.eye_m, camera.target_m, camera.up)


# -- the belt with a feeder and a light barrier ----------------------------------------------
class BeltCell(World):
    """The cell plus what a conveyor line adds: a feeder that places the next object every
    ``spacing_m`` of belt travel, a light barrier at the pick zone that stops the belt, and an
    observer called after every physics step (the video). The arm and gripper step through
    :meth:`step`, so the barrier also acts while they move."""

    def __init__(self, config: CellConfig, rng: np.random.Generator, events, spacing_m: float, stop_at_zone: bool,
                 on_step=None):
        self._feed = list(events)
        self._fed = 0
        self.spacing_m = spacing_m
        self.stop_at_zone = stop_at_zone
        self.on_step = on_step
        self.travel_m = 0.0
        self.claimed: set[int] = set()  # objects a pick cycle owns or gave up on: the barrier ignores them
        self.carrying: int | None = None  # the body in the gripper on its way to a bin: never "missed"
        self.passed: list[int] = []  # objects that went past the pick zone, in order
        self.barrier_body: int | None = None
        self.spawned: list = []
        super().__init__(config, rng)
        self.run_speed_mps = config.belt.speed_mps

    @property
    def belt_running(self) -> bool:
        return self.conveyor.speed_mps > 0

    @property
    def fed_all(self) -> bool:
        return self._fed == len(self._feed)

    def start_belt(self) -> None:
        self.barrier_body = None
        self.conveyor.speed_mps = self.run_speed_mps

    def stop_belt(self) -> None:
        self.conveyor.speed_mps = 0.0

    def along(self, body: int) -> tuple[float, float]:
        """(distance downstream of the pick line, height above the belt top) [m] of a body; the
        height is NaN when the body is not above the belt's footprint."""
        position = self.object_pose(body)[:3, 3]
        rel = position - self.conveyor.pick_point
        along = float(rel @ self.conveyor.direction)
        return along, float(rel[2]) if self.conveyor.over(position) else float("nan")

    def on_belt(self) -> list[int]:
        """Unclaimed objects resting on the belt, in body order."""
        out = []
        for body in sorted(self.objects):
            if body in self.claimed:
                continue
            _, up = self.along(body)
            if -0.05 <= up <= ON_BELT_M:
                out.append(body)
        return out

    def step(self, count: int = 1) -> None:
        for _ in range(int(count)):
            if self.belt_running:
                self._feed_and_watch()
            super().step(1)
            if self.on_step is not None:
                self.on_step(self)

    def _feed_and_watch(self) -> None:
        if self._fed < len(self._feed) and self.travel_m >= self._fed * self.spacing_m:
            e = self._feed[self._fed]
            xy = self.conveyor.spawn_point[:2] + e.across_m * self.conveyor.lateral[:2]
            self.spawned.append(self.spawn(e.class_name, xy, e.yaw_rad, size=e.size, mass_kg=e.mass_kg, rgb=e.rgb))
            self._fed += 1
        self.travel_m += self.conveyor.speed_mps * self.config.time_step_s
        for body in sorted(self.objects):
            if body == self.carrying:  # its arc to the bin may pass low over the belt's downstream end
                continue
            along, up = self.along(body)
            if along > MISS_ALONG_M and -0.05 <= up <= ON_BELT_M:
                self.passed.append(body)
                self.remove(body)
            elif (self.stop_at_zone and body not in self.claimed and along >= 0.0 and -0.05 <= up <= ON_BELT_M
                  and self.barrier_body is None):
                self.barrier_body = body
                self.stop_belt()


# -- detectors -------------------------------------------------------------------------------
def make_detector(kind: str, world: World):
    """A frame detector (``detect(frame) -> list[Detection]``): "oracle" (the segmentation buffer
    and the world's object registry) or "maskrcnn" (the learned model on frame.rgb)."""
    from detectors.oracle import OracleDetector, frame_detector

    if kind == "maskrcnn":
        from detectors.predictor import MaskRCNNDetector

        return frame_detector(MaskRCNNDetector.load())
    if kind == "oracle":
        return OracleDetector.for_world(world)
    raise ValueError(f"detector: got {kind!r}; expected one of oracle, maskrcnn")


# -- the episode -----------------------------------------------------------------------------
class Episode:
    """Runs one scenario with one seed; see the module docstring. ``detector``: a callable
    frame detector, ``detect(frame) -> detections`` (default: the scenario's kind via :func:`make_detector`)."""

    def __init__(self, scenario: Scenario, seed: int, out_dir, video: bool = True, detector=None,
                 detector_kind: str | None = None, calibration_file: str | None = None, progress=None):
        self.scenario = scenario
        self.seed = int(seed)
        self.out_dir = Path(out_dir)
        self.paths = output_paths(scenario, self.seed, self.out_dir, video)
        self.video_on = video
        self.detector = detector
        self.detector_kind = detector_kind or scenario.detector
        self.calibration_file = calibration_file
        self.progress = progress
        self.phase = "start"
        self.picks: list[PickRecord] = []
        self.overlay: list = []
        self.video = None

    # -- bookkeeping --
    def _caption(self, world) -> str:
        placed = sum(p.correct for p in self.picks)
        return (f"{self.scenario.name} seed {self.seed}  t={world.time_s:6.1f} s  placed {placed}/"
                f"{self.scenario.objects.count}  missed {sum(p.outcome != 'placed' for p in self.picks)}")

    def _on_step(self, world) -> None:
        if self.video is not None and world.steps % self.scenario.video.every_steps == 0:
            start = time.perf_counter()
            self.video.capture(world, self.phase, self.overlay, self._caption(world))
            self.video_wall_s += time.perf_counter() - start

    def _snapshot(self, world, final: bool = False) -> dict:
        wall = time.perf_counter() - self.wall_start
        sim_s = (world.steps - self.start_step) * world.config.time_step_s
        totals = episode_totals(self.picks, self.scenario.objects.count, sim_s, wall)
        s = self.scenario.success
        met = (totals["placed_correct_rate"] >= s.min_placed_correct_rate
               and not (totals["mean_cycle_s_sim"] > s.max_mean_cycle_s_sim)
               and totals["missed"] <= s.max_missed)
        return {
            "scenario": self.scenario.name, "seed": self.seed, "detector": self.detector_kind, "finished": final,
            **totals,
            "success": {"met": bool(met), "min_placed_correct_rate": s.min_placed_correct_rate,
                        "max_mean_cycle_s_sim": s.max_mean_cycle_s_sim, "max_missed": s.max_missed},
            "calibration": self.calibration_report,
            "render_fps": world.camera.fps,
            "video_frames": self.video.frames if self.video is not None else 0,
            "video_wall_s": self.video_wall_s,
            "renderer": world.renderer,
            "picks": [pick_dict(p) for p in self.picks],
            "outputs": self.paths,
        }

    def _write(self, world, final: bool = False) -> dict:
        data = self._snapshot(world, final)
        write_json(Path(self.paths["metrics"]), data)
        return data

    # -- run --
    def run(self) -> dict:
        s = self.scenario
        self.wall_start = time.perf_counter()
        self.video_wall_s = 0.0
        cell = cell_config(s)
        rng = np.random.default_rng(self.seed)
        self.T_base_cam, self.calibration_report = calibrate(s, cell, self.seed, self.calibration_file)
        schedule = SpawnSchedule(count=s.objects.count, spacing_m=s.objects.spacing_m, classes=s.objects.classes,
                                 lateral_jitter_m=s.objects.lateral_jitter_m)
        events = plan_spawns(schedule, cell.classes, s.belt.speed_mps, cell.time_step_s, rng)
        with BeltCell(cell, rng, events, s.objects.spacing_m, s.belt.stop_at_pick_zone, self._on_step) as world:
            self.world = world
            self.start_step = world.steps
            if self.detector is None:
                self.detector = make_detector(self.detector_kind, world)
            if self.video_on:
                from pipelines.video import EpisodeVideo

                v = s.video
                self.video = EpisodeVideo(Path(self.paths["video"]), v.width_px, v.height_px,
                                          1.0 / (v.every_steps * cell.time_step_s), cell.classes)
            try:
                data = self._loop(world)
            finally:
                if self.video is not None:
                    self.video.close()
        from pipelines.episode_report import write_summary_png

        write_summary_png(Path(self.paths["summary_png"]), data)
        return data

    def _loop(self, world: BeltCell) -> dict:
        s = self.scenario
        limit = world.steps + int(round(s.time_limit_s / world.config.time_step_s))
        self.phase = "belt running"
        world.start_belt()
        while world.steps < limit:
            self._record_passed(world)
            if world.fed_all and not world.on_belt():
                break
            if not world.belt_running or (not s.belt.stop_at_pick_zone and self._in_zone(world)):
                self._cycle(world)
                if not world.belt_running:
                    world.start_belt()
                self.phase = "belt running"
            else:
                world.step(BELT_CHUNK_STEPS)
        self._record_passed(world)
        world.step(RELEASE_SETTLE_STEPS)
        for body in world.on_belt():  # still on the belt at the time limit
            self.picks.append(self._record(world, body, outcome="missed", reason="time limit"))
        self._final_bins(world)
        return self._write(world, final=True)

    def _in_zone(self, world: BeltCell) -> bool:
        return any(world.along(b)[0] >= 0.0 for b in world.on_belt())

    def _record(self, world, body: int, **fields) -> PickRecord:
        obj = world.objects.get(body)
        cls = obj.class_name if obj is not None else next((o.class_name for o in world.spawned if o.body == body), "")
        return PickRecord(index=len(self.picks), body=body, true_class=cls, **fields)

    def _record_passed(self, world: BeltCell) -> None:
        recorded = {p.body for p in self.picks}
        for body in world.passed:
            if body not in recorded:
                self.picks.append(self._record(world, body, outcome="missed", reason="passed the pick zone"))
                recorded.add(body)
        world.passed.clear()

    def _final_bins(self, world: BeltCell) -> None:
        """Read the bins at the end: an object counts where it finally lies."""
        for p in self.picks:
            if p.outcome not in ("placed", "dropped") or p.body not in world.objects:
                continue
            position = world.object_pose(p.body)[:3, 3]
            inside = [name for name, b in world.bins.items() if b.contains(position)]
            p.placed_bin = inside[0] if inside else ""
            p.outcome = "placed" if inside else "dropped"
            p.correct = bool(inside) and inside[0] == p.true_class

    # -- one pick --
    def _perceive(self, world: BeltCell):
        from pipelines.perception import perceive

        self.phase = "perceive"
        frame = world.camera.render(world.steps)
        detections = self.detector.detect(frame)
        perceived = perceive(detections, frame.depth_m, frame.K, self.T_base_cam, far_m=world.camera.config.far_m)
        self.overlay = list(detections)
        zone = []
        for obj in perceived:
            rel = obj.grasp.T_base_tcp[:3, 3] - world.conveyor.pick_point
            along = float(rel @ world.conveyor.direction)
            across = float(rel @ world.conveyor.lateral)
            if -ZONE_BEHIND_M <= along <= MISS_ALONG_M and abs(across) <= world.conveyor.config.width_m / 2:
                zone.append((along, obj))
        zone.sort(key=lambda t: -t[0])  # most downstream first
        return [obj for _, obj in zone]

    def _true_body(self, world: BeltCell, obj) -> int | None:
        """The simulated object nearest (in the floor plan) to a perceived grasp point: evaluation only."""
        best, best_d = None, 0.1
        for body in sorted(world.objects):
            d = float(np.linalg.norm(world.object_pose(body)[:2, 3] - obj.grasp.T_base_tcp[:2, 3]))
            if d < best_d:
                best, best_d = body, d
        return best

    def _grasp_pose(self, world: BeltCell, obj) -> np.ndarray:
        """The perceived grasp with the finger tips kept above the belt and the wrist above the
        object's top."""
        T = obj.grasp.T_base_tcp.copy()
        floor_z = world.conveyor.pick_point[2] + FINGERTIP_BEYOND_TCP_M + self.scenario.grasp.fingertip_clearance_m
        T[2, 3] = max(T[2, 3], floor_z, obj.grasp.top_z_m - MAX_TCP_BELOW_TOP_M)
        return T

    def _pick_ready_q(self, world: BeltCell) -> np.ndarray:
        """The reference every grasp is solved near: home (beside the pick zone, TCP down)."""
        q_home = np.array(world.config.arm.home_q)
        self._T_ready = world.chain.forward(q_home)
        return q_home

    def _plan_grasp(self, world: BeltCell, T: np.ndarray, grasp, rec: PickRecord):
        """(T_grasp, T_above, q_above) for the best of the equivalent jaw directions: the
        perceived one and its half turn (a parallel jaw is symmetric), and, when the object's
        length also fits between the open jaws with JAW_MARGIN_M to spare, the two quarter turns
        (the jaws across the long side). Each is kept if the arm clears the belt and bins at the
        grasp; the one nearest home wins. (None, None, None) when none works.

        Each is reached by continuation: the home pose moved above the object (home's jaw yaw),
        then the jaw turned to its yaw in steps of at most YAW_STEP_RAD, every solve seeded from
        the last. No single axis turns the jaw about the vertical in this arm's top-down poses
        (axis 6 is horizontal there; axes 4-6 share the turn), and solving the turned pose from
        home in one go reached other branches: wrist flips whose carry flung the object out of
        the fingers. Along the home branch the jaw turns only about -80..+45 deg before axis 4
        meets its limit or the elbow changes branch: the quarter turns keep every box inside it."""
        top_z_m = grasp.top_z_m
        arm = world.arm
        q_ref = self._pick_ready_q(world)
        T_ready_above = self._T_ready.copy()
        T_ready_above[:3, 3] = [T[0, 3], T[1, 3], max(T[2, 3], top_z_m + FINGERTIP_BEYOND_TCP_M)
                                + self.scenario.grasp.approach_height_m]
        ready = arm.solver.solve(T_ready_above, q_ref)
        rec.ik_iterations += int(ready.iterations)
        if not ready.success:
            return None, None, None
        yaw_ready = float(np.arctan2(self._T_ready[1, 0], self._T_ready[0, 0]))
        turns = [0.0, np.pi]
        if grasp.length_m + JAW_MARGIN_M <= 2 * world.gripper.travel_m:
            turns += [np.pi / 2, -np.pi / 2]
        options, candidates = [], []
        for turn in turns:
            Tg = T.copy()
            Tg[:3, :3] = rot_z(turn) @ T[:3, :3]
            Ta = Tg.copy()  # the finger tips approach_height_m above the object's top
            Ta[2, 3] = T_ready_above[2, 3]
            dyaw = float(np.arctan2(Tg[1, 0], Tg[0, 0])) - yaw_ready
            dyaw = (dyaw + np.pi) % (2 * np.pi) - np.pi
            candidates.append((turn, Tg, Ta, dyaw))
        for continuation in (True, False):
            for turn, Tg, Ta, dyaw in candidates:
                self._grasp_option(world, q_ref, ready.q, T_ready_above, turn, Tg, Ta, dyaw, grasp, rec,
                                   options, continuation)
            if options:
                break
        if not options:
            return None, None, None
        _, Tg, Ta, ik, width = min(options, key=lambda o: o[0])
        rec.ik_position_error_m, rec.ik_angle_error_rad = float(ik.position_error_m), float(ik.angle_error_rad)
        rec.grasp_width_m = float(width)
        return Tg, Ta, ik.q

    def _grasp_option(self, world: BeltCell, q_ref, q_ready, T_ready_above, turn, Tg, Ta, dyaw, grasp, rec,
                      options, continuation: bool) -> None:
        """Solve one jaw direction (see _plan_grasp) and append it to ``options`` when it works.
        Without ``continuation`` (the fallback when no direction works along the home branch),
        the turned pose is solved straight from the home branch above the object; the carry then
        stays on whatever branch that reaches (it turns about axis 1, see _carry_goal)."""
        arm = world.arm
        q = np.asarray(q_ready, dtype=float)
        if continuation:
            for yaw in np.linspace(0.0, dyaw, 1 + max(1, int(np.ceil(abs(dyaw) / YAW_STEP_RAD))))[1:]:
                Tk = T_ready_above.copy()
                Tk[:3, :3] = rot_z(yaw) @ T_ready_above[:3, :3]
                ik_a = arm.solver.solve(Tk, q)
                rec.ik_iterations += int(ik_a.iterations)
                if not ik_a.success or np.max(np.abs(ik_a.q - q)) > 4 * YAW_STEP_RAD:
                    return
                q = ik_a.q
        ik_a = arm.solver.solve(Ta, q)  # the exact perceived orientation (a near-top-down pose)
        rec.ik_iterations += int(ik_a.iterations)
        if not ik_a.success:
            return
        ik_g = arm.solver.solve(Tg, ik_a.q)
        rec.ik_iterations += int(ik_g.iterations)
        if not ik_g.success or np.max(np.abs(ik_g.q - ik_a.q)) > 0.5:
            return
        if world.arm_clearance(ik_g.q) < MIN_ARM_CLEARANCE_M:
            return
        width = grasp.width_m if abs(np.sin(turn)) < 0.5 else grasp.length_m
        options.append((float(np.max(np.abs(ik_a.q - q_ref))), Tg, Ta, ik_a, width))

    def _cycle(self, world: BeltCell) -> None:
        g = self.scenario.grasp
        start_step, start_wall = world.steps, time.perf_counter()
        phases: dict[str, float] = {}

        def mark(name: str, since: int) -> int:
            phases[name] = phases.get(name, 0.0) + (world.steps - since) * world.config.time_step_s
            return world.steps

        trigger = world.barrier_body
        candidates = [(self._true_body(world, o), o) for o in self._perceive(world)]
        # What was given up on stays visible; the next object is the most downstream of the rest.
        candidates = [(b, o) for b, o in candidates if b not in world.claimed]
        body, obj = candidates[0] if candidates else (None, None)
        if body is None:
            stuck = trigger if trigger is not None else next(iter(world.on_belt()), None)
            if stuck is not None:
                world.claimed.add(stuck)
                self.picks.append(self._record(world, stuck, outcome="not_detected", reason="no detection in the zone",
                                               start_s_sim=world.time_s))
                self._write(world)
            self.overlay = []
            return
        world.claimed.add(body)
        rec = self._record(world, body, class_name=obj.class_name, score=obj.score, start_s_sim=world.time_s)
        held = None
        for attempt in range(1 + g.retries):
            rec.attempts = attempt + 1
            T = self._grasp_pose(world, obj)
            rec.grasp_width_m = float(obj.grasp.width_m)
            rec.grasp_error_m = float(np.linalg.norm(world.object_pose(body)[:2, 3] - T[:2, 3]))
            held, reason = self._grasp(world, T, obj.grasp, rec, mark)
            if held is not None:
                break
            rec.reason = reason
            self.phase = "retry" if attempt < g.retries else "give up"
            t = world.steps
            world.gripper.open()
            world.arm.move_joints(world.config.arm.home_q)
            mark("retry", t)
            if attempt < g.retries:
                fresh = [o for o in self._perceive(world) if self._true_body(world, o) == body] \
                    if body in world.objects else []
                if not fresh:
                    break
                obj = fresh[0]
        if held is None:
            rec.outcome = "unreachable" if rec.reason.startswith(("IK", "approach", "descend")) else "grasp_failed"
        else:
            rec.reason = "" if held == body else f"held body {held}, not the target {body}"
            world.start_belt()  # the zone is clear once the object is up
            self._place(world, rec, held, mark)
        self.overlay = []
        rec.cycle_s_sim = (world.steps - start_step) * world.config.time_step_s
        rec.cycle_s_wall = time.perf_counter() - start_wall
        rec.phases_s_sim = phases
        self.picks.append(rec)
        self._write(world)
        if self.progress is not None:
            self.progress(rec)

    def _grasp(self, world: BeltCell, T: np.ndarray, grasp, rec: PickRecord,
               mark) -> tuple[int | None, str]:
        """Approach above, descend, close, lift; (held body or None, reason)."""
        g = self.scenario.grasp
        top_z_m = grasp.top_z_m
        arm, gripper = world.arm, world.gripper
        self.phase = "approach"
        t = world.steps
        T, T_above, q_above = self._plan_grasp(world, T, grasp, rec)
        if T is None:
            return None, "IK: no collision-free solution for the grasp (any jaw direction)"
        rec.grasp_T_base_tcp = T.tolist()
        gripper.open()
        move = arm.move_joints(q_above, settle=False)
        t = mark("approach", t)
        if not move.ok:
            return None, f"approach: {move.reason}"
        self.phase = "descend"
        move = arm.move_linear(T, speed_mps=g.descend_speed_mps, settle=False)
        t = mark("descend", t)
        if not move.ok:
            return None, f"descend: {move.reason}"
        lag = float(np.linalg.norm(arm.tcp_pose()[:3, 3] - T[:3, 3]))
        if lag > MAX_TCP_LAG_M:
            return None, f"descend: the TCP is {1000 * lag:.1f} mm from the grasp pose (blocked)"
        self.phase = "close"
        gripper.close(g.force_n)
        t = mark("close", t)
        self.phase = "lift"
        T_lift = T.copy()
        T_lift[2, 3] = max(T[2, 3] + g.lift_height_m, top_z_m + FINGERTIP_BEYOND_TCP_M + g.approach_height_m)
        move = arm.move_linear(T_lift, speed_mps=g.descend_speed_mps, settle=False)
        mark("lift", t)
        held = gripper.held_body()
        if held is None:
            return None, "grasp check: nothing between the fingers after the lift"
        if not move.ok:
            return None, f"lift: {move.reason}"
        return held, ""

    def _place(self, world: BeltCell, rec: PickRecord, held: int, mark) -> None:
        arm, gripper = world.arm, world.gripper
        self.phase = f"carry to bin {rec.class_name}"
        t = world.steps
        target = world.bins.get(rec.class_name)
        if target is None:  # a detector class without a bin: the first bin collects it
            target = next(iter(world.bins.values()))
        q_drop, reason = self._carry_goal(world, target.drop_point)
        world.carrying = held
        try:
            move = arm.follow(self._carry_path(world, arm.target, q_drop), settle=False) if q_drop is not None else None
        finally:
            world.carrying = None
        t = mark("carry", t)
        self.phase = "release"
        gripper.open()
        t = mark("release", t)
        self.phase = "retreat"
        arm.move_joints(world.config.arm.home_q)
        mark("retreat", t)
        position = world.object_pose(held)[:3, 3] if held in world.objects else np.full(3, np.nan)
        inside = [name for name, b in world.bins.items() if b.contains(position)]
        rec.placed_bin = inside[0] if inside else ""
        rec.outcome = "placed" if inside else "dropped"
        rec.correct = bool(inside) and inside[0] == rec.true_class
        if move is None or not move.ok:
            rec.reason = f"carry: {reason if move is None else move.reason}"

    def _carry_path(self, world: BeltCell, q_start, q_goal, waypoints: int = 48):
        """Joint path to the bin that keeps the held object at its lifted height while it is over
        the belt: axis 1 turns evenly along the path, the other axes (which lower the TCP to the
        drop height) wait until the TCP has left the belt's footprint by CARRY_BELT_MARGIN_M, then
        blend in (smoothstep). A straight joint move lowered the object during the whole turn and
        swept it through the next objects coming down the belt. One quintic time scaling over the
        path, as fast as the axis limits allow (axis 1's turn sets it)."""
        from app.sim.trajectory import waypoint_path

        arm = world.arm
        q0, q1 = np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)
        for s in np.linspace(0.0, 1.0, 97):
            q = q0.copy()
            q[0] += s * (q1[0] - q0[0])
            if not world.conveyor.over(world.chain.forward(q)[:3, 3], CARRY_BELT_MARGIN_M):
                s_clear = float(s)
                break
        else:
            s_clear = 0.0  # the bin itself is over the belt: nothing to keep clear of
        S = np.linspace(0.0, 1.0, waypoints + 1)
        u = np.clip((S - s_clear) / max(1e-9, 1.0 - s_clear), 0.0, 1.0)
        blend = u * u * (3.0 - 2.0 * u)
        W = q0 + blend[:, None] * (q1 - q0)
        W[:, 0] = q0[0] + S * (q1[0] - q0[0])
        return waypoint_path(W, arm.velocity_limits, world.config.time_step_s, 0.0, arm.config.speed_fraction)

    def _carry_goal(self, world: BeltCell, drop_point) -> tuple[np.ndarray | None, str]:
        """Joints that put the TCP at ``drop_point`` (3,) [m], on the branch the arm is on: the
        current pose turned about axis 1 towards the bin (same orientation relative to the arm,
        so the wrist hardly moves), then moved over the bin at that height and down to the drop
        point in CARRY_IK_STEP_M steps, each solve seeded from the last; where the branch cannot go
        down all the way (the wrist meets a limit), it releases from the lowest point it reached
        over the bin. Solving the drop pose from the lifted joints alone (or from the turned joints
        in one go) reached other branches (wrist turns of up to 4.6 rad: objects flung out of the
        fingers, and 1.8-2.0 s carries)."""
        arm = world.arm
        q_now = arm.target.copy()
        frames, T_now = world.chain.joint_frames(q_now)
        axis_xy = frames[0][:2, 3]
        drop = np.asarray(drop_point, dtype=float)
        turn = (np.arctan2(drop[1] - axis_xy[1], drop[0] - axis_xy[0])
                - np.arctan2(T_now[1, 3] - axis_xy[1], T_now[0, 3] - axis_xy[0]))
        turn = float((turn + np.pi) % (2 * np.pi) - np.pi)
        T_goal = np.eye(4)
        T_goal[:3, :3] = rot_z(turn) @ T_now[:3, :3]
        T_goal[:3, 3] = drop
        seeds = []
        for k in (0.0, -2 * np.pi, 2 * np.pi):  # axis 1 may have to go the long way round its limits
            seed = q_now.copy()
            seed[0] += turn + k
            if world.chain.lower[0] <= seed[0] <= world.chain.upper[0]:
                seeds.append(seed)
        start = (T_goal[:3, :3] @ T_now[:3, :3].T) @ (T_now[:3, 3] - np.array([*axis_xy, 0.0]))
        start += np.array([*axis_xy, 0.0])  # the TCP turned with axis 1: what each seed reaches exactly
        above = np.array([drop[0], drop[1], max(start[2], drop[2])])
        def segment(a, b) -> list[np.ndarray]:  # points every CARRY_IK_STEP_M at most, a excluded, b included
            n = max(1, int(np.ceil(np.linalg.norm(b - a) / CARRY_IK_STEP_M)))
            return [a + k / n * (b - a) for k in range(1, n + 1)]

        points = segment(start, above)
        across = len(points)  # the first `across` points bring the TCP over the bin at the lifted height
        points += segment(above, drop)
        for seed in seeds:
            q, reached = seed, 0
            for point in points:
                T_k = T_goal.copy()
                T_k[:3, 3] = point
                result = arm.solver.solve(T_k, q)
                if not result.success or np.max(np.abs(result.q - q)) > 0.5:
                    break
                q, reached = result.q, reached + 1
            if reached >= across:  # over the bin (down to the drop point, or as low as this branch reaches)
                return q, ""
        return None, "IK: no solution over the bin on the arm's branch"


def run_episode(scenario: Scenario, seed: int = 0, out_dir="out/episodes", video: bool = True, detector=None,
                detector_kind: str | None = None, calibration_file: str | None = None, progress=None) -> dict:
    """Run one episode and write its outputs; returns the metrics dict (also in the JSON file)."""
    return Episode(scenario, seed, out_dir, video, detector, detector_kind, calibration_file, progress).run()
