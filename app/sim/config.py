"""The cell's configuration: frozen dataclasses, validated once, with errors naming field and value.

Frames: the world frame is the robot base frame b (the URDF's base_link), z up, floor at z = 0.
Joint 1 of the IRB 4600 stands at about (-0.513, -0.041, 0); the arm faces +x at q = 0. The
KUKA LBR iiwa stands on a pedestal with joint 1 at the origin, also facing +x at q = 0.
Lengths in [m], angles in [deg] where the name says so, speeds in [m/s], times in [s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from app.kinematics.urdf_export import GRIPPER

if TYPE_CHECKING:
    from app.sim.object_models import ObjectModel

RENDERERS = ("auto", "egl", "tiny")
MAX_BELT_SPEED_MPS = 1.0
MAX_FINGER_FORCE_N = GRIPPER.finger_force  # the finger joints' effort limit in the gripper's URDF [N]
JOINT1_XY_M = (-0.5130, -0.0411)  # the IRB 4600's joint 1 axis in the base frame (bT0 of the DH table)
JAW_OPENING_M = 2 * GRIPPER.finger_travel  # the open jaws' gap [m]: each finger travels this from the centre
JAW_MARGIN_M = 0.01  # an object's narrowest side leaves at least this of the open gap [m] (aim, yaw)


def _offset(box, anchor) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """A base-frame box (low, high) as offsets from ``anchor``: adding the anchor back gives the
    box's corners exactly (the differences of these doubles are exact)."""
    return tuple(tuple(float(a - b) for a, b in zip(corner, anchor)) for corner in box)


@dataclass(frozen=True)
class RobotProfile:
    """What the cell needs to know about an arm before building it.

    dof: its joint count; home_q: the default start configuration (out of the camera's view of
    the pick zone, TCP pointing down); joint1_xy_m: joint 1's axis on the floor plan (the bins'
    arc is centred on it); calibration_region_m: (low, high) offsets [m] from the belt's pick
    point of the box the calibration sphere's centres are drawn in (pipelines/sphere_poses.py).
    """

    model: str
    dof: int
    home_q: tuple[float, ...]
    joint1_xy_m: tuple[float, float]
    calibration_region_m: tuple[tuple[float, float, float], tuple[float, float, float]]


ROBOT_PROFILES = {
    # TCP 0.7 m above the belt's near edge, pointing down, elbow up: beside the pick zone. The
    # calibration box was measured for the default cell (pick point (1.0, 0.0, 0.8)).
    "irb4600": RobotProfile("irb4600", 6, (-1.0077, 0.0428, -1.5394, -2.9577, 0.1764, 0.891), JOINT1_XY_M,
                            _offset(((0.65, -0.45, 0.95), (1.45, 0.45, 1.65)), (1.0, 0.0, 0.8))),
    # pybullet_data's kuka_iiwa/model.urdf on a 0.5 m pedestal with the IRB 4600's gripper (app/sim/robots.py).
    # Home: TCP at (0.35, 0, 1.15), pointing down, elbow up (axes 1, 3, 5, 7 at zero): 0.45 m above
    # the near edge of a belt 0.7 m high centred 0.6 m in front of the arm (scenarios/iiwa-7dof.toml);
    # the sphere box lies between the pick zone and a camera above the belt's far side.
    "kuka_iiwa": RobotProfile("kuka_iiwa", 7, (0.0, -0.0528, 0.0, -1.2484, 0.0, 1.946, 0.0), (0.0, 0.0),
                              ((-0.3, -0.35, 0.3), (0.4, 0.35, 0.85))),
}
ROBOT_MODELS = tuple(ROBOT_PROFILES)


def robot_profile(model: str) -> RobotProfile:
    if model not in ROBOT_PROFILES:
        raise ValueError(f"RobotConfig.model: got {model!r}; expected one of {', '.join(ROBOT_MODELS)}")
    return ROBOT_PROFILES[model]


def _check(cls: str, name: str, value, ok: bool, expected: str) -> None:
    if not ok:
        raise ValueError(f"{cls}.{name}: got {value!r}; expected {expected}")


