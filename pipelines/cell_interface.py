"""What the cell's controller sees and commands: sensors, actuators and the cell's static model.

A real cell's controller has camera frames, its calibration file, the belt encoder, a light
barrier, the gripper's finger positions and forces and the arm's joint readings, plus what was
configured when the cell was built: the arm's kinematics, where the belt and the bins are. It
has no body ids and no true poses. :class:`CellInterface` is that boundary: the controller
(pipelines/pick_controller.py) gets an interface, never the world.

Sensors: :meth:`detect` (one RGB-D frame through the detector, with K and the encoder reading
at the frame's time), :attr:`encoder` (belt travel [m] and speed [m/s], with the scenario's
noise), :meth:`barrier_blocked`, :meth:`finger_opening_m` / :meth:`finger_forces_n`, the arm's
measured joints, :meth:`bin_ready` (a bin in place and accepting). Actuators: the arm's motion
commands, the gripper, the belt drive, :meth:`request_bin_change` (the line's bin handling).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BeltGeometry:
    """Where the belt is (configured, not measured): the pick line's point (3,) [m], the unit travel
    direction and the unit lateral (3,), width and length [m], the drive's set speed [m/s]."""

    pick_point: np.ndarray
    direction: np.ndarray
    lateral: np.ndarray
    width_m: float
    length_m: float
    pick_offset_m: float
    speed_mps: float

    def along(self, point) -> float:
        """Distance [m] of ``point`` (3,) downstream of the pick line."""
        return float((np.asarray(point, dtype=float) - self.pick_point) @ self.direction)

    def across(self, point) -> float:
        return float((np.asarray(point, dtype=float) - self.pick_point) @ self.lateral)

    def over(self, point, margin_m: float = 0.0) -> bool:
        """Whether ``point`` (3,) [m] lies above the belt's footprint grown by ``margin_m``."""
        return (abs(self.across(point)) <= self.width_m / 2 + margin_m
                and abs(self.along(point) + self.pick_offset_m) <= self.length_m / 2 + margin_m)


@dataclass(frozen=True)
class BinGeometry:
    """Where a bin is (configured): its name, the class it collects, floor-plan centre (2,) [m],
    floor and rim heights [m], inner size (x, y) [m] (axis-aligned), the point above it where the
    carry ends by default (3,) [m], and its wall thickness [m]."""

    name: str
    class_name: str
    centre_xy: np.ndarray
    floor_z: float
    rim_z: float
    inner_size: tuple[float, float]
    drop_point: np.ndarray
    wall_m: float

    def wall_in_the_way(self, xy, radius_m: float, bottom_z: float, clearance_m: float) -> bool:
        """Whether an object of horizontal ``radius_m`` at ``xy`` (2,) with its bottom at
        ``bottom_z`` [m] would touch this bin's walls: over them (not wholly inside the walls)
        and less than ``clearance_m`` above the rim."""
        if bottom_z >= self.rim_z + clearance_m:
            return False
        d = np.abs(np.asarray(xy, dtype=float) - self.centre_xy)
        inner = np.asarray(self.inner_size) / 2
        outside = np.any(d > inner + self.wall_m + radius_m)
        inside = np.all(d + radius_m <= inner)
        return bool(not outside and not inside)


@dataclass(frozen=True)
class Observation:
    """One camera frame through the detector: the detections, depth (H, W) [m], K (3, 3), the
    far plane [m], the simulated time [s] and the encoder's travel reading [m] at the frame."""

    detections: list
    depth_m: np.ndarray
    K: np.ndarray
    far_m: float
    time_s: float
    travel_m: float


class Encoder:
    """The belt encoder: travel [m] since the start and speed [m/s], each read with Gaussian noise
    of ``noise_m`` (travel) and ``noise_m / window_s`` (speed, a difference over ``window_s``).
    The noise is a function of the physics step (drawn from ``default_rng([*seed, step])``): every
    read within one step gives the same reading, and how often a controller reads leaves the
    readings of later steps as they were."""

    def __init__(self, line, noise_m: float, seed=(0,), window_s: float = 0.1):
        self._line = line
        self.noise_m = float(noise_m)
        self.window_s = float(window_s)
        self._seed = [int(s) for s in np.atleast_1d(seed)]
        self._step, self._noise = None, (0.0, 0.0)

    def read(self) -> tuple[float, float]:
        travel, speed = self._line.belt_travel_m, self._line.belt_speed_mps
        if self.noise_m > 0:
            step = self._line.steps
            if step != self._step:
                rng = np.random.default_rng([*self._seed, step])
                self._step = step
                self._noise = (float(rng.normal(0.0, self.noise_m)),
                               float(rng.normal(0.0, self.noise_m / self.window_s)))
            travel += self._noise[0]
            speed += self._noise[1]
        return travel, speed


