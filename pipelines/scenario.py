"""Scenario files: what one episode runs, as frozen dataclasses validated once, on load.

A scenario is a TOML file (scenarios/NAME.toml, or any path) with the tables below; every key is
optional and defaults to the default cell. Unknown keys, wrong types and out-of-range values
raise ValueError naming the key (``belt.speed_mps``), the value and the valid choices.

    name, description, detector ("oracle" | "maskrcnn"), detector_scoring ("class" | "objectness"),
                   time_limit_s (simulated), duration_s
    [robot]        model, speed_fraction
    [camera]       eye_m, target_m, fovy_deg, width_px, height_px, depth_noise_m_at_1m, rgb_noise_std, renderer
    [belt]         speed_mps, mode ("tracking" | "stop-and-go"), encoder_noise_m, pick_offset_m, centre_xy_m,
                   top_height_m
    [objects]      count, classes, spacing_m, lateral_jitter_m, group_size
    [[objects.models]]  one table per object file: path, class, scale, mass_kg, friction (below)
    [bins]         classes (in angle order), angles_deg, radius_m, height_m, per_class, changeover_s, capacity
    [calibration]  mode ("sim" | "file"), poses, depth_noise_mm, method, file
    [grasp]        approach_height_m, lift_height_m, descend_speed_mps, force_n, retries, fingertip_clearance_m
    [video]        fps, width_px, height_px
    [faults]       spurious_detections_per_frame
    [success]      min_placed_correct_rate, max_mean_cycle_s_sim, max_missed

Objects from files: each ``[[objects.models]]`` table adds one model to the class it names.

    path      an OBJ or STL mesh or a one-link URDF; relative to the scenario file, or
              "pybullet_data:REL" inside the installed pybullet_data folder (required)
    class     the class it is sorted as: a new name, or a built-in one it then replaces (required)
    scale     uniform scale, a number or [low, high] drawn per object (default 1; mesh units: m)
    mass_kg   [kg], a number or [low, high] drawn per object (default 0.2)
    friction  lateral friction coefficient (default 0.8)

``objects.classes`` and ``bins.classes`` may then name the class; a class with several models
draws one uniformly per object (seeded). Refused on load, each with one line naming the key: a
missing file, an unreadable or empty mesh, one that encloses no volume, and an object whose
narrowest horizontal side at its largest scale does not fit the open jaws (app.sim.object_models).

Several objects at once: ``objects.group_size = [low, high]`` (integers, default [1, 1]) places
a group of that many objects (drawn per feed slot, seeded) in each slot, side by side across the
belt, 0.5 to 5 mm between neighbours' footprints (the drawn sizes' and models' extents turned by
their yaws), each up to 15 mm along the belt, the group within the belt's width
(app.sim.objects.plan_spawns); slots stay ``spacing_m`` apart and ``count`` counts objects.
Refused on load: a group of ``high`` objects of the widest class that cannot lie across the belt.

``detector_scoring``: how the learned detector scores what it finds (detectors.model): "class"
(one detection per class, by that class' probability) or "objectness" (one per object, by the
probability that it is an object at all: better at objects of classes it never saw).

See docs/episodes.md for each field's meaning and units.
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from app.paths import REPO_ROOT
from app.sim.config import (
    ArmConfig,
    BeltConfig,
    BinLayout,
    CameraConfig,
    CellConfig,
    GripperConfig,
    RobotConfig,
)
from app.sim.object_models import PYBULLET_DATA_PREFIX
from pipelines.scenario_tables import (  # noqa: F401 (re-exported: the tables belong to the scenario)
    BELT_MODES,
    CALIBRATION_MODES,
    CLASS_NAME,
    DETECTOR_SCORINGS,
    DETECTORS,
    MAX_MODELS,
    MAX_OBJECTS,
    MAX_TIME_LIMIT_S,
    MAX_VIDEO_FPS,
    MODEL_FRICTION_RANGE,
    MODEL_MASS_RANGE_KG,
    MODEL_SCALE_RANGE,
    TIME_LIMIT_TAIL_S,
    BeltSpec,
    BinsSpec,
    CalibrationSpec,
    CameraSpec,
    FaultsSpec,
    GraspSpec,
    ModelSpec,
    ObjectsSpec,
    RobotSpec,
    SuccessSpec,
    VideoSpec,
)
from pipelines.toml_schema import build, check_in, check_range, fail, to_plain

SCENARIO_DIR = REPO_ROOT / "scenarios"


@dataclass(frozen=True)
class Scenario:
    """One episode's setting. time_limit_s: simulated seconds after calibration."""

    name: str = "default"
    description: str = ""
    detector: str = "oracle"
    detector_scoring: str = "class"
    time_limit_s: float = 120.0
    duration_s: float = 0.0
    robot: RobotSpec = field(default_factory=RobotSpec)
    camera: CameraSpec = field(default_factory=CameraSpec)
    belt: BeltSpec = field(default_factory=BeltSpec)
    objects: ObjectsSpec = field(default_factory=ObjectsSpec)
    bins: BinsSpec = field(default_factory=BinsSpec)
    calibration: CalibrationSpec = field(default_factory=CalibrationSpec)
    grasp: GraspSpec = field(default_factory=GraspSpec)
    video: VideoSpec = field(default_factory=VideoSpec)
    faults: FaultsSpec = field(default_factory=FaultsSpec)
    success: SuccessSpec = field(default_factory=SuccessSpec)

    def check(self, p: str = "") -> None:
        check_in("detector", self.detector, DETECTORS)
        check_in("detector_scoring", self.detector_scoring, DETECTOR_SCORINGS)
        check_range("time_limit_s", self.time_limit_s, 1.0, MAX_TIME_LIMIT_S)
        if self.duration_s != 0.0:
            check_range("duration_s", self.duration_s, 1.0, MAX_TIME_LIMIT_S - TIME_LIMIT_TAIL_S)
        for name in self.bins.classes:
            check_in("bins.classes", name, self.objects.known_classes)
        classes = self.bin_classes
        missing = [c for c in self.objects.classes if c not in classes]
        if missing:
            fail("bins.classes", list(classes), f"a bin for every object class (missing {', '.join(missing)})")
        bins = len(classes) * self.bins.per_class
        if bins > len(self.bins.angles_deg):
            fail("bins.angles_deg", list(self.bins.angles_deg), f"at least {bins} angles (one per bin)")
        try:
            self.__dict__["cell"] = _cell_config(self)
        except ValueError as exc:  # the cell's own checks, reported under the scenario's key
            raise ValueError(_scenario_key(str(exc))) from None

    @property
    def cell(self) -> CellConfig:
        """The cell this scenario describes (app.sim.config validates every range once, on load);
        the arm starts at its robot's home (app.sim.config.ROBOT_PROFILES)."""
        if "cell" not in self.__dict__:
            self.check()
        return self.__dict__["cell"]

    @property
    def bin_classes(self) -> tuple[str, ...]:
        return self.bins.classes or tuple(dict.fromkeys(self.objects.classes))

    def with_objects(self, count: int) -> Scenario:
        """A copy feeding ``count`` objects, its time limit extended (never shortened) to what
        feeding them takes on a running belt, or picking them at the criterion's longest mean
        cycle (a stopping belt), whichever is longer, plus TIME_LIMIT_TAIL_S."""
        feed_s = (BeltConfig.length_m / 2 + count * self.objects.spacing_m) / self.belt.speed_mps
        picks_s = count * self.success.max_mean_cycle_s_sim
        limit = min(max(feed_s, picks_s) + TIME_LIMIT_TAIL_S, MAX_TIME_LIMIT_S)
        return self.replace(objects={"count": count}, time_limit_s=max(self.time_limit_s, limit))

    def with_duration(self, duration_s: float) -> Scenario:
        """A copy that feeds objects at the scenario's arrival rate (one slot every
        ``objects.spacing_m`` of belt travel) for ``duration_s`` simulated seconds, then allows
        TIME_LIMIT_TAIL_S for the last ones to be picked: ``objects.count`` is the number fed in that
        time (slots times the mean group size, for groups)."""
        if not (isinstance(duration_s, (int, float)) and 1.0 <= duration_s <= MAX_TIME_LIMIT_S - TIME_LIMIT_TAIL_S):
            fail("duration_s", duration_s,
                 f"a number of simulated seconds in [1, {MAX_TIME_LIMIT_S - TIME_LIMIT_TAIL_S:g}]")
        travel_m = duration_s * self.belt.speed_mps - BeltConfig.length_m / 2
        count = max(1, int(int(travel_m // self.objects.spacing_m) * self.objects.mean_group_size))
        if count > MAX_OBJECTS:
            fail("duration_s", duration_s, f"at most {MAX_OBJECTS} objects fed (this one feeds {count})")
        return self.replace(objects={"count": count}, duration_s=float(duration_s),
                            time_limit_s=float(duration_s) + TIME_LIMIT_TAIL_S)

    def replace(self, **sections) -> Scenario:
        """A copy with top-level fields or whole sections replaced (``objects={"count": 2}``
        merges into the section); validated again."""
        data = to_dict(self)
        for key, value in sections.items():
            if isinstance(value, dict):
                data[key] = {**data[key], **value}
            else:
                data[key] = value
        return from_dict(data, source=f"{self.name} (replaced {', '.join(sections)})")


def _cell_config(s: Scenario) -> CellConfig:
    return CellConfig(
        belt=BeltConfig(speed_mps=s.belt.speed_mps, pick_offset_m=s.belt.pick_offset_m, centre_xy_m=s.belt.centre_xy_m,
                        top_height_m=s.belt.top_height_m),
        camera=CameraConfig(**dataclasses.asdict(s.camera)),
        bins=BinLayout(radius_m=s.bins.radius_m, angles_deg=s.bins.angles_deg,
                       size_m=(*BinLayout.size_m[:2], s.bins.height_m), per_class=s.bins.per_class,
                       changeover_s=float(s.bins.changeover_s)),
        classes=s.bin_classes,
        arm=ArmConfig(speed_fraction=s.robot.speed_fraction),
        gripper=GripperConfig(force_n=s.grasp.force_n),
        robot=RobotConfig(model=s.robot.model),
        models=s.objects.object_models(),
    )


# The cell's config fields under the scenario keys that set them.
_CELL_KEYS = {
    "RobotConfig.model": "robot.model", "ArmConfig.speed_fraction": "robot.speed_fraction",
    **{f"CameraConfig.{f.name}": f"camera.{f.name}" for f in dataclasses.fields(CameraSpec)},
    **{f"BeltConfig.{f.name}": f"belt.{f.name}" for f in dataclasses.fields(BeltSpec)},
    "BinLayout.radius_m": "bins.radius_m", "BinLayout.angles_deg": "bins.angles_deg",
    "BinLayout.size_m": "bins.height_m", "BinLayout.per_class": "bins.per_class",
    "BinLayout.changeover_s": "bins.changeover_s", "CellConfig.classes": "bins.classes",
    "GripperConfig.force_n": "grasp.force_n",
}


def _scenario_key(message: str) -> str:
    field_name, _, rest = message.partition(":")
    return f"{_CELL_KEYS.get(field_name, field_name)}:{rest}"


def from_dict(data: dict, source: str = "<dict>") -> Scenario:
    """A validated Scenario from a parsed TOML table."""
    del source  # callers prefix errors with it
    return build(Scenario, data, "")


def to_dict(scenario) -> dict:
    """Plain data (lists for tuples), the inverse of :func:`from_dict`."""
    return to_plain(scenario)


def shipped_scenarios() -> list[str]:
    """Names of the scenario files in scenarios/, sorted."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def scenario_path(name_or_file: str | Path) -> Path:
    """scenarios/NAME.toml for a bare name, else the path itself; ValueError listing the names."""
    text = str(name_or_file)
    if text.endswith(".toml") or "/" in text or Path(text).is_file():
        path = Path(text)
        if not path.is_file():
            raise ValueError(f"scenario: file {text!r} not found")
        return path
    path = SCENARIO_DIR / f"{text}.toml"
    if not path.is_file():
        raise ValueError(f"scenario: unknown name {text!r}; valid names: {', '.join(shipped_scenarios())} "
                         "(or a path to a .toml file)")
    return path


def _models_relative_to(data: dict, folder: Path) -> None:
    """Make the relative ``path`` of every [[objects.models]] table relative to ``folder`` (the
    scenario file's); anything malformed is left for the schema to refuse."""
    objects = data.get("objects")
    models = objects.get("models") if isinstance(objects, dict) else None
    for table in models if isinstance(models, list) else []:
        text = table.get("path") if isinstance(table, dict) else None
        if isinstance(text, str) and text and not text.startswith(PYBULLET_DATA_PREFIX) \
                and not Path(text).expanduser().is_absolute():
            table["path"] = os.path.normpath(folder / text)


def load_scenario(name_or_file: str | Path = "default") -> Scenario:
    """Read and validate a scenario by NAME (scenarios/NAME.toml) or FILE."""
    path = scenario_path(name_or_file)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"scenario {path}: not valid TOML ({exc})") from exc
    data.setdefault("name", path.stem)
    _models_relative_to(data, path.parent)
    try:
        scenario = from_dict(data, source=str(path))
        return scenario.with_duration(scenario.duration_s) if scenario.duration_s else scenario
    except ValueError as exc:
        raise ValueError(f"scenario {path.name}: {exc}") from exc
