"""The tables of a scenario file ([robot], [camera], [belt], [objects] with its
[[objects.models]], [bins], [calibration], [grasp], [video], [faults], [success]) as frozen
dataclasses, each checking its own keys on construction; pipelines/scenario.py assembles them
into a :class:`~pipelines.scenario.Scenario` and documents the format.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field

from app.calibration import METHODS
from app.sim.config import (
    MAX_BELT_SPEED_MPS,
    BeltConfig,
    BinLayout,
    CameraConfig,
)
from app.sim.object_models import PYBULLET_DATA_PREFIX, ObjectModel, measure_model
from app.sim.objects import OBJECT_CLASSES, check_group_size, widest_group_m
from pipelines.toml_schema import check_in, check_range, fail

DETECTORS = ("oracle", "maskrcnn")
DETECTOR_SCORINGS = ("class", "objectness")  # detectors.model.SCORINGS, named here without importing torch
BELT_MODES = ("tracking", "stop-and-go")
FEEDS = ("travel", "supply")  # belt.feed: pipelines/belt_line.py
TIME_LIMIT_TAIL_S = 30.0  # after the last object is fed, time for it to be picked
MAX_TIME_LIMIT_S = 36000.0  # ten simulated hours
MAX_OBJECTS = 20000  # objects in one episode (an hour at the default feed is about 1,260)
CALIBRATION_MODES = ("sim", "file")
MAX_VIDEO_FPS = 60.0  # frames per simulated second (the physics runs at 240 steps per second)
MAX_MODELS = 50  # [[objects.models]] tables in one scenario
MODEL_SCALE_RANGE = (1e-4, 1e3)
MODEL_MASS_RANGE_KG = (0.001, 5.0)  # the grip holds about 16 kg at 100 N and friction 0.8; arm loads stay small
MODEL_FRICTION_RANGE = (0.05, 2.0)
CLASS_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,39}")  # names bins and output columns


@dataclass(frozen=True)
class RobotSpec:
    """model: "irb4600" (the paper's arm) or "kuka_iiwa" (pybullet_data's 7-DOF LBR iiwa on a
    pedestal, with the same gripper); speed_fraction: share of each axis' speed limit joint moves
    use, (0, 1]."""

    model: str = "irb4600"
    speed_fraction: float = 1.0

    def check(self, p: str) -> None:
        """Ranges: RobotConfig and ArmConfig (app.sim.config), when the cell is built."""


@dataclass(frozen=True)
class CameraSpec:
    """The cell camera: eye and target [m] in the robot base frame, optics, noise, renderer."""

    # Defaults are the cell's own (app.sim.config.CameraConfig), kept in one place.
    eye_m: tuple[float, float, float] = CameraConfig.eye_m
    target_m: tuple[float, float, float] = CameraConfig.target_m
    fovy_deg: float = CameraConfig.fovy_deg
    width_px: int = CameraConfig.width_px
    height_px: int = CameraConfig.height_px
    depth_noise_m_at_1m: float = CameraConfig.depth_noise_m_at_1m
    rgb_noise_std: float = CameraConfig.rgb_noise_std
    renderer: str = CameraConfig.renderer

    def check(self, p: str) -> None:
        """Ranges: CameraConfig (app.sim.config), when the cell is built."""


@dataclass(frozen=True)
class BeltSpec:
    """speed_mps: belt speed; mode: "tracking" (the belt never stops, the arm picks from it moving)
    or "stop-and-go" (a light barrier at the pick zone stops the belt, restarted once the object
    is lifted); encoder_noise_m: sigma of the belt encoder's travel reading [m];
    pick_offset_m: the pick zone's distance downstream of the belt centre [m]; centre_xy_m: the
    belt's centre on the floor plan, base frame [m] (it runs along +y); top_height_m: its
    carrying surface above the floor [m]; feed: "travel" (a feed slot every objects.spacing_m of
    belt travel: a stopped belt holds the feed back) or "supply" (slots come due in time, as an
    upstream line delivers them, and queue while the belt stands: pipelines/belt_line.py)."""

    speed_mps: float = 0.2
    mode: str = "tracking"
    feed: str = "travel"
    encoder_noise_m: float = 0.0005
    pick_offset_m: float = 0.0
    centre_xy_m: tuple[float, float] = BeltConfig.centre_xy_m
    top_height_m: float = BeltConfig.top_height_m

    def check(self, p: str) -> None:
        """Ranges: BeltConfig (app.sim.config), when the cell is built; a line's belt must run."""
        if not self.speed_mps > 0:
            fail(f"{p}.speed_mps", self.speed_mps, f"a number in (0, {MAX_BELT_SPEED_MPS}] (a running belt)")
        check_in(f"{p}.mode", self.mode, BELT_MODES)
        check_in(f"{p}.feed", self.feed, FEEDS)
        check_range(f"{p}.encoder_noise_m", self.encoder_noise_m, 0.0, 0.01)


