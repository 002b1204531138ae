"""Objects to pick: procedural primitives and pybullet_data meshes, each with a class name.

A class draws its size, mass and colour from ranges with the caller's generator; a seeded
:class:`SpawnSchedule` turns into a list of :class:`SpawnEvent` (which step, which class, where
across the belt, which yaw) before anything is simulated, so the same seed gives the same stream.

Classes may also come from files (app/sim/object_models.py): the cell's ``models`` (a tuple of
ObjectModel, passed as data) name their classes; a class with several models draws one uniformly
per object, then its scale and mass. A model class of a built-in name replaces the built-in one.

Groups: a schedule's ``group_size`` (low, high) places that many objects (drawn per feed slot)
side by side across the belt, each footprint (the drawn size's rectangle or circle, a model's
extent at its scale, turned by its yaw) GROUP_GAP_M from the next, each shifted up to
GROUP_STAGGER_M along the belt, the whole group within the belt's width.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from app.sim.client import BulletClient
from app.sim.config import BeltConfig

if TYPE_CHECKING:
    from app.sim.object_models import ObjectModel

PRIMITIVES = ("box", "cylinder", "sphere")
# Colours drawn for models without their own: greys and muted hues (never the sphere tool's green).
MODEL_RGB_LOW = (0.3, 0.25, 0.25)
MODEL_RGB_HIGH = (0.95, 0.75, 0.95)
GROUP_GAP_M = (0.0005, 0.005)  # gap between neighbours' footprints in a group [m], drawn: touching or nearly
GROUP_STAGGER_M = 0.015  # a group's members shifted up to this along the belt [m], drawn
MAX_GROUP_SIZE = 8


@dataclass(frozen=True)
class ObjectClass:
    """A kind of object.

    shape: "box" (size = x, y, z), "cylinder" (radius, height), "sphere" (radius), or "mesh"
    (size = the uniform scale applied to ``urdf``, a path inside pybullet_data). size_low/high:
    per-entry ranges [m]; mass_kg: range [kg] (meshes keep their URDF mass times scale^3 unless
    given); rgb_low/high: colour ranges in [0, 1] (meshes keep their own colours when None).
    """

    name: str
    shape: str
    size_low: tuple[float, ...]
    size_high: tuple[float, ...]
    mass_kg: tuple[float, float] = (0.1, 0.5)
    rgb_low: tuple[float, float, float] | None = (0.2, 0.2, 0.2)
    rgb_high: tuple[float, float, float] | None = (1.0, 1.0, 1.0)
    urdf: str | None = None
    friction: float = 0.8

    def __post_init__(self):
        widths = {"box": 3, "cylinder": 2, "sphere": 1, "mesh": 1}
        if self.shape not in widths:
            raise ValueError(f"ObjectClass {self.name}.shape: got {self.shape!r}; expected one of {list(widths)}")
        for key in ("size_low", "size_high"):
            v = getattr(self, key)
            if len(v) != widths[self.shape] or any(x <= 0 for x in v):
                raise ValueError(f"ObjectClass {self.name}.{key}: got {v!r}; expected {widths[self.shape]} "
                                 f"positive numbers for a {self.shape}")
        if any(lo > hi for lo, hi in zip(self.size_low, self.size_high)):
            raise ValueError(f"ObjectClass {self.name}: size_low {self.size_low} exceeds size_high {self.size_high}")
        if (self.shape == "mesh") != (self.urdf is not None):
            raise ValueError(f"ObjectClass {self.name}.urdf: got {self.urdf!r}; meshes need one, primitives none")


# Sizes fit the gripper (it opens to 0.12 m); colours avoid the calibration sphere's green.
OBJECT_CLASSES: dict[str, ObjectClass] = {c.name: c for c in (
    ObjectClass("box", "box", (0.04, 0.04, 0.04), (0.08, 0.08, 0.08), (0.1, 0.4),
                (0.6, 0.1, 0.1), (1.0, 0.4, 0.3)),
    ObjectClass("cylinder", "cylinder", (0.025, 0.05), (0.04, 0.10), (0.1, 0.4), (0.1, 0.2, 0.6), (0.3, 0.5, 1.0)),
    ObjectClass("sphere", "sphere", (0.025,), (0.04,), (0.05, 0.3), (0.8, 0.2, 0.6), (1.0, 0.4, 0.9)),
    ObjectClass("duck", "mesh", (0.9,), (1.2,), (0.1, 0.2), None, None, urdf="duck_vhacd.urdf"),
    ObjectClass("mug", "mesh", (0.9,), (1.1,), (0.1, 0.3), None, None, urdf="objects/mug.urdf"),
    ObjectClass("lego", "mesh", (2.0,), (3.0,), (0.05, 0.15), None, None, urdf="lego/lego.urdf"),
)}


def object_class(name: str) -> ObjectClass:
    if name not in OBJECT_CLASSES:
        raise ValueError(f"object class: unknown name {name!r}; valid names are {list(OBJECT_CLASSES)}")
    return OBJECT_CLASSES[name]


def class_models(models: tuple[ObjectModel, ...], name: str) -> tuple[ObjectModel, ...]:
    """The models of class ``name`` (empty: a built-in class, or none at all)."""
    return tuple(m for m in models if m.class_name == name)


def check_class(name: str, models: tuple[ObjectModel, ...] = ()) -> None:
    """ValueError listing the valid names unless ``name`` is a model class or a built-in one."""
    if class_models(models, name) or name in OBJECT_CLASSES:
        return
    valid = list(dict.fromkeys([*OBJECT_CLASSES, *(m.class_name for m in models)]))
    raise ValueError(f"object class: unknown name {name!r}; valid names are {valid}")


def draw_model(models: tuple[ObjectModel, ...], rng: np.random.Generator,
               name: str | None = None) -> tuple[ObjectModel, float, float, tuple | None]:
    """(model, scale, mass [kg], rgb or None for the file's own look) for one object of a model
    class: the model drawn uniformly among ``models`` (or the one called ``name``), then its
    scale and mass from its ranges."""
    if name is None:
        model = models[int(rng.integers(len(models)))]
    else:
        found = [m for m in models if m.name == name]
        if not found:
            raise ValueError(f"model: unknown name {name!r}; this class's models are {[m.name for m in models]}")
        model = found[0]
    scale = float(rng.uniform(*model.scale))
    mass = float(rng.uniform(*model.mass_kg))
    rgb = None if model.own_look else tuple(float(v) for v in rng.uniform(MODEL_RGB_LOW, MODEL_RGB_HIGH))
    return model, scale, mass, rgb


@dataclass(frozen=True)
class SpawnedObject:
    """An object in the world: its body id, class name, drawn size [m] (see ObjectClass; a
    model's: its scale), mass [kg], colour (rgb in [0, 1], or None for a mesh's own colours) and
    the model it was built from (None: a built-in class)."""

    body: int
    class_name: str
    size: tuple[float, ...]
    mass_kg: float
    rgb: tuple[float, float, float] | None
    model: str | None = None


def draw_instance(cls: ObjectClass, rng: np.random.Generator) -> tuple[tuple[float, ...], float, tuple | None]:
    """(size, mass [kg], rgb or None) drawn from the class' ranges."""
    size = tuple(float(v) for v in rng.uniform(cls.size_low, cls.size_high))
    mass = float(rng.uniform(*cls.mass_kg))
    rgb = None if cls.rgb_low is None else tuple(float(v) for v in rng.uniform(cls.rgb_low, cls.rgb_high))
    return size, mass, rgb


def create_body(sim: BulletClient, cls: ObjectClass, size, mass_kg: float, rgb, xy, bottom_z: float,
                yaw_rad: float) -> int:
    """Build one object above ``xy`` (2,) [m], yawed about +z, its lowest point at ``bottom_z`` [m]."""
    p = sim.p
    quat = p.getQuaternionFromEuler([0.0, 0.0, yaw_rad])
    start = [float(xy[0]), float(xy[1]), bottom_z + 1.0]
    if cls.shape == "mesh":
        from app.kinematics.robots import pybullet_data_path

        body = sim.load_urdf(pybullet_data_path() / cls.urdf, start, quat, global_scaling=size[0],
                             maximal_coordinates=True)
    else:
        rgba = [*rgb, 1.0]
        if cls.shape == "box":
            half = [s / 2 for s in size]
            col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=sim.id)
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=sim.id)
        elif cls.shape == "cylinder":
            col = p.createCollisionShape(p.GEOM_CYLINDER, radius=size[0], height=size[1], physicsClientId=sim.id)
            vis = p.createVisualShape(p.GEOM_CYLINDER, radius=size[0], length=size[1], rgbaColor=rgba,
                                      physicsClientId=sim.id)
        else:
            col = p.createCollisionShape(p.GEOM_SPHERE, radius=size[0], physicsClientId=sim.id)
            vis = p.createVisualShape(p.GEOM_SPHERE, radius=size[0], rgbaColor=rgba, physicsClientId=sim.id)
        body = p.createMultiBody(mass_kg, col, vis, start, quat, useMaximalCoordinates=True, physicsClientId=sim.id)
    return finish_body(sim, body, mass_kg, cls.friction, bottom_z, box_inertia=cls.shape == "mesh")


