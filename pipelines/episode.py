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
from app.sim.arm import top_down_pose
from app.sim.config import ArmConfig, BeltConfig, BinLayout, CameraConfig, CellConfig, GripperConfig
from app.sim.gripper import FINGERTIP_BEYOND_TCP_M
from app.sim.objects import SpawnSchedule, plan_spawns
from app.sim.world import World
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
MAX_TCP_LAG_M = 0.005  # TCP distance from the grasp pose after the descend (no settling waited for)


class UnsupportedRobot(ValueError):
    """The scenario names a robot the simulated cell cannot build yet."""


def cell_config(scenario: Scenario) -> CellConfig:
    """The cell a scenario describes (app.sim validates it once more)."""
    s = scenario
    if s.robot.model != "irb4600":
        raise UnsupportedRobot(
            f"robot.model: got {s.robot.model!r}; the simulated cell builds only 'irb4600' so far. A 7-DOF arm "
            "from pybullet_data needs app/sim support: World loads IRB4600_URDF unconditionally, and Arm "
            "(6 joints), ArmConfig.home_q (6 values), the production IK solver (a DH chain) and the gripper "
            "(the IRB 4600 URDF's fingers) assume that arm")
    camera = CameraConfig(eye_m=s.camera.eye_m, target_m=s.camera.target_m, fovy_deg=s.camera.fovy_deg,
                          width_px=s.camera.width_px, height_px=s.camera.height_px,
                          depth_noise_m_at_1m=s.camera.depth_noise_m_at_1m, rgb_noise_std=s.camera.rgb_noise_std,
                          renderer=s.camera.renderer)
    return CellConfig(
        belt=BeltConfig(speed_mps=s.belt.speed_mps, pick_offset_m=s.belt.pick_offset_m),
        camera=camera,
        bins=BinLayout(radius_m=s.bins.radius_m, angles_deg=s.bins.angles_deg),
        classes=s.bin_classes,
        arm=ArmConfig(speed_fraction=s.robot.speed_fraction),
        gripper=GripperConfig(force_n=s.grasp.force_n),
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
                                                                                    depth_noise_m_at_1m=0.0))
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
        across = float(rel @ self.conveyor.lateral)
        along = float(rel @ self.conveyor.direction)
        c = self.conveyor.config
        over = abs(across) <= c.width_m / 2 and abs(along + c.pick_offset_m) <= c.length_m / 2
        return along, float(rel[2]) if over else float("nan")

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

    def _plan_grasp(self, world: BeltCell, T: np.ndarray, top_z_m: float, rec: PickRecord):
        """(T_grasp, T_above, q_above) for the better of the two equivalent jaw directions (a
        parallel jaw is symmetric under a half turn): both solved by the production IK from the
        current joints, kept if the arm clears the belt and bins at the grasp, the nearer to the
        current joints first. (None, None, None) when neither works."""
        arm = world.arm
        q_ref = self._pick_ready_q(world)
        options = []
        for flip in (False, True):
            Tg = T.copy()
            if flip:
                Tg[:3, :2] = -Tg[:3, :2]
            Ta = Tg.copy()  # the finger tips approach_height_m above the object's top
            Ta[2, 3] = max(Tg[2, 3], top_z_m + FINGERTIP_BEYOND_TCP_M) + self.scenario.grasp.approach_height_m
            # Seeded from the pick-ready joints with axis 6 turned by the jaw yaw (either sense):
            # Newton then stays on that branch instead of wandering to a wrist flip.
            dyaw = float(np.arctan2(Tg[1, 0], Tg[0, 0]) - np.arctan2(self._T_ready[1, 0], self._T_ready[0, 0]))
            dyaw = (dyaw + np.pi) % (2 * np.pi) - np.pi
            for sense in (1.0, -1.0):
                seed = q_ref.copy()
                seed[5] += sense * dyaw
                ik_a = arm.solver.solve(Ta, seed)
                rec.ik_iterations += int(ik_a.iterations)
                if not ik_a.success:
                    continue
                ik_g = arm.solver.solve(Tg, ik_a.q)
                rec.ik_iterations += int(ik_g.iterations)
                if not ik_g.success or np.max(np.abs(ik_g.q - ik_a.q)) > 0.5:
                    continue
                if world.arm_clearance(ik_g.q) < MIN_ARM_CLEARANCE_M:
                    continue
                options.append((float(np.max(np.abs(ik_a.q - q_ref))), Tg, Ta, ik_a))
        if not options:
            return None, None, None
        _, Tg, Ta, ik = min(options, key=lambda o: o[0])
        rec.ik_position_error_m, rec.ik_angle_error_rad = float(ik.position_error_m), float(ik.angle_error_rad)
        return Tg, Ta, ik.q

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
            held, reason = self._grasp(world, T, obj.grasp.top_z_m, rec, mark)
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

    def _grasp(self, world: BeltCell, T: np.ndarray, top_z_m: float, rec: PickRecord,
               mark) -> tuple[int | None, str]:
        """Approach above, descend, close, lift; (held body or None, reason)."""
        g = self.scenario.grasp
        arm, gripper = world.arm, world.gripper
        self.phase = "approach"
        t = world.steps
        T, T_above, q_above = self._plan_grasp(world, T, top_z_m, rec)
        if T is None:
            return None, "IK: no collision-free solution for the grasp (either jaw direction)"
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
        move = arm.move_to_pose(top_down_pose(target.drop_point), settle=False)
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
        if not move.ok:
            rec.reason = f"carry: {move.reason}"


def run_episode(scenario: Scenario, seed: int = 0, out_dir="out/episodes", video: bool = True, detector=None,
                detector_kind: str | None = None, calibration_file: str | None = None, progress=None) -> dict:
    """Run one episode and write its outputs; returns the metrics dict (also in the JSON file)."""
    return Episode(scenario, seed, out_dir, video, detector, detector_kind, calibration_file, progress).run()