def _positive(cls: str, name: str, value) -> None:
    _check(cls, name, value, isinstance(value, int | float) and math.isfinite(value) and value > 0,
           "a finite number > 0")


def _non_negative(cls: str, name: str, value) -> None:
    _check(cls, name, value, isinstance(value, int | float) and math.isfinite(value) and value >= 0,
           "a finite number >= 0")


def _range(cls: str, name: str, value, lo: float, hi: float, lo_open: bool = False) -> None:
    ok = (isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
          and (value > lo if lo_open else value >= lo) and value <= hi)
    _check(cls, name, value, ok, f"a number in {'(' if lo_open else '['}{lo}, {hi}]")


def _vector(cls: str, name: str, value, width: int) -> None:
    ok = (isinstance(value, tuple | list) and len(value) == width
          and all(isinstance(v, int | float) and math.isfinite(v) for v in value))
    _check(cls, name, value, ok, f"{width} finite numbers")


@dataclass(frozen=True)
class RobotConfig:
    """Which arm the cell builds: "irb4600" (the paper's arm, assets/urdf/irb4600.urdf) or
    "kuka_iiwa" (pybullet_data's 7-axis LBR iiwa carrying the same gripper)."""

    model: str = "irb4600"

    def __post_init__(self):
        robot_profile(self.model)

    @property
    def profile(self) -> RobotProfile:
        return robot_profile(self.model)


@dataclass(frozen=True)
class BeltConfig:
    """A conveyor: a static box whose top carries objects along +direction at ``speed_mps``.

    centre_xy_m: belt centre on the floor plan; yaw_deg: direction of travel (0 = +x, 90 = +y);
    top_height_m: height of the carrying surface; spawn_offset_m: how far from the upstream end
    new objects appear; pick_offset_m: the pick zone's distance downstream of the belt centre.
    """

    length_m: float = 4.0
    width_m: float = 0.5
    top_height_m: float = 0.8
    thickness_m: float = 0.06
    speed_mps: float = 0.2
    centre_xy_m: tuple[float, float] = (1.0, 0.0)
    yaw_deg: float = 90.0
    spawn_offset_m: float = 0.25
    pick_offset_m: float = 0.0

    def __post_init__(self):
        c = "BeltConfig"
        for name in ("length_m", "width_m", "thickness_m"):
            _positive(c, name, getattr(self, name))
        _range(c, "top_height_m", self.top_height_m, 0.2, 1.5)
        _range(c, "speed_mps", self.speed_mps, 0.0, MAX_BELT_SPEED_MPS)
        _vector(c, "centre_xy_m", self.centre_xy_m, 2)
        for v in self.centre_xy_m:
            _range(c, "centre_xy_m", v, -3.0, 3.0)
        _check(c, "spawn_offset_m", self.spawn_offset_m, 0 <= self.spawn_offset_m < self.length_m,
               f"0 <= value < length_m ({self.length_m})")
        _check(c, "pick_offset_m", self.pick_offset_m, abs(self.pick_offset_m) < self.length_m / 2,
               f"|value| < length_m / 2 ({self.length_m / 2})")
        _check(c, "top_height_m", self.top_height_m, self.top_height_m > self.thickness_m,
               f"> thickness_m ({self.thickness_m})")