def _as_range(value) -> tuple[float, float]:
    return (float(value), float(value)) if isinstance(value, int | float) else tuple(value)


@dataclass(frozen=True)
class ModelSpec:
    """One object file (see the module docstring): ``path`` as written (a relative one was made
    relative to the scenario file on load), its ``class`` (TOML key; ``class_name`` here), scale
    and mass_kg (a number or [low, high]), friction. Checked, then measured once, on load
    (app.sim.object_models.measure_model)."""

    path: str = ""
    class_name: str = field(default="", metadata={"toml": "class"})
    scale: float | tuple[float, float] = 1.0
    mass_kg: float | tuple[float, float] = 0.2
    friction: float = 0.8

    def check(self, p: str) -> None:
        if not self.path:
            fail(f"{p}.path", self.path, "the object's file: an OBJ, STL or URDF path (relative to the scenario "
                 f"file, or {PYBULLET_DATA_PREFIX}REL)")
        if not CLASS_NAME.fullmatch(self.class_name):
            fail(f"{p}.class", self.class_name, "a class name: 1 to 40 letters, digits, '_', '-' or '.', "
                 "e.g. \"other\" or \"bracket\"")
        for key, value, (lo, hi) in (("scale", self.scale, MODEL_SCALE_RANGE),
                                     ("mass_kg", self.mass_kg, MODEL_MASS_RANGE_KG)):
            low, high = _as_range(value)
            shown = list(value) if isinstance(value, tuple) else value
            for v in (low, high):
                if not (lo <= v <= hi):
                    fail(f"{p}.{key}", shown, f"a number in [{lo:g}, {hi:g}], or [low, high] within it")
            if low > high:
                fail(f"{p}.{key}", shown, "[low, high] with low <= high")
        check_range(f"{p}.friction", self.friction, *MODEL_FRICTION_RANGE)
        self.__dict__["measured"] = measure_model(self.path, self.class_name, _as_range(self.scale),
                                                  _as_range(self.mass_kg), self.friction, p)

    @property
    def measured(self) -> ObjectModel:
        """The file as measured (ObjectModel; named after the file's stem)."""
        if "measured" not in self.__dict__:
            self.check("objects.models[?]")
        return self.__dict__["measured"]


@dataclass(frozen=True)
class ObjectsSpec:
    """count objects of ``classes`` (drawn uniformly, seeded), ``spacing_m`` apart along the belt
    (measured by belt travel: a stopped belt feeds nothing), ``lateral_jitter_m`` across it;
    ``group_size`` (low, high) of them per feed slot, side by side (the module docstring).
    models: objects from files, whose classes ``classes`` may name."""

    count: int = 6
    classes: tuple[str, ...] = ("box", "cylinder")
    spacing_m: float = 0.4
    lateral_jitter_m: float = 0.08
    group_size: tuple[int, int] = (1, 1)
    models: tuple[ModelSpec, ...] = ()

    def check(self, p: str) -> None:
        check_range(f"{p}.count", self.count, 1, MAX_OBJECTS)
        known = self.known_classes
        if not self.classes:
            fail(f"{p}.classes", list(self.classes), f"at least one of {', '.join(known)}")
        for name in self.classes:
            check_in(f"{p}.classes", name, known)
        check_range(f"{p}.spacing_m", self.spacing_m, 0.05, 5.0)
        check_range(f"{p}.lateral_jitter_m", self.lateral_jitter_m, 0.0, 0.15)
        if len(self.models) > MAX_MODELS:
            fail(f"{p}.models", f"{len(self.models)} tables", f"at most {MAX_MODELS} [[objects.models]] tables")
        check_group_size(f"{p}.group_size", self.group_size)
        high = self.group_size[1]
        if high > 1:
            width = widest_group_m(self.classes, high, self.object_models())
            if width > BeltConfig.width_m:
                fail(f"{p}.group_size", list(self.group_size),
                     f"groups that fit across the {BeltConfig.width_m:g} m belt: {high} objects of the widest of "
                     f"{', '.join(self.classes)} with their gaps take up to {width:.3g} m; use a smaller high")

    @property
    def mean_group_size(self) -> float:
        return (self.group_size[0] + self.group_size[1]) / 2

    @property
    def known_classes(self) -> tuple[str, ...]:
        """The built-in classes, then the models' classes, each once."""
        return tuple(dict.fromkeys([*OBJECT_CLASSES, *(m.class_name for m in self.models)]))

    def object_models(self) -> tuple[ObjectModel, ...]:
        """The models as the cell takes them: named after their files' stems, "-2", "-3", ...
        added where two stems are the same."""
        out, seen = [], {}
        for spec in self.models:
            model = spec.measured
            stem = model.name
            seen[stem] = seen.get(stem, 0) + 1
            name = stem if seen[stem] == 1 else f"{stem}-{seen[stem]}"
            out.append(dataclasses.replace(model, name=name))
        return tuple(out)