def finish_body(sim: BulletClient, body: int, mass_kg: float, friction: float, bottom_z: float,
                box_inertia: bool) -> int:
    """Set a new object's mass [kg] and friction, and lower it so its lowest point is at
    ``bottom_z`` [m]. box_inertia: the inertia of a solid box the size of its AABB (mesh files
    carry a unit inertia, or none, whatever their size)."""
    p = sim.p
    lo, hi = (np.array(v) for v in p.getAABB(body, -1, physicsClientId=sim.id))
    extent = hi - lo
    p.changeDynamics(body, -1, mass=mass_kg, lateralFriction=friction, spinningFriction=0.001,
                     rollingFriction=0.0001, physicsClientId=sim.id)
    if box_inertia:
        inertia = mass_kg / 12.0 * np.array([extent[1] ** 2 + extent[2] ** 2, extent[0] ** 2 + extent[2] ** 2,
                                             extent[0] ** 2 + extent[1] ** 2])
        p.changeDynamics(body, -1, localInertiaDiagonal=inertia.tolist(), physicsClientId=sim.id)
    position, orientation = p.getBasePositionAndOrientation(body, physicsClientId=sim.id)
    lifted = [position[0], position[1], position[2] - (lo[2] - bottom_z)]
    p.resetBasePositionAndOrientation(body, lifted, orientation, physicsClientId=sim.id)
    return body