@dataclass(frozen=True)
class CameraConfig:
    """An RGB-D camera looking from ``eye_m`` at ``target_m`` (the belt's pick zone by default).

    fovy_deg: vertical field of view; near_m / far_m: clipping planes (depth beyond far reads far).
    depth_noise_m_at_1m: sigma of additive Gaussian depth noise at 1 m; it grows as (z / 1 m)^2,
    the way stereo and structured-light sensors behave. rgb_noise_std: Gaussian noise on 0..255
    intensities. renderer: "auto" (EGL when the plugin loads, else TinyRenderer), "egl" or "tiny".
    """

    eye_m: tuple[float, float, float] = (1.9, 0.0, 2.1)
    target_m: tuple[float, float, float] = (1.0, 0.0, 0.8)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    # 28 deg frames the pick zone: objects 20-30 px at 320x240, a quarter of the pixels of 640x480 at 60 deg.
    fovy_deg: float = 28.0
    width_px: int = 320
    height_px: int = 240
    near_m: float = 0.3
    far_m: float = 6.0
    depth_noise_m_at_1m: float = 0.0
    rgb_noise_std: float = 0.0
    renderer: str = "auto"

    def __post_init__(self):
        c = "CameraConfig"
        for name in ("eye_m", "target_m", "up"):
            _vector(c, name, getattr(self, name), 3)
        _range(c, "fovy_deg", self.fovy_deg, 10.0, 120.0)
        for name in ("width_px", "height_px"):
            v = getattr(self, name)
            _check(c, name, v, isinstance(v, int) and 16 <= v <= 4096, "an integer in [16, 4096]")
        _positive(c, "near_m", self.near_m)
        _check(c, "far_m", self.far_m, isinstance(self.far_m, int | float) and self.far_m > self.near_m,
               f"a number > near_m ({self.near_m})")
        _range(c, "depth_noise_m_at_1m", self.depth_noise_m_at_1m, 0.0, 0.05)
        _range(c, "rgb_noise_std", self.rgb_noise_std, 0.0, 50.0)
        _check(c, "renderer", self.renderer, self.renderer in RENDERERS, f"one of {', '.join(RENDERERS)}")


@dataclass(frozen=True)
class BinLayout:
    """One open-top bin per object class on an arc around joint 1 (within the arm's reach).

    radius_m: bin centres' distance from joint 1's axis; angles_deg: one angle per bin (0 = +x),
    used in class order (with ``per_class`` > 1, the first bin of every class, then the second of
    every class, ...); size_m: outer x, y, height; wall_m: wall thickness; per_class: bins per
    class; changeover_s: how long a bin change takes, from the request to an empty bin in place [s].
    """

    radius_m: float = 1.45
    angles_deg: tuple[float, ...] = (125.0, 160.0, 200.0, 235.0, 270.0, 90.0)
    size_m: tuple[float, float, float] = (0.5, 0.5, 0.3)
    wall_m: float = 0.02
    per_class: int = 1
    changeover_s: float = 30.0

    def __post_init__(self):
        c = "BinLayout"
        _range(c, "radius_m", self.radius_m, 0.4, 2.2)
        _check(c, "angles_deg", self.angles_deg, len(self.angles_deg) >= 1, "at least one angle")
        for a in self.angles_deg:
            _range(c, "angles_deg", a, -360.0, 360.0)
        _vector(c, "size_m", self.size_m, 3)
        for v in self.size_m[:2]:
            _positive(c, "size_m", v)
        _range(c, "size_m", self.size_m[2], 0.05, 1.0)  # the height
        _positive(c, "wall_m", self.wall_m)
        _check(c, "per_class", self.per_class, isinstance(self.per_class, int) and 1 <= self.per_class <= 3,
               "an integer in 1..3")
        _range(c, "changeover_s", self.changeover_s, 0.0, 3600.0)


def bin_centre_xy(layout: BinLayout, index: int, joint1_xy_m) -> tuple[float, float]:
    """Bin ``index``'s centre on the floor plan [m]: on the layout's arc around joint 1."""
    angle = math.radians(layout.angles_deg[index])
    return (joint1_xy_m[0] + layout.radius_m * math.cos(angle), joint1_xy_m[1] + layout.radius_m * math.sin(angle))


def _rectangles_overlap(c1, half1, yaw1: float, c2, half2, yaw2: float) -> bool:
    """Whether two floor-plan rectangles (centre, half sizes along their own axes, yaw [rad])
    overlap (the separating-axis test)."""
    def corners(c, h, yaw):
        u = np.array([math.cos(yaw), math.sin(yaw)])
        v = np.array([-u[1], u[0]])
        return np.array([np.asarray(c) + sx * h[0] * u + sy * h[1] * v for sx in (-1, 1) for sy in (-1, 1)])

    a, b = corners(c1, half1, yaw1), corners(c2, half2, yaw2)
    for yaw in (yaw1, yaw2):
        for axis in (np.array([math.cos(yaw), math.sin(yaw)]), np.array([-math.sin(yaw), math.cos(yaw)])):
            pa, pb = a @ axis, b @ axis
            if pa.max() <= pb.min() or pb.max() <= pa.min():
                return False
    return True


