"""Objects to pick: procedural primitives and pybullet_data meshes, each with a class name.

A class draws its size, mass and colour from ranges with the caller's generator; a seeded
:class:`SpawnSchedule` turns into a list of :class:`SpawnEvent` (which step, which class, where
across the belt, which yaw) before anything is simulated, so the same seed gives the same stream.

Classes may also come from files (app/sim/object_models.py): the cell's ``models`` (a tuple of
ObjectModel, passed as data) name their classes; a class with several models draws one uniformly
per object, then its scale and mass. A model class of a built-in name replaces the built-in one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from app.sim.client import BulletClient

if TYPE_CHECKING:
    from app.sim.object_models import ObjectModel

PRIMITIVES = ("box", "cylinder", "sphere")
# Colours drawn for models without their own: greys and muted hues (never the sphere tool's green).
MODEL_RGB_LOW = (0.3, 0.25, 0.25)
MODEL_RGB_HIGH = (0.95, 0.75, 0.95)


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
    classes); lateral_jitter_m: uniform offset across the belt; start_step: first spawn.
    """

    count: int
    spacing_m: float = 0.4
    classes: tuple[str, ...] | None = None
    lateral_jitter_m: float = 0.1
    start_step: int = 0

    def __post_init__(self):
        if not isinstance(self.count, int) or self.count < 0:
            raise ValueError(f"SpawnSchedule.count: got {self.count!r}; expected an integer >= 0")
        if not (isinstance(self.spacing_m, int | float) and self.spacing_m > 0):
            raise ValueError(f"SpawnSchedule.spacing_m: got {self.spacing_m!r}; expected a number > 0")
        if self.lateral_jitter_m < 0:
            raise ValueError(f"SpawnSchedule.lateral_jitter_m: got {self.lateral_jitter_m!r}; expected >= 0")


@dataclass(frozen=True)
class SpawnEvent:
    """One planned spawn: at simulation ``step``, ``class_name`` at ``across_m`` from the belt's
    centre line with ``yaw_rad``; size, mass and colour already drawn; for a model class, which
    ``model`` (its name) and, as ``size``, its scale (1,)."""

    step: int
    class_name: str
    across_m: float
    yaw_rad: float
    size: tuple[float, ...]
    mass_kg: float
    rgb: tuple[float, float, float] | None
    model: str | None = None


def plan_spawns(schedule: SpawnSchedule, cell_classes: tuple[str, ...], speed_mps: float, time_step_s: float,
                rng: np.random.Generator, models: tuple[ObjectModel, ...] = ()) -> list[SpawnEvent]:
    """The schedule's events, drawn once from ``rng`` (same seed, same stream); ``models``: the
    cell's models (CellConfig.models), whose classes the schedule may name."""
    classes = schedule.classes if schedule.classes is not None else cell_classes
    for name in classes:
        check_class(name, models)
    if schedule.count > 1 and speed_mps <= 0:
        raise ValueError("SpawnSchedule: a stopped belt (speed_mps = 0) cannot space objects; set a speed")
    steps_apart = 0 if speed_mps <= 0 else int(round(schedule.spacing_m / speed_mps / time_step_s))
    events = []
    for k in range(schedule.count):
        name = classes[int(rng.integers(len(classes)))]
        of_class = class_models(models, name)
        model = None
        if of_class:
            chosen, scale, mass, rgb = draw_model(of_class, rng)
            size, model = (scale,), chosen.name
        else:
            size, mass, rgb = draw_instance(object_class(name), rng)
        events.append(SpawnEvent(
            step=schedule.start_step + k * steps_apart, class_name=name,
            across_m=float(rng.uniform(-schedule.lateral_jitter_m, schedule.lateral_jitter_m)),
            yaw_rad=float(rng.uniform(-math.pi, math.pi)), size=size, mass_kg=mass, rgb=rgb, model=model))
    return events