@dataclass(frozen=True)
class BinsSpec:
    """``per_class`` bins per class on an arc of ``radius_m`` around joint 1 at ``angles_deg``
    (the first bin of every class in ``classes`` order, then the second of every class),
    ``height_m`` tall [m]. Empty classes: the objects' classes, in their order. A bin the
    controller counts full is changed: an empty one stands in its place ``changeover_s`` [s] after
    the request. ``capacity``: the most objects the controller puts in one bin (0: as many as its
    fill pattern holds, pipelines/bin_fill.py)."""

    classes: tuple[str, ...] = ()
    angles_deg: tuple[float, ...] = (125.0, 235.0, 160.0, 200.0, 270.0, 90.0)
    radius_m: float = 1.45
    height_m: float = BinLayout.size_m[2]
    per_class: int = 1
    changeover_s: float = BinLayout.changeover_s
    capacity: int = 0

    def check(self, p: str) -> None:
        """The capacity here; class names (built-in or the models') in Scenario.check; ranges and
        distinct names: BinLayout and CellConfig (app.sim.config)."""
        check_range(f"{p}.capacity", self.capacity, 0, 10000)


@dataclass(frozen=True)
class CalibrationSpec:
    """mode "sim": calibrate in the cell first (the sphere tool, ``poses`` poses, depth noise
    sigma at 1 m [mm], estimator ``method``); "file": read ``file`` (docs/calibration.md)."""

    mode: str = "sim"
    poses: int = 4
    depth_noise_mm: float = 0.0
    method: str = "umeyama-ransac"
    file: str = ""

    def check(self, p: str) -> None:
        check_in(f"{p}.mode", self.mode, CALIBRATION_MODES)
        check_range(f"{p}.poses", self.poses, 4, 50)
        check_range(f"{p}.depth_noise_mm", self.depth_noise_mm, 0.0, 10.0)
        check_in(f"{p}.method", self.method, tuple(METHODS))
        if self.mode == "file" and not self.file:
            fail(f"{p}.file", self.file, "a calibration file path when mode = \"file\"")


@dataclass(frozen=True)
class GraspSpec:
    """approach_height_m: the pre-grasp pose above the grasp [m]; lift_height_m: lift above the
    belt before the carry; descend_speed_mps: linear descend and lift speed; force_n: grip force
    per finger (a grasp planned on the object's cloud grips with 1.5 times it, at most 200 N);
    retries: further attempts after a failed grasp; fingertip_clearance_m: the finger tips stay
    this far above the belt."""

    approach_height_m: float = 0.1
    lift_height_m: float = 0.25
    descend_speed_mps: float = 0.5
    force_n: float = 100.0
    retries: int = 1
    fingertip_clearance_m: float = 0.012

    def check(self, p: str) -> None:
        check_range(f"{p}.approach_height_m", self.approach_height_m, 0.03, 0.5)
        check_range(f"{p}.lift_height_m", self.lift_height_m, 0.05, 0.6)
        check_range(f"{p}.descend_speed_mps", self.descend_speed_mps, 0.05, 1.5)
        # force_n: GripperConfig's range, when the cell is built.
        check_range(f"{p}.retries", self.retries, 0, 5)
        check_range(f"{p}.fingertip_clearance_m", self.fingertip_clearance_m, 0.0, 0.05)


@dataclass(frozen=True)
class VideoSpec:
    """The episode video: ``fps`` frames per simulated second, played back at that rate (real
    time); each frame ``width_px`` x ``height_px`` (multiples of 16, H.264's macro blocks)."""

    fps: float = 30.0
    width_px: int = 1280
    height_px: int = 720

    def check(self, p: str) -> None:
        check_range(f"{p}.fps", self.fps, 1.0, MAX_VIDEO_FPS)
        for name, lo, hi in (("width_px", 640, 1920), ("height_px", 352, 1088)):
            v = getattr(self, name)
            if v % 16:
                fail(f"{p}.{name}", v, "a multiple of 16 (H.264 macro blocks)")
            check_range(f"{p}.{name}", v, lo, hi)


@dataclass(frozen=True)
class FaultsSpec:
    """spurious_detections_per_frame: mean number of false positives added to each camera frame
    (pipelines/faults.py); 0: none."""

    spurious_detections_per_frame: float = 0.0

    def check(self, p: str) -> None:
        check_range(f"{p}.spurious_detections_per_frame", self.spurious_detections_per_frame, 0.0, 5.0)


@dataclass(frozen=True)
class SuccessSpec:
    """The episode succeeds when the share placed in the right bin, the mean cycle time and the
    number of missed objects are within these."""

    min_placed_correct_rate: float = 1.0
    max_mean_cycle_s_sim: float = 8.0
    max_missed: int = 0

    def check(self, p: str) -> None:
        check_range(f"{p}.min_placed_correct_rate", self.min_placed_correct_rate, 0.0, 1.0)
        check_range(f"{p}.max_mean_cycle_s_sim", self.max_mean_cycle_s_sim, 0.0, 600.0, lo_open=True)
        check_range(f"{p}.max_missed", self.max_missed, 0, 1000)