@dataclass(frozen=True)
class SphereToolConfig:
    """The calibration sphere (the paper's Figure 3) carried rigidly on the flange.

    It sits ``offset_m`` along the flange's z axis (the approach axis), beyond the finger tips,
    and has no collision shape: it is a target for the camera, not a payload.
    """

    radius_m: float = 0.05
    offset_m: float = 0.24
    rgb: tuple[float, float, float] = (0.1, 0.85, 0.2)
    mesh_level: int = 4

    def __post_init__(self):
        c = "SphereToolConfig"
        _positive(c, "radius_m", self.radius_m)
        _positive(c, "offset_m", self.offset_m)
        _vector(c, "rgb", self.rgb, 3)
        _check(c, "mesh_level", self.mesh_level, self.mesh_level in range(2, 6), "an integer in 2..5")


@dataclass(frozen=True)
class ArmConfig:
    """Position control of the arm's axes.

    speed_fraction: share of each axis' speed limit a joint move may use (1.0 = the datasheet);
    position_gain / velocity_gain: PyBullet's motor gains; settle_*: when a move counts as
    finished (joint error [rad] and speed [rad/s]) and how many steps it may wait for that.
    home_q: the configuration the arm starts in [rad], one angle per axis; None: the robot's
    own (RobotProfile.home_q). CellConfig checks the count against the chosen robot.
    acceleration_time_s / jerk_time_s: the time-optimal (Ruckig) moves' limits, as the time an
    axis takes from rest to its speed limit at its acceleration limit, and the time it takes to
    build that acceleration at its jerk limit. Datasheets of arms this size give no
    accelerations; 0.25 s and 0.08 s are what large industrial arms show (an axis at full speed
    within a quarter second).
    """

    speed_fraction: float = 1.0
    position_gain: float = 0.5
    velocity_gain: float = 1.0
    settle_tolerance_rad: float = 1e-5
    settle_speed_rad_s: float = 1e-4
    max_settle_steps: int = 480
    waypoint_spacing_m: float = 0.01
    waypoint_spacing_rad: float = math.radians(2.0)
    max_waypoint_jump_rad: float = 0.25
    home_q: tuple[float, ...] | None = None
    acceleration_time_s: float = 0.25
    jerk_time_s: float = 0.08

    def __post_init__(self):
        c = "ArmConfig"
        _range(c, "speed_fraction", self.speed_fraction, 0.0, 1.0, lo_open=True)
        for name in ("position_gain", "velocity_gain", "settle_tolerance_rad", "settle_speed_rad_s",
                     "waypoint_spacing_m", "waypoint_spacing_rad", "max_waypoint_jump_rad", "acceleration_time_s",
                     "jerk_time_s"):
            _positive(c, name, getattr(self, name))
        _check(c, "max_settle_steps", self.max_settle_steps,
               isinstance(self.max_settle_steps, int) and self.max_settle_steps >= 0, "an integer >= 0")
        if self.home_q is not None:
            ok = (isinstance(self.home_q, tuple | list) and len(self.home_q) > 0
                  and all(isinstance(v, int | float) and math.isfinite(v) for v in self.home_q))
            _check(c, "home_q", self.home_q, ok, "finite joint angles [rad], one per axis (or None: the robot's home)")


@dataclass(frozen=True)
class GripperConfig:
    """Parallel jaw: force_n squeezes each finger (at most MAX_FINGER_FORCE_N, the finger joints'
    effort limit in the URDF); speed in [m/s]."""

    force_n: float = 100.0
    speed_mps: float = 0.2
    max_steps: int = 240
    contact_force_min_n: float = 1.0

    def __post_init__(self):
        c = "GripperConfig"
        _range(c, "force_n", self.force_n, 0.0, MAX_FINGER_FORCE_N, lo_open=True)
        _positive(c, "speed_mps", self.speed_mps)
        _check(c, "max_steps", self.max_steps, isinstance(self.max_steps, int) and self.max_steps > 0,
               "an integer > 0")
        _non_negative(c, "contact_force_min_n", self.contact_force_min_n)