@dataclass(frozen=True)
class SpawnSchedule:
    """A stream of objects onto the belt's upstream end.

    count: how many; spacing_m: distance between consecutive objects along the belt (at the belt
    speed this sets the time between spawns); classes: names drawn uniformly (None: the cell's
    classes); lateral_jitter_m: uniform offset across the belt (of a group: of its centre, as far
    as the belt's width leaves room); start_step: first spawn; group_size: (low, high) objects per
    feed slot, drawn uniformly per slot and laid side by side (module docstring); ``count`` counts
    objects, so the last group may be smaller.
    """

    count: int
    spacing_m: float = 0.4
    classes: tuple[str, ...] | None = None
    lateral_jitter_m: float = 0.1
    start_step: int = 0
    group_size: tuple[int, int] = (1, 1)

    def __post_init__(self):
        if not isinstance(self.count, int) or self.count < 0:
            raise ValueError(f"SpawnSchedule.count: got {self.count!r}; expected an integer >= 0")
        if not (isinstance(self.spacing_m, int | float) and self.spacing_m > 0):
            raise ValueError(f"SpawnSchedule.spacing_m: got {self.spacing_m!r}; expected a number > 0")
        if self.lateral_jitter_m < 0:
            raise ValueError(f"SpawnSchedule.lateral_jitter_m: got {self.lateral_jitter_m!r}; expected >= 0")
        check_group_size("SpawnSchedule.group_size", self.group_size)


def check_group_size(key: str, value) -> None:
    """ValueError naming ``key`` unless ``value`` is (low, high), integers 1 <= low <= high <= MAX_GROUP_SIZE."""
    ok = (isinstance(value, tuple | list) and len(value) == 2
          and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
          and 1 <= value[0] <= value[1] <= MAX_GROUP_SIZE)
    if not ok:
        shown = list(value) if isinstance(value, tuple) else value
        raise ValueError(f"{key}: got {shown!r}; expected [low, high], integers with 1 <= low <= high <= "
                         f"{MAX_GROUP_SIZE} (objects per feed slot)")