class CellInterface:
    """The controller's whole world; see the module docstring. Built by the task
    (pipelines/belt_line.py) around its world, with the detector and the calibrated extrinsics."""

    def __init__(self, line, detector, T_base_cam: np.ndarray, encoder: Encoder):
        self._line = line
        self._detector = detector
        self.T_base_cam = np.asarray(T_base_cam, dtype=float)
        self.T_cam_base = np.linalg.inv(self.T_base_cam)
        self.encoder = encoder
        world = line
        self.arm = world.arm  # the motion commands; its joint readings are the joint sensors
        self.chain = world.chain
        self.home_q = np.array(world.config.arm.home_q)
        self.time_step_s = world.config.time_step_s
        self.gripper_travel_m = world.gripper.travel_m
        c = world.conveyor
        self.belt = BeltGeometry(c.pick_point.copy(), c.direction.copy(), c.lateral.copy(), c.config.width_m,
                                 c.config.length_m, c.config.pick_offset_m, c.config.speed_mps)
        self.bins = {name: BinGeometry(name, b.class_name, np.array(b.centre_xy_m), b.floor_height_m, b.rim_height_m,
                                       tuple(b.inner_size_m), b.drop_point, b.wall_m) for name, b in world.bins.items()}
        self.belt_top_z = float(c.pick_point[2])
        self.far_m = world.camera.config.far_m

    # -- clock ----------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        return self._line.time_s

    def wait(self, steps: int) -> None:
        """Let ``steps`` physics steps pass, the arm holding its target."""
        self._line.step(steps)

    # -- sensors --------------------------------------------------------------------------
    def detect(self, min_score: float | None = None) -> Observation:
        """A camera frame now, through the detector (masks, classes, scores); ``min_score``: the
        score threshold for this frame, in place of the detector's own."""
        line = self._line
        travel, _ = self.encoder.read()
        frame = line.camera.render(line.steps)
        detections = self._detector.detect(frame, min_score=min_score)
        return Observation(list(detections), frame.depth_m, frame.K, self.far_m, line.time_s, travel)

    def barrier_blocked(self) -> bool:
        return self._line.barrier_blocked

    def bin_ready(self, name: str) -> bool:
        """Whether bin ``name`` is in place and accepting (False while it is being changed)."""
        return self._line.bin_ready[name]

    def finger_opening_m(self) -> float:
        """Each finger's travel from the centre line [m]."""
        return self._line.gripper.opening()

    # -- actuators ------------------------------------------------------------------------
    def gripper_open(self, opening_m: float | None = None, clear_m: float | None = None) -> float:
        """Open to ``opening_m`` [m] per finger (default fully); returns the opening when the
        fingers stopped, or with ``clear_m`` as soon as each has moved that far out (they go on
        opening while the arm moves)."""
        self._line.on_release()
        return self._line.gripper.open(opening_m, clear_m=clear_m).opening_m

    def gripper_preset(self, opening_m: float) -> None:
        """Send the fingers to ``opening_m`` [m] and return at once (an open gripper, not a release)."""
        self._line.gripper.command_opening(opening_m)

    def gripper_close(self, force_n: float) -> float:
        """Close with ``force_n`` per finger until the fingers stop; returns the opening [m]."""
        opening = self._line.gripper.close(force_n).opening_m
        self._line.on_close()
        return opening

    def belt_start(self, mute_m: float = 0.0) -> None:
        """Run the belt; the light barrier's stop is muted for the next ``mute_m`` of travel."""
        self._line.start_belt(mute_m)

    def request_bin_change(self, name: str) -> None:
        """Ask the line to change bin ``name`` (counted full): it stops accepting until an empty
        one is in place, ``bins.changeover_s`` later."""
        self._line.request_bin_change(name)

    def belt_stop(self) -> None:
        self._line.stop_belt()

    @property
    def belt_running(self) -> bool:
        return self._line.belt_speed_mps > 0

    def servo(self, path) -> None:
        """Play a sampled joint path step by step from the next physics step on, whatever else
        steps the world meanwhile (the gripper closing): the arm keeps following the belt."""
        self._line.servo_path(path)

    def servo_done(self) -> bool:
        return self._line.servo_remaining == 0

    # -- the cell's static model ----------------------------------------------------------
    def arm_clearance(self, q) -> float:
        """Smallest distance [m] from the arm at ``q`` to the static scenery (belt, bins, floor)."""
        return self._line.arm_clearance(q)

    def path_collides(self, configurations, margin_m: float) -> bool:
        """Whether any of the arm's configurations (N, 6) comes within ``margin_m`` [m] of the
        static scenery (belt, bins, floor)."""
        return self._line.first_collision(configurations, margin_m) >= 0