@dataclass(frozen=True)
class CellConfig:
    """Everything the world builds. ``belt=None`` leaves the conveyor out; ``bins=None`` the bins;
    ``sphere_tool`` attaches the calibration sphere. classes: object class names, one bin each.
    robot: which arm; ``arm.home_q`` None becomes the robot's home (so ``arm.home_q`` is always set).
    models: objects from files (app.sim.object_models.ObjectModel, measured and validated when
    made), whose class names ``classes`` and the spawns may use; model_cache_dir: where the
    decompositions of concave meshes are kept (None: app.sim.object_models.model_cache_dir())."""

    time_step_s: float = 1.0 / 240.0
    solver_iterations: int = 150
    belt: BeltConfig | None = field(default_factory=BeltConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    bins: BinLayout | None = field(default_factory=BinLayout)
    classes: tuple[str, ...] = ("box", "cylinder", "sphere", "duck")
    arm: ArmConfig = field(default_factory=ArmConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    sphere_tool: SphereToolConfig | None = None
    robot: RobotConfig = field(default_factory=RobotConfig)
    models: tuple[ObjectModel, ...] = ()
    model_cache_dir: str | None = None

    def __post_init__(self):
        c = "CellConfig"
        object.__setattr__(self, "models", tuple(self.models))
        names = [getattr(m, "name", None) for m in self.models]
        _check(c, "models", names, all(isinstance(n, str) and n for n in names) and len(set(names)) == len(names),
               "object models with distinct, non-empty names")
        _check(c, "time_step_s", self.time_step_s,
               isinstance(self.time_step_s, float) and 1e-4 <= self.time_step_s <= 0.02, "a float in [1e-4, 0.02]")
        _check(c, "solver_iterations", self.solver_iterations,
               isinstance(self.solver_iterations, int) and self.solver_iterations >= 10, "an integer >= 10")
        _check(c, "classes", self.classes, len(set(self.classes)) == len(self.classes), "distinct class names")
        profile = self.robot.profile
        if self.arm.home_q is None:
            object.__setattr__(self, "arm", replace(self.arm, home_q=profile.home_q))
        _check(c, "arm.home_q", self.arm.home_q, len(self.arm.home_q) == profile.dof,
               f"{profile.dof} joint angles [rad], one per axis of {profile.model}")
        if self.bins is not None:
            n = len(self.bins.angles_deg) // self.bins.per_class
            _check(c, "classes", self.classes, len(self.classes) <= n,
                   f"at most {n} classes ({self.bins.per_class} bin angle(s) each in BinLayout.angles_deg)")
            self._check_bin_footprints(profile.joint1_xy_m)

    def _check_bin_footprints(self, joint1_xy_m) -> None:
        """Every bin stands clear of the belt and of the other bins (floor plan)."""
        layout = self.bins
        half = (layout.size_m[0] / 2, layout.size_m[1] / 2)
        used = layout.angles_deg[:len(self.classes) * layout.per_class]
        centres = [bin_centre_xy(layout, i, joint1_xy_m) for i in range(len(used))]
        for i, (angle, centre) in enumerate(zip(used, centres)):
            if self.belt is not None:
                b = self.belt
                _check("BinLayout", "angles_deg", angle,
                       not _rectangles_overlap(centre, half, 0.0, b.centre_xy_m, (b.width_m / 2, b.length_m / 2),
                                               math.radians(b.yaw_deg - 90.0)),
                       f"angles whose bins stand clear of the belt (the bin at {angle:g} deg, centre "
                       f"({centre[0]:.2f}, {centre[1]:.2f}) m, overlaps it)")
            for other, other_centre in zip(used[:i], centres[:i]):
                _check("BinLayout", "angles_deg", angle,
                       not _rectangles_overlap(centre, half, 0.0, other_centre, half, 0.0),
                       f"angles whose bins stand apart (the bins at {other:g} and {angle:g} deg overlap)")