@dataclass(frozen=True)
class SpawnEvent:
    """One planned spawn: at simulation ``step`` (feed ``slot``: the events of one slot are one
    group, placed together), ``class_name`` at ``across_m`` from the belt's centre line and
    ``along_m`` downstream of the spawn point, with ``yaw_rad``; size, mass and colour already
    drawn; for a model class, which ``model`` (its name) and, as ``size``, its scale (1,)."""

    step: int
    class_name: str
    across_m: float
    yaw_rad: float
    size: tuple[float, ...]
    mass_kg: float
    rgb: tuple[float, float, float] | None
    model: str | None = None
    slot: int = 0
    along_m: float = 0.0


@functools.cache
def _builtin_mesh_extent(urdf: str) -> tuple[tuple[float, float, float], tuple[float, float]]:
    """(extent (3,), footprint centre (2,)) [m] at scale 1 of a built-in mesh class's URDF."""
    from app.sim.object_models import PYBULLET_DATA_PREFIX, measure_model

    m = measure_model(PYBULLET_DATA_PREFIX + urdf, "", (1.0, 1.0), (0.1, 0.1), 0.8, "ObjectClass.urdf")
    return m.extent_m, m.footprint_centre_m


@dataclass(frozen=True)
class Footprint:
    """An object's floor-plan outline in its body frame [m]: a rectangle of half sides
    ``half_x``, ``half_y`` centred at ``centre_xy`` from the body's placement point, or a circle of
    radius ``half_x`` (``circle``) about it."""

    half_x: float
    half_y: float
    centre_xy: tuple[float, float] = (0.0, 0.0)
    circle: bool = False

    def across_m(self, yaw_rad: float, direction_rad: float) -> tuple[float, float]:
        """(low, high) [m] of the outline, yawed by ``yaw_rad``, along the floor-plan direction at
        ``direction_rad``, relative to the placement point."""
        if self.circle:
            return -self.half_x, self.half_x
        a = yaw_rad - direction_rad
        c, s = math.cos(a), math.sin(a)
        centre = self.centre_xy[0] * c - self.centre_xy[1] * s
        half = self.half_x * abs(c) + self.half_y * abs(s)
        return centre - half, centre + half

    @property
    def widest_m(self) -> float:
        """The outline's largest width over all yaws [m] (a rectangle's diagonal)."""
        return 2 * self.half_x if self.circle else 2 * math.hypot(self.half_x, self.half_y)


def footprint(class_name: str, size, models: tuple[ObjectModel, ...] = (), model: str | None = None) -> Footprint:
    """The floor-plan outline of one drawn object: ``size`` as drawn (a model class's: (scale,)),
    ``model`` the model's name (model classes)."""
    of_class = class_models(models, class_name)
    if of_class:
        chosen = next((m for m in of_class if m.name == model), of_class[0])
        scale = float(size[0])
        return Footprint(chosen.extent_m[0] * scale / 2, chosen.extent_m[1] * scale / 2,
                         (chosen.footprint_centre_m[0] * scale, chosen.footprint_centre_m[1] * scale))
    cls = object_class(class_name)
    if cls.shape == "box":
        return Footprint(size[0] / 2, size[1] / 2)
    if cls.shape in ("cylinder", "sphere"):
        return Footprint(size[0], size[0], circle=True)
    extent, centre = _builtin_mesh_extent(cls.urdf)
    scale = float(size[0])
    return Footprint(extent[0] * scale / 2, extent[1] * scale / 2, (centre[0] * scale, centre[1] * scale))


def widest_footprint_m(class_name: str, models: tuple[ObjectModel, ...] = ()) -> float:
    """The widest floor-plan outline [m] an object of ``class_name`` can be drawn with, over all
    yaws: its largest size (a model class: each model at its largest scale)."""
    of_class = class_models(models, class_name)
    if of_class:
        return max(footprint(class_name, (m.scale[1],), models, m.name).widest_m for m in of_class)
    return footprint(class_name, object_class(class_name).size_high).widest_m


def widest_group_m(classes: tuple[str, ...], group_high: int, models: tuple[ObjectModel, ...] = ()) -> float:
    """The widest a group of ``group_high`` objects of ``classes`` can lie across the belt [m]:
    each at the widest outline of any class, the largest gap between neighbours."""
    widest = max(widest_footprint_m(name, models) for name in classes)
    return group_high * widest + (group_high - 1) * GROUP_GAP_M[1]


def _draw_object(name: str, models: tuple[ObjectModel, ...], rng: np.random.Generator):
    """(size, mass, rgb, model name or None) of one object of class ``name``."""
    of_class = class_models(models, name)
    if of_class:
        chosen, scale, mass, rgb = draw_model(of_class, rng)
        return (scale,), mass, rgb, chosen.name
    size, mass, rgb = draw_instance(object_class(name), rng)
    return size, mass, rgb, None


def plan_spawns(schedule: SpawnSchedule, cell_classes: tuple[str, ...], speed_mps: float, time_step_s: float,
                rng: np.random.Generator, models: tuple[ObjectModel, ...] = (),
                belt: BeltConfig | None = None) -> list[SpawnEvent]:
    """The schedule's events, drawn once from ``rng`` (same seed, same stream); ``models``: the
    cell's models (CellConfig.models), whose classes the schedule may name; ``belt``: the belt
    groups are laid across (its width and direction; None: the default BeltConfig). A group that
    does not fit across the belt raises ValueError naming SpawnSchedule.group_size."""
    classes = schedule.classes if schedule.classes is not None else cell_classes
    for name in classes:
        check_class(name, models)
    if schedule.count > 1 and speed_mps <= 0:
        raise ValueError("SpawnSchedule: a stopped belt (speed_mps = 0) cannot space objects; set a speed")
    steps_apart = 0 if speed_mps <= 0 else int(round(schedule.spacing_m / speed_mps / time_step_s))
    if tuple(schedule.group_size) != (1, 1):
        return _plan_groups(schedule, classes, steps_apart, rng, models, belt if belt is not None else BeltConfig())
    events = []
    for k in range(schedule.count):
        name = classes[int(rng.integers(len(classes)))]
        size, mass, rgb, model = _draw_object(name, models, rng)
        events.append(SpawnEvent(
            step=schedule.start_step + k * steps_apart, class_name=name,
            across_m=float(rng.uniform(-schedule.lateral_jitter_m, schedule.lateral_jitter_m)),
            yaw_rad=float(rng.uniform(-math.pi, math.pi)), size=size, mass_kg=mass, rgb=rgb, model=model, slot=k))
    return events


def _plan_groups(schedule: SpawnSchedule, classes: tuple[str, ...], steps_apart: int, rng: np.random.Generator,
                 models: tuple[ObjectModel, ...], belt: BeltConfig) -> list[SpawnEvent]:
    """Groups of ``schedule.group_size`` objects per slot, side by side across ``belt`` (module docstring)."""
    across_rad = math.radians(belt.yaw_deg) + math.pi / 2  # the belt's lateral direction (app.sim.conveyor)
    low, high = schedule.group_size
    events: list[SpawnEvent] = []
    slot = 0
    while len(events) < schedule.count:
        n = min(int(rng.integers(low, high + 1)), schedule.count - len(events))
        drawn = []
        for _ in range(n):
            name = classes[int(rng.integers(len(classes)))]
            size, mass, rgb, model = _draw_object(name, models, rng)
            yaw = float(rng.uniform(-math.pi, math.pi))
            lo, hi = footprint(name, size, models, model).across_m(yaw, across_rad)
            drawn.append((name, size, mass, rgb, model, yaw, lo, hi))
        gaps = rng.uniform(*GROUP_GAP_M, size=n - 1)
        width = sum(hi - lo for *_, lo, hi in drawn) + float(gaps.sum())
        room = (belt.width_m - width) / 2
        if room < 0:
            raise ValueError(f"SpawnSchedule.group_size: got {list(schedule.group_size)}; a group of {n} drawn "
                             f"objects takes {width:.3g} m, wider than the {belt.width_m:g} m belt")
        jitter = min(schedule.lateral_jitter_m, room)
        left = float(rng.uniform(-jitter, jitter)) - width / 2  # the group's edge at -lateral
        staggers = rng.uniform(-GROUP_STAGGER_M, GROUP_STAGGER_M, size=n) if n > 1 else np.zeros(1)
        for i, (name, size, mass, rgb, model, yaw, lo, hi) in enumerate(drawn):
            events.append(SpawnEvent(step=schedule.start_step + slot * steps_apart, class_name=name,
                                     across_m=left - lo, yaw_rad=yaw, size=size, mass_kg=mass, rgb=rgb, model=model,
                                     slot=slot, along_m=float(staggers[i])))
            left += hi - lo + (float(gaps[i]) if i < n - 1 else 0.0)
        slot += 1
    return events
