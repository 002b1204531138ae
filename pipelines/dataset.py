"""`graspdemo dataset`: the detector's training frames, rendered in the cell with domain randomisation.

One :class:`~app.sim.world.World` is built once and reused: each frame spawns its objects,
renders, and removes them again (spawning costs 1-5 ms an object against ~60-100 ms a render).
What a frame holds is drawn first, as a :class:`Scene`, from that frame's own generator
``default_rng([seed, index])``, so frame k is the same whatever N is, and the same seed gives
byte-identical files. Masks are the segmentation buffer's visible pixels of each object, exactly;
instances with fewer than MIN_VISIBLE_PX visible pixels are left out. Written in the detector's
COCO format (detectors/coco_format.py; docs/perception.md describes contents and choices).

Identities (what "never seen in training" means here): an identity is one object model, a
pybullet_data mesh or a procedural primitive family. The cell's classes (box, cylinder, sphere,
duck) are the seen identities, in every split. The test split also holds the mug, the lego brick
and the teddy bear, meshes that appear in no train or val frame, under categories of their own
(``heldout_classes``) and flagged ``"heldout": true``. Distractors (thin tiles, sticks) are never
annotated: they are background.

Generic objects (what makes the model find objects it never saw, as SD Mask R-CNN's random
shapes do): train and val frames also hold pybullet_data's ``random_urdfs`` blobs (1,000
procedural convex shapes, none of them a mug, a lego brick or a teddy), scaled to 4-10 cm, in any
colour, annotated under one extra class, ``other`` (GENERIC_CLASS, appended after the cell's
classes). Test frames hold none, so the seen-class metrics measure the cell's own objects and the
held-out ones stay the only unseen shapes there.

The few PyBullet calls this needs beyond World's API (a pose with roll, a tint, a jittered
view with its own light) sit in :class:`CellStage`, through the world's client id.

World restarts: PyBullet's EGL renderer stops drawing *every* newly created body once about 300
textured meshes (the duck: a texture per load, not freed by removeBody) have been loaded into one
client (measured: the 301st duck renders blank; 4,000 boxes or 1,200 mugs do not). The generator
therefore builds a fresh World before a frame could pass ``mesh_loads_per_world`` mesh loads.
The restart points follow from the seed, so runs stay byte-identical. A frame's scene does not
depend on history, but EGL's draw order does (removed bodies reorder its instance list), and
that decides depth ties: a frame rendered after a restart differs from the same frame rendered
mid-run in a few hundred background pixels (measured over 10 frames: 0-1 % of the pixels, mostly
the camera mast against the belt frame; annotations unchanged).
"""

from __future__ import annotations

import functools
import math
import shutil
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from app.sim import pinhole
from app.sim.config import CameraConfig, CellConfig
from app.sim.objects import OBJECT_CLASSES, ObjectClass, create_body, object_class
from detectors.coco_format import DATASET_FILE, SPLITS, SplitWriter, write_dataset_json
from pipelines.placement import Layout, PickZone, circle_footprint, rectangle_footprint

MIN_VISIBLE_PX = 30  # an instance needs this many visible pixels to be annotated
MESH_LOADS_PER_WORLD = 250  # below the ~300 textured meshes after which EGL draws nothing new
BLANK_FRAME_OBJECTS = 4  # this many objects in a frame and none visible: the renderer has failed
SPLIT_FRACTIONS = {"val": 0.1, "test": 0.1}  # train takes the rest

HELDOUT_IDENTITIES: dict[str, ObjectClass] = {
    "mug": OBJECT_CLASSES["mug"],
    "lego": OBJECT_CLASSES["lego"],
    # pybullet_data's teddy (convex hulls); 0.6-0.8 scale: 7-9 cm long, 4-6 cm tall.
    "teddy": ObjectClass("teddy", "mesh", (0.6,), (0.8,), (0.1, 0.2), None, None, urdf="teddy_vhacd.urdf"),
}
GENERIC_CLASS = "other"  # the model's class for any object that is none of the cell's
BLOB_COUNT = 1000  # pybullet_data/random_urdfs/000 .. 999
BLOB_URDF_SCALE = 0.015  # the mesh scale inside every random_urdfs URDF


def blob_urdf(index: int) -> str:
    return f"random_urdfs/{index:03d}/{index:03d}.urdf"


@functools.cache
def blob_extent(index: int) -> tuple[np.ndarray, np.ndarray]:
    """A blob's vertex bounds (3,), (3,) [m] at global scale 1, read from its OBJ (no simulator)."""
    from app.kinematics.robots import pybullet_data_path

    path = pybullet_data_path() / f"random_urdfs/{index:03d}/{index:03d}.obj"
    vertices = [line.split()[1:4] for line in path.read_text().splitlines() if line.startswith("v ")]
    v = np.asarray(vertices, dtype=float) * BLOB_URDF_SCALE
    return v.min(axis=0), v.max(axis=0)


@functools.lru_cache(maxsize=1)
def usable_blobs() -> tuple[int, ...]:
    """The blobs with finite vertices and a largest side of at least 2 cm (two of the 1,000 fail:
    168 holds NaN vertices, 824 is 8 mm across)."""
    usable = []
    for index in range(BLOB_COUNT):
        lo, hi = blob_extent(index)
        if np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.max(hi - lo) >= 0.02:
            usable.append(index)
    return tuple(usable)


def blob_class(index: int, extent_m: tuple[float, float] = (0.04, 0.10)) -> ObjectClass:
    """Blob ``index`` as a mesh class whose scale range gives a largest side of ``extent_m``."""
    lo, hi = blob_extent(index)
    side = float(np.max(hi - lo))
    return ObjectClass(f"blob{index:03d}", "mesh", (extent_m[0] / side,), (extent_m[1] / side,), (0.05, 0.2), None,
                       None, urdf=blob_urdf(index))


# Flat or thin clutter, lower than any object, in any colour (class colours included): background.
DISTRACTORS: dict[str, ObjectClass] = {
    "tile": ObjectClass("tile", "box", (0.02, 0.02, 0.002), (0.06, 0.06, 0.004), (0.01, 0.05),
                        (0.03, 0.03, 0.03), (1.0, 1.0, 1.0)),
    "stick": ObjectClass("stick", "cylinder", (0.003, 0.04), (0.006, 0.10), (0.01, 0.05),
                         (0.03, 0.03, 0.03), (1.0, 1.0, 1.0)),  # lies on its side
}


@dataclass(frozen=True)
class Randomisation:
    """What varies from frame to frame (ranges are uniform unless said otherwise).

    Objects: ``objects`` per frame (cell classes; in test frames ``heldout_objects`` of them are
    held-out identities) plus, in train and val frames, ``generic_objects`` random blobs (class
    "other", any colour); with ``compound_probability`` such an object is a compound of
    ``compound_parts`` smaller blobs (largest side ``compound_part_side_m``) within
    ``compound_spread_m`` of its centre, one instance (irregular, many-lobed shapes like the
    held-out teddy's, which single convex blobs are not); with ``limbed_probability`` it is a
    procedural body (upright cylinder, box or sphere, ``limbed_body_m``) with ``limbed_parts``
    appendages of one colour: handles (half loops of thin rods, ``limbed_handle_m``: loop radius
    and rod radius) and limbs or knobs (capsules ``limbed_limb_m``: radius, length; spheres)
    sticking out of it, one instance (thin attachments belong to the object they touch, as a
    mug's handle or a teddy's arm do); ``generic_distractors`` more distractors in those frames
    (what a flat tile or a loose stick is not, against the "any shape" of the generic class);
    each placed touching an earlier one
    with ``touching_probability`` (gap ``touching_gap_m``), else anywhere free in the zone;
    cylinders lie on their side with ``lying_probability``; colours come from the class' range, except with
    ``beyond_colour_probability`` (primitives: any colour; meshes: a tint over their texture);
    held-out meshes are tinted with ``heldout_tint_probability``. ``distractors`` per frame.
    Arm: with ``arm_probability`` the arm is placed with its TCP above the zone,
    ``arm_height_m`` over the belt (else it stays home), the gripper at a random opening.
    Camera: jitter about the cell pose, Gaussian with sigma ``camera_translation_sigma_mm`` per
    axis and ``camera_rotation_sigma_deg`` about a random axis, both clipped at 3 sigma.
    Light: direction at ``light_elevation_deg`` above the horizon, any azimuth (the EGL renderer
    honours the direction, not colour or shadows); light colour and exposure as per-channel and
    overall gains on the frame, ``gamma``, Gaussian ``rgb_noise_std`` [0..255], and a Gaussian
    blur of ``blur_sigma_px`` with ``blur_probability``. Belt grey level ``belt_grey``.
    Zone: ``zone_half_along_m`` / ``zone_half_across_m`` around the belt's pick point.
    """

    objects: tuple[int, int] = (0, 10)
    heldout_objects: tuple[int, int] = (1, 3)
    generic_objects: tuple[int, int] = (0, 3)
    compound_probability: float = 0.35
    compound_parts: tuple[int, int] = (2, 4)
    compound_part_side_m: tuple[float, float] = (0.025, 0.06)
    compound_spread_m: float = 0.03
    limbed_probability: float = 0.35
    limbed_parts: tuple[int, int] = (1, 4)
    limbed_body_m: tuple[float, float] = (0.03, 0.08)
    limbed_handle_m: tuple[float, float, float, float] = (0.012, 0.028, 0.0025, 0.006)
    limbed_limb_m: tuple[float, float, float, float] = (0.006, 0.016, 0.012, 0.045)
    generic_distractors: tuple[int, int] = (0, 2)
    touching_probability: float = 0.35
    touching_gap_m: tuple[float, float] = (0.0, 0.003)
    lying_probability: float = 0.25
    beyond_colour_probability: float = 0.15
    heldout_tint_probability: float = 0.3
    distractors: tuple[int, int] = (0, 4)
    arm_probability: float = 0.35
    arm_height_m: tuple[float, float] = (0.3, 0.8)
    camera_translation_sigma_mm: float = 2.0
    camera_rotation_sigma_deg: float = 0.25
    light_elevation_deg: tuple[float, float] = (25.0, 90.0)
    exposure_gain: tuple[float, float] = (0.75, 1.2)
    channel_gain: tuple[float, float] = (0.9, 1.1)
    gamma: tuple[float, float] = (0.85, 1.15)
    rgb_noise_std: tuple[float, float] = (0.0, 4.0)
    blur_probability: float = 0.2
    blur_sigma_px: tuple[float, float] = (0.4, 0.9)
    belt_grey: tuple[float, float] = (0.08, 0.3)
    zone_half_along_m: float = 0.8  # at most: clipped to what the nominal camera sees
    zone_half_across_m: float = 0.23

    def as_json(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class DatasetConfig:
    """images: frames in all (>= 3: one val and one test at least); out: the directory;
    width_px / height_px: the resolution (None: the cell camera's); overwrite: replace an
    existing dataset in ``out``."""

    images: int
    out: Path
    seed: int = 0
    width_px: int | None = None
    height_px: int | None = None
    renderer: str = "auto"
    classes: tuple[str, ...] = CellConfig().classes
    randomisation: Randomisation = field(default_factory=Randomisation)
    progress: bool = True
    overwrite: bool = False
    mesh_loads_per_world: int = MESH_LOADS_PER_WORLD
    generic: bool = True  # random blobs of class "other" in train and val frames

    @property
    def model_classes(self) -> tuple[str, ...]:
        """The classes written to dataset.json: the cell's, then "other" when generic objects are drawn."""
        return (*self.classes, GENERIC_CLASS) if self.generic else tuple(self.classes)

    def __post_init__(self):
        limit = self.randomisation.objects[1] + len(HELDOUT_IDENTITIES) + len(OBJECT_CLASSES)
        if not isinstance(self.mesh_loads_per_world, int) or self.mesh_loads_per_world < limit:
            raise ValueError(f"mesh_loads_per_world: got {self.mesh_loads_per_world!r}; expected an integer >= "
                             f"{limit} (one frame's objects plus the meshes measured at start)")
        if not isinstance(self.images, int) or self.images < 3:
            raise ValueError(f"images: got {self.images!r}; expected an integer >= 3 (train, val and test need "
                             "one frame each)")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed: got {self.seed!r}; expected an integer >= 0")
        if (self.width_px is None) != (self.height_px is None):
            raise ValueError(f"width/height: got {self.width_px!r} x {self.height_px!r}; give both or neither")
        for name in self.classes:
            object_class(name)
        clash = set(self.classes) & (set(HELDOUT_IDENTITIES) | set(DISTRACTORS) | {GENERIC_CLASS})
        if clash:
            raise ValueError(f"classes: {sorted(clash)} are held-out identities or distractors here; choose among "
                             f"{[c for c in OBJECT_CLASSES if c not in HELDOUT_IDENTITIES]}")

    def camera(self) -> CameraConfig:
        base = CameraConfig(renderer=self.renderer)
        if self.width_px is None:
            return base
        return replace(base, width_px=self.width_px, height_px=self.height_px)

    def split_sizes(self) -> dict[str, int]:
        val, test = (max(1, round(SPLIT_FRACTIONS[s] * self.images)) for s in ("val", "test"))
        return {"train": self.images - val - test, "val": val, "test": test}


# -- what a frame holds (pure) ------------------------------------------------------------


@dataclass(frozen=True)
class Part:
    """One primitive of a procedural (limbed) object, in the object's frame (origin on the belt top
    under its centre, z up): shape "box" (size: full x, y, z), "cylinder" or "capsule" (radius,
    length; axis along the part's z) or "sphere" (radius); position (3,) [m] of its centre;
    quat (x, y, z, w) of its orientation."""

    shape: str
    size: tuple[float, ...]
    position: tuple[float, float, float]
    quat: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class Item:
    """One body to place. kind: "object" (a cell class), "heldout", "generic" (a blob, class
    "other") or "distractor"; name: the class or identity (blobs: "blob017"); size: as ObjectClass
    says; rgb: colour (None: a mesh's own) and ``tint``: whether to apply it to a mesh; xy (2,) [m];
    yaw [rad]; lying: on its side (cylinders); parts: a compound's blobs (kind "generic", name
    "compound"), each (blob name, scale, dx, dy, yaw) in the item's frame [m, rad]; primitives: a
    limbed object's parts (kind "generic", name "limbed")."""

    kind: str
    name: str
    size: tuple[float, ...]
    rgb: tuple[float, float, float] | None
    tint: bool
    xy: tuple[float, float]
    yaw_rad: float
    lying: bool
    parts: tuple[tuple[str, float, float, float, float], ...] = ()
    primitives: tuple[Part, ...] = ()


@dataclass(frozen=True)
class Scene:
    """Everything frame ``index`` varies: items, arm target (TCP point (3,) [m] and yaw, or None),
    gripper opening fraction, camera pose, light direction (unit, towards the light), belt grey,
    and the photometric changes applied after rendering."""

    index: int
    split: str
    items: tuple[Item, ...]
    arm_target: tuple[tuple[float, float, float], float] | None
    gripper_fraction: float
    T_base_cam: np.ndarray
    light_direction: tuple[float, float, float]
    belt_rgb: tuple[float, float, float]
    exposure: float
    channel_gain: tuple[float, float, float]
    gamma: float
    noise_std: float
    blur_sigma_px: float  # 0: no blur


def frame_rng(seed: int, index: int) -> np.random.Generator:
    """Frame ``index``'s own generator: the same whatever else was drawn before."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(index)]))


def identity(kind: str, name: str) -> ObjectClass:
    """The ObjectClass behind an Item's kind and name."""
    if kind == "object":
        return object_class(name)
    if kind == "heldout":
        return HELDOUT_IDENTITIES[name]
    if kind == "generic":
        return blob_class(int(name[4:]))
    return DISTRACTORS[name]


def footprint(cls: ObjectClass, size, lying: bool, mesh_bounds: dict[str, tuple[np.ndarray, np.ndarray]]):
    """The local footprint polygon of an object of ``cls`` and ``size`` (see pipelines.placement)."""
    if cls.shape == "box":
        half = np.array(size[:2]) / 2
        return rectangle_footprint(-half, half)
    if cls.shape == "sphere":
        return circle_footprint(size[0])
    if cls.shape == "cylinder":
        r, h = size
        return rectangle_footprint((-r, -h / 2), (r, h / 2)) if lying else circle_footprint(r)
    if cls.name in mesh_bounds:
        lo, hi = mesh_bounds[cls.name]
    else:  # a blob: its vertex bounds
        lo, hi = (v[:2] for v in blob_extent(int(cls.name[4:])))
    return rectangle_footprint(size[0] * lo, size[0] * hi)


def jittered_pose(T_base_cam: np.ndarray, rng: np.random.Generator, translation_sigma_mm: float,
                  rotation_sigma_deg: float) -> np.ndarray:
    """T_base_cam moved by a clipped Gaussian translation and turned about a random axis through its centre."""
    from scipy.spatial.transform import Rotation

    t = np.clip(rng.standard_normal(3), -3, 3) * translation_sigma_mm / 1000.0
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    angle = math.radians(float(np.clip(rng.standard_normal(), -3, 3)) * rotation_sigma_deg)
    T = np.array(T_base_cam, dtype=float)
    T[:3, :3] = Rotation.from_rotvec(angle * axis).as_matrix() @ T[:3, :3]
    T[:3, 3] += t
    return T


def _colour(cls: ObjectClass, rng: np.random.Generator, beyond: bool) -> tuple[tuple | None, bool]:
    """(rgb, tint): class-range colour, or with ``beyond`` any colour (a tint on meshes)."""
    if beyond:
        return tuple(float(v) for v in rng.uniform(0.03, 1.0, size=3)), cls.rgb_low is None
    if cls.rgb_low is None:
        return None, False
    return tuple(float(v) for v in rng.uniform(cls.rgb_low, cls.rgb_high)), False


def draw_scene(rng: np.random.Generator, index: int, split: str, classes: tuple[str, ...], zone: PickZone,
               T_base_cam: np.ndarray, mesh_bounds: dict, r: Randomisation = Randomisation(),
               generic: bool = False) -> Scene:
    """Draw frame ``index`` of ``split``: objects (held-out ones only in "test", generic blobs with
    ``generic`` only in train and val), distractors, arm, camera, light. Objects that find no free
    spot are left out (the zone is bounded)."""
    count = int(rng.integers(r.objects[0], r.objects[1] + 1))
    kinds = ["object"] * count
    if split == "test":
        held = min(count if count else 1, int(rng.integers(r.heldout_objects[0], r.heldout_objects[1] + 1)))
        kinds = ["heldout"] * held + ["object"] * max(count - held, 0)
        rng.shuffle(kinds)
    elif generic:
        kinds += ["generic"] * int(rng.integers(r.generic_objects[0], r.generic_objects[1] + 1))
        rng.shuffle(kinds)
    layout = Layout(zone, margin_m=0.004)
    items: list[Item] = []
    for kind in kinds:
        variant = rng.uniform() if kind == "generic" else 1.0
        if variant < r.compound_probability + r.limbed_probability:
            if variant < r.compound_probability:
                name, (parts, local), primitives = "compound", _compound(rng, r), ()
            else:
                name, parts, (primitives, local) = "limbed", (), _limbed(rng, r)
            rgb = tuple(float(v) for v in rng.uniform(0.03, 1.0, size=3))
            yaw = float(rng.uniform(-np.pi, np.pi))
            xy = layout.place_touching(local, yaw, rng, r.touching_gap_m) \
                if rng.uniform() < r.touching_probability else None
            xy = layout.place_free(local, yaw, rng) if xy is None else xy
            if xy is not None:
                items.append(Item(kind, name, (1.0,), rgb, True, (float(xy[0]), float(xy[1])), yaw, False, parts,
                                  primitives))
            continue
        if kind == "generic":
            pool = usable_blobs()
            name = f"blob{pool[int(rng.integers(len(pool)))]:03d}"
        else:
            pool = classes if kind == "object" else tuple(HELDOUT_IDENTITIES)
            name = pool[int(rng.integers(len(pool)))]
        cls = identity(kind, name)
        size = tuple(float(v) for v in rng.uniform(cls.size_low, cls.size_high))
        lying = cls.shape == "cylinder" and rng.uniform() < r.lying_probability
        if kind == "generic":  # blobs always take a random colour
            beyond = True
        else:
            beyond = rng.uniform() < (r.beyond_colour_probability if kind == "object" else r.heldout_tint_probability)
        rgb, tint = _colour(cls, rng, beyond)
        yaw = float(rng.uniform(-np.pi, np.pi))
        local = footprint(cls, size, lying, mesh_bounds)
        xy = None
        if rng.uniform() < r.touching_probability:
            xy = layout.place_touching(local, yaw, rng, r.touching_gap_m)
        if xy is None:
            xy = layout.place_free(local, yaw, rng)
        if xy is not None:
            items.append(Item(kind, name, size, rgb, tint, (float(xy[0]), float(xy[1])), yaw, lying))
    distractors = int(rng.integers(r.distractors[0], r.distractors[1] + 1))
    if generic and split != "test":
        distractors += int(rng.integers(r.generic_distractors[0], r.generic_distractors[1] + 1))
    for _ in range(distractors):
        name = tuple(DISTRACTORS)[int(rng.integers(len(DISTRACTORS)))]
        cls = DISTRACTORS[name]
        size = tuple(float(v) for v in rng.uniform(cls.size_low, cls.size_high))
        rgb = tuple(float(v) for v in rng.uniform(cls.rgb_low, cls.rgb_high))
        yaw = float(rng.uniform(-np.pi, np.pi))
        lying = cls.shape == "cylinder"
        xy = layout.place_free(footprint(cls, size, lying, mesh_bounds), yaw, rng)
        if xy is not None:
            items.append(Item("distractor", name, size, rgb, False, (float(xy[0]), float(xy[1])), yaw, lying))
    arm_target = None
    if rng.uniform() < r.arm_probability:
        point = np.array([*zone.sample(rng), 0.0])
        arm_target = ((float(point[0]), float(point[1]), float(rng.uniform(*r.arm_height_m))),
                      float(rng.uniform(-np.pi, np.pi)))
    gripper_fraction = float(rng.uniform())
    T = jittered_pose(T_base_cam, rng, r.camera_translation_sigma_mm, r.camera_rotation_sigma_deg)
    elevation = math.radians(rng.uniform(*r.light_elevation_deg))
    azimuth = rng.uniform(-np.pi, np.pi)
    light = (math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth), math.sin(elevation))
    grey = rng.uniform(*r.belt_grey)
    belt = tuple(float(v) for v in np.clip(grey + rng.uniform(-0.02, 0.02, size=3), 0.0, 1.0))
    exposure = float(rng.uniform(*r.exposure_gain))
    channel = tuple(float(v) for v in rng.uniform(*r.channel_gain, size=3))
    gamma = float(rng.uniform(*r.gamma))
    noise = float(rng.uniform(*r.rgb_noise_std))
    blur = float(rng.uniform(*r.blur_sigma_px)) if rng.uniform() < r.blur_probability else 0.0
    return Scene(index, split, tuple(items), arm_target, gripper_fraction, T, light, belt, exposure, channel, gamma,
                 noise, blur)


def _compound(rng: np.random.Generator, r: Randomisation):
    """Parts (blob name, scale, dx, dy, yaw) of one compound object and its footprint (a disc)."""
    pool = usable_blobs()
    parts, reach = [], 0.0
    for _ in range(int(rng.integers(r.compound_parts[0], r.compound_parts[1] + 1))):
        index = pool[int(rng.integers(len(pool)))]
        lo, hi = blob_extent(index)
        side = float(rng.uniform(*r.compound_part_side_m))
        scale = side / float(np.max(hi - lo))
        radius, angle = r.compound_spread_m * math.sqrt(float(rng.uniform())), float(rng.uniform(-np.pi, np.pi))
        dx, dy = radius * math.cos(angle), radius * math.sin(angle)
        parts.append((f"blob{index:03d}", scale, dx, dy, float(rng.uniform(-np.pi, np.pi))))
        reach = max(reach, math.hypot(dx, dy) + scale * float(np.max(np.abs(np.concatenate([lo[:2], hi[:2]])))))
    return tuple(parts), circle_footprint(reach)


def _along(direction) -> tuple[float, float, float, float]:
    """The quaternion (x, y, z, w) turning +z onto ``direction`` (3,)."""
    from scipy.spatial.transform import Rotation

    d = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    axis = np.cross([0.0, 0.0, 1.0], d)
    s = float(np.linalg.norm(axis))
    angle = math.atan2(s, float(d[2]))
    rotvec = axis / s * angle if s > 1e-9 else (np.array([math.pi, 0.0, 0.0]) if d[2] < 0 else np.zeros(3))
    return tuple(float(v) for v in Rotation.from_rotvec(rotvec).as_quat())


def _limbed(rng: np.random.Generator, r: Randomisation):
    """Parts of one limbed object (a body and its appendages, see Randomisation) and its footprint (a disc)."""
    size = float(rng.uniform(*r.limbed_body_m))
    body_shape = ("cylinder", "box", "sphere")[int(rng.integers(3))]
    if body_shape == "cylinder":
        radius, height = size / 2, float(rng.uniform(0.7, 1.5)) * size
        body, reach = Part("cylinder", (radius, height), (0.0, 0.0, height / 2)), radius
    elif body_shape == "box":
        sides = tuple(float(v) for v in size * rng.uniform(0.6, 1.0, size=3))
        radius, height = min(sides[:2]) / 2, sides[2]  # radius: where appendages start
        body, reach = Part("box", sides, (0.0, 0.0, height / 2)), math.hypot(sides[0], sides[1]) / 2
    else:
        radius, height = size / 2, size
        body, reach = Part("sphere", (radius,), (0.0, 0.0, radius)), radius
    parts = [body]

    def wall(z: float) -> float:
        """The body's horizontal reach at height z (a sphere narrows towards its poles)."""
        return math.sqrt(max(radius**2 - (z - radius) ** 2, 0.0)) if body_shape == "sphere" else radius

    h_lo, h_hi, t_lo, t_hi = r.limbed_handle_m
    l_lo, l_hi, len_lo, len_hi = r.limbed_limb_m
    for _ in range(int(rng.integers(r.limbed_parts[0], r.limbed_parts[1] + 1))):
        azimuth = float(rng.uniform(-np.pi, np.pi))
        out = np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
        kinds = ("limb", "knob") if body_shape == "sphere" else ("handle", "limb", "knob")  # handles need a wall
        kind = kinds[int(rng.integers(len(kinds)))]
        if kind == "handle":  # a half loop of rods in the vertical plane through ``out``, ends on the body
            loop, rod = float(rng.uniform(h_lo, h_hi)), float(rng.uniform(t_lo, t_hi))
            loop = min(loop, 0.45 * height)
            centre = out * (radius * 0.9) + [0.0, 0.0, float(rng.uniform(loop + rod, max(loop + rod, height - loop)))]
            angles = np.linspace(-np.pi / 2, np.pi / 2, 7)
            points = [centre + loop * (math.cos(a) * out + math.sin(a) * np.array([0.0, 0.0, 1.0])) for a in angles]
            for a, b in zip(points[:-1], points[1:]):
                parts.append(Part("capsule", (rod, float(np.linalg.norm(b - a))), tuple(float(v) for v in (a + b) / 2),
                                  _along(b - a)))
            reach = max(reach, radius * 0.9 + loop + rod)
        elif kind == "limb":  # a capsule from the body's surface, outwards, tilted up or down
            limb_r, length = float(rng.uniform(l_lo, l_hi)), float(rng.uniform(len_lo, len_hi))
            tilt = math.radians(float(rng.uniform(-30.0, 45.0)))
            direction = math.cos(tilt) * out + [0.0, 0.0, math.sin(tilt)]
            z = float(rng.uniform(0.2, 0.9)) * height
            root = out * wall(z) * 0.8 + [0.0, 0.0, z]
            centre = root + direction * length / 2
            centre[2] = max(centre[2], limb_r + abs(direction[2]) * length / 2)  # not through the belt
            parts.append(Part("capsule", (limb_r, length), tuple(float(v) for v in centre), _along(direction)))
            reach = max(reach, float(np.hypot(*centre[:2])) + length / 2 + limb_r)
        else:  # a knob on top or on the side (a head, an ear, a lid's grip)
            knob = float(rng.uniform(0.3, 0.7)) * radius
            if rng.uniform() < 0.5:  # on top, off the axis a little
                centre = out * radius * 0.4 + [0.0, 0.0, height + 0.6 * knob]
            else:
                z = float(rng.uniform(knob, max(knob, height)))
                centre = out * (wall(z) + 0.5 * knob) + [0.0, 0.0, z]
            parts.append(Part("sphere", (knob,), tuple(float(v) for v in centre)))
            reach = max(reach, float(np.hypot(*centre[:2])) + knob)
    return tuple(parts), circle_footprint(reach)


def photometric(rgb: np.ndarray, scene: Scene, rng: np.random.Generator) -> np.ndarray:
    """Exposure, light colour (per-channel gain) and gamma as one lookup table per channel, then
    blur and sensor noise, on (H, W, 3) uint8."""
    import cv2

    levels = np.arange(256, dtype=np.float64) / 255.0
    gains = scene.exposure * np.asarray(scene.channel_gain)
    lut = np.clip(levels[:, None] * gains[None, :], 0.0, 1.0) ** scene.gamma
    lut = np.rint(255.0 * lut).astype(np.uint8)  # (256, 3)
    out = cv2.LUT(np.ascontiguousarray(rgb), lut.reshape(256, 1, 3))
    if scene.blur_sigma_px > 0:
        out = cv2.GaussianBlur(out, (0, 0), scene.blur_sigma_px)
    if scene.noise_std > 0:
        noisy = out + rng.standard_normal(out.shape, dtype=np.float32) * np.float32(scene.noise_std)
        out = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
    return out


# -- the simulator side -------------------------------------------------------------------


@dataclass(frozen=True)
class Instance:
    """A body in a rendered frame: its id, kind and name (see Item), visible mask (H, W) bool (a
    compound's: the union of its parts')."""

    body: int
    kind: str
    name: str
    mask: np.ndarray
    bodies: tuple[int, ...] = ()  # every body of the instance (a compound's parts); () = (body,)

    @property
    def area_px(self) -> int:
        return int(self.mask.sum())


@dataclass(frozen=True)
class RenderedFrame:
    """rgb (H, W, 3) uint8 after the photometric changes; segmentation (H, W) int32 body ids
    (-1 none); instances: every object and distractor in the scene, in item order."""

    scene: Scene
    rgb: np.ndarray
    segmentation: np.ndarray
    instances: tuple[Instance, ...]
    render_s: float

    def annotated(self) -> list[Instance]:
        """Objects and held-out objects with at least MIN_VISIBLE_PX visible pixels."""
        return [i for i in self.instances if i.kind != "distractor" and i.area_px >= MIN_VISIBLE_PX]


def visible_half_along(K: np.ndarray, T_base_cam: np.ndarray, size_wh: tuple[int, int], centre, along, lateral,
                       half_across_m: float, limit_m: float, step_m: float = 0.005) -> float:
    """How far [m] (up to ``limit_m``) the zone may reach along the belt from ``centre`` (3,) with the
    belt-level corners ``half_across_m`` to either side still inside the nominal image."""
    W, H = size_wh
    centre = np.asarray(centre, dtype=float)
    a = np.array([along[0], along[1], 0.0])
    lat = np.array([lateral[0], lateral[1], 0.0])
    T_cam_base = np.linalg.inv(T_base_cam)
    reach = 0.0
    for t in np.arange(step_m, limit_m + 1e-9, step_m):
        corners = np.array([centre + s * t * a + q * half_across_m * lat for s in (-1, 1) for q in (-1, 1)])
        uv, z = pinhole.project(K, pinhole.transform_points(T_cam_base, corners))
        if np.any(z <= 0) or np.any(uv < 0) or np.any(uv[:, 0] > W - 1) or np.any(uv[:, 1] > H - 1):
            break
        reach = float(t)
    if reach <= 0:
        raise ValueError(f"zone: the belt {half_across_m} m to either side of the pick point is not in the camera's "
                         "view; check CameraConfig or Randomisation.zone_half_across_m")
    return reach


class CellStage:
    """The reused world and the few PyBullet calls frames need beyond its API (through its client id).

    Pose with roll (lying cylinders), tint (meshes), belt colour, and a render from a jittered
    camera pose with its own light direction, at the world camera's resolution and intrinsics.
    """

    def __init__(self, world, zone: PickZone | None = None, randomisation: Randomisation = Randomisation()):
        self.world = world
        self.p = world.sim.p
        self.cid = world.sim.id
        self.belt_top_m = world.conveyor.config.top_height_m
        pick = world.conveyor.pick_point
        along = world.conveyor.direction[:2]
        self.T_base_cam = world.camera.T_base_cam.copy()
        self.K = world.camera.K.copy()
        c = world.config.camera
        if zone is None:
            half_along = visible_half_along(self.K, self.T_base_cam, (c.width_px, c.height_px), pick, along,
                                            world.conveyor.lateral[:2], randomisation.zone_half_across_m,
                                            randomisation.zone_half_along_m)
            zone = PickZone((float(pick[0]), float(pick[1])), (float(along[0]), float(along[1])), half_along,
                            randomisation.zone_half_across_m)
        self.zone = zone
        self._projection = pinhole.projection_matrix_gl(c.width_px, c.height_px, c.fovy_deg, c.near_m, c.far_m)
        self.mesh_loads = 0  # meshes loaded into this client so far (see the module docstring)
        self.mesh_bounds = {name: self._mesh_bounds(cls) for name, cls in
                            {**OBJECT_CLASSES, **HELDOUT_IDENTITIES}.items() if cls.shape == "mesh"}

    def _mesh_bounds(self, cls: ObjectClass) -> tuple[np.ndarray, np.ndarray]:
        """A mesh's x-y extent at scale 1 and yaw 0, relative to its base frame [m]."""
        body = create_body(self.world.sim, cls, (1.0,), 0.1, None, (0.0, 5.0), self.belt_top_m, 0.0)
        self.mesh_loads += 1
        lo, hi = (np.array(v) for v in self.p.getAABB(body, -1, physicsClientId=self.cid))
        base = np.array(self.p.getBasePositionAndOrientation(body, physicsClientId=self.cid)[0])
        self.p.removeBody(body, physicsClientId=self.cid)
        return lo[:2] - base[:2], hi[:2] - base[:2]

    def build(self, scene: Scene) -> list[tuple[int, ...]]:
        """Create the scene's bodies (item order) and pose the arm; returns each item's body ids."""
        bodies = []
        for item in scene.items:
            if item.parts:
                bodies.append(self._build_compound(item))
                continue
            if item.primitives:
                bodies.append(self._build_limbed(item))
                continue
            cls = identity(item.kind, item.name)
            rgb = item.rgb if cls.shape != "mesh" else None
            body = create_body(self.world.sim, cls, item.size, cls.mass_kg[0], rgb, item.xy, self.belt_top_m,
                               item.yaw_rad)
            self.mesh_loads += cls.shape == "mesh" and item.kind != "generic"  # blobs carry no texture
            if item.lying:  # on its side: axis horizontal, along the yawed local y
                quat = self.p.getQuaternionFromEuler([math.pi / 2, 0.0, item.yaw_rad])
                centre = [item.xy[0], item.xy[1], self.belt_top_m + item.size[0]]
                self.p.resetBasePositionAndOrientation(body, centre, quat, physicsClientId=self.cid)
            if item.tint and item.rgb is not None:
                self.p.changeVisualShape(body, -1, rgbaColor=[*item.rgb, 1.0], physicsClientId=self.cid)
            bodies.append((body,))
        self.p.changeVisualShape(self.world.conveyor.body, -1, rgbaColor=[*scene.belt_rgb, 1.0],
                                 physicsClientId=self.cid)
        self._pose_arm(scene)
        return bodies

    def _build_compound(self, item: Item) -> tuple[int, ...]:
        c, s = math.cos(item.yaw_rad), math.sin(item.yaw_rad)
        parts = []
        for name, scale, dx, dy, yaw in item.parts:
            cls = identity("generic", name)
            xy = (item.xy[0] + c * dx - s * dy, item.xy[1] + s * dx + c * dy)
            body = create_body(self.world.sim, cls, (scale,), cls.mass_kg[0], None, xy, self.belt_top_m,
                               item.yaw_rad + yaw)
            self.p.changeVisualShape(body, -1, rgbaColor=[*item.rgb, 1.0], physicsClientId=self.cid)
            parts.append(body)
        return tuple(parts)

    def _build_limbed(self, item: Item) -> tuple[int, ...]:
        """A limbed object's primitives as static bodies (frames are rendered, not simulated)."""
        p, cid = self.p, self.cid
        turn = p.getQuaternionFromEuler([0.0, 0.0, item.yaw_rad])
        rgba = [*item.rgb, 1.0]
        parts = []
        for part in item.primitives:
            if part.shape == "box":
                vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[v / 2 for v in part.size], rgbaColor=rgba,
                                          physicsClientId=cid)
            elif part.shape == "sphere":
                vis = p.createVisualShape(p.GEOM_SPHERE, radius=part.size[0], rgbaColor=rgba, physicsClientId=cid)
            else:
                geom = p.GEOM_CYLINDER if part.shape == "cylinder" else p.GEOM_CAPSULE
                vis = p.createVisualShape(geom, radius=part.size[0], length=part.size[1], rgbaColor=rgba,
                                          physicsClientId=cid)
            position, orientation = p.multiplyTransforms([item.xy[0], item.xy[1], self.belt_top_m], turn,
                                                         part.position, part.quat)
            parts.append(p.createMultiBody(0.0, -1, vis, position, orientation, physicsClientId=cid))
        return tuple(parts)

    def _pose_arm(self, scene: Scene) -> None:
        from app.ik import ProductionSolver
        from app.sim.arm import top_down_pose

        world = self.world
        q = np.asarray(world.config.arm.home_q, dtype=float)
        if scene.arm_target is not None:
            point, yaw = scene.arm_target
            point = (point[0], point[1], self.belt_top_m + point[2])
            solver = ProductionSolver(world.chain, rng=np.random.default_rng(scene.index))
            result = solver.solve(top_down_pose(point, yaw), q)
            if result.success and world.arm_clearance(result.q) > 0.02:
                q = result.q
        world.arm.reset(q)
        world.gripper.reset(scene.gripper_fraction * world.gripper.travel_m)

    def render(self, T_base_cam: np.ndarray, light_direction) -> tuple[np.ndarray, np.ndarray]:
        """rgb (H, W, 3) uint8 and segmentation (H, W) int32 from ``T_base_cam`` (OpenCV axes)."""
        from app.sim.client import native_stdout_silenced

        c = self.world.config.camera
        flag = self.p.ER_BULLET_HARDWARE_OPENGL if self.world.renderer == "egl" else self.p.ER_TINY_RENDERER
        with native_stdout_silenced():  # the EGL plugin prints its vendor string on every frame
            _, _, rgba, _, seg = self.p.getCameraImage(
                c.width_px, c.height_px, pinhole.view_matrix_gl(T_base_cam), self._projection, renderer=flag,
                lightDirection=list(light_direction), shadow=0, physicsClientId=self.cid)
        H, W = c.height_px, c.width_px
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(H, W, 4)[..., :3].copy()
        return rgb, np.asarray(seg, dtype=np.int32).reshape(H, W)

    def clear(self, bodies: list[tuple[int, ...]]) -> None:
        for group in bodies:
            for body in group:
                self.world.remove(body)

    def frame(self, scene: Scene, rng: np.random.Generator) -> RenderedFrame:
        """Build, render, post-process and clear one scene."""
        bodies = self.build(scene)
        try:
            start = time.perf_counter()
            rgb, seg = self.render(scene.T_base_cam, scene.light_direction)
            render_s = time.perf_counter() - start
        finally:
            self.clear(bodies)
        instances = tuple(Instance(g[0], item.kind, item.name, np.isin(seg, g), g)
                          for g, item in zip(bodies, scene.items))
        objects = [i for i in instances if i.kind != "distractor"]
        if len(objects) >= BLANK_FRAME_OBJECTS and not any(i.area_px for i in objects):
            raise RuntimeError(f"frame {scene.index}: none of its {len(objects)} objects was drawn; the renderer "
                               f"stopped drawing new bodies after {self.mesh_loads} mesh loads")
        return RenderedFrame(scene, photometric(rgb, scene, rng), seg, instances, render_s)


def render_frame(stage: CellStage, seed: int, index: int, split: str, classes: tuple[str, ...],
                 randomisation: Randomisation = Randomisation(), generic: bool = False) -> RenderedFrame:
    """Frame ``index`` of a dataset with ``seed`` (its split decides whether held-out or generic objects appear)."""
    rng = frame_rng(seed, index)
    scene = draw_scene(rng, index, split, classes, stage.zone, stage.T_base_cam, stage.mesh_bounds, randomisation,
                       generic)
    return stage.frame(scene, rng)


# -- the command ----------------------------------------------------------------------------


def _prepare_out(out: Path, overwrite: bool) -> None:
    existing = [out / name for name in (DATASET_FILE, *SPLITS) if (out / name).exists()]
    if existing and not overwrite:
        raise ValueError(f"out: {out} already holds a dataset ({', '.join(p.name for p in existing)}); "
                         "pass --overwrite to replace it or choose another directory")
    for path in existing:
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()
    out.mkdir(parents=True, exist_ok=True)


def generate_dataset(config: DatasetConfig) -> dict:
    """Render and write the dataset; returns a summary (counts, frames/s) that is not written to disk."""
    from tqdm import tqdm

    from app.sim.world import World

    out = Path(config.out)
    _prepare_out(out, config.overwrite)
    sizes = config.split_sizes()
    bounds = np.cumsum([sizes[s] for s in SPLITS])
    heldout_names = tuple(HELDOUT_IDENTITIES)
    writers = {s: SplitWriter(out, s, config.model_classes, heldout_names) for s in SPLITS}
    counts = {s: {"frames": 0, "objects": 0, "heldout": 0, "generic": 0, "dropped_small": 0} for s in SPLITS}
    cell = CellConfig(camera=config.camera(), classes=config.classes)
    render_s = 0.0
    worlds = 0
    world = stage = None
    max_meshes = config.randomisation.objects[1]
    try:
        start = time.perf_counter()
        for k in tqdm(range(config.images), desc="dataset", unit="frame", disable=not config.progress,
                      file=sys.stderr):
            if stage is None or stage.mesh_loads + max_meshes > config.mesh_loads_per_world:
                if world is not None:
                    world.close()
                world = World(cell, rng=np.random.default_rng(config.seed))
                stage = CellStage(world, randomisation=config.randomisation)
                stage.render(stage.T_base_cam, (0.0, 0.0, 1.0))  # the renderer's one-off set-up
                worlds += 1
            split = SPLITS[int(np.searchsorted(bounds, k, side="right"))]
            frame = render_frame(stage, config.seed, k, split, config.classes, config.randomisation, config.generic)
            render_s += frame.render_s
            keep = frame.annotated()
            image_id = writers[split].add(frame.rgb, [i.mask for i in keep],
                                          [GENERIC_CLASS if i.kind == "generic" else i.name for i in keep],
                                          [i.kind == "heldout" for i in keep])
            writers[split].images[image_id].update({
                "frame": k, "T_base_cam": np.round(frame.scene.T_base_cam, 9).tolist(),
                "light_direction": [round(v, 9) for v in frame.scene.light_direction],
                "arm_target": frame.scene.arm_target is not None})
            c = counts[split]
            c["frames"] += 1
            c["objects"] += len(keep)
            c["heldout"] += sum(i.kind == "heldout" for i in keep)
            c["generic"] += sum(i.kind == "generic" for i in keep)
            c["dropped_small"] += sum(i.kind != "distractor" and 0 < i.area_px < MIN_VISIBLE_PX
                                      for i in frame.instances)
        wall_s = time.perf_counter() - start
        renderer, K, T_nominal = world.renderer, stage.K, stage.T_base_cam
    finally:
        if world is not None:
            world.close()
    for writer in writers.values():
        writer.close()
    cam = cell.camera
    write_dataset_json(
        out, config.model_classes, sizes, heldout_names, generator="pipelines.dataset (graspdemo dataset)",
        seed=config.seed, image_size_hw=[cam.height_px, cam.width_px], min_visible_px=MIN_VISIBLE_PX,
        camera={"width_px": cam.width_px, "height_px": cam.height_px, "fovy_deg": cam.fovy_deg,
                "near_m": cam.near_m, "far_m": cam.far_m, "renderer": renderer, "K": np.round(K, 9).tolist(),
                "T_base_cam_nominal": np.round(T_nominal, 9).tolist()},
        identities={
            "seen": {n: _describe(object_class(n)) for n in config.classes},
            "heldout": {n: _describe(c) for n, c in HELDOUT_IDENTITIES.items()},
            "heldout_rule": "mug, lego and teddy meshes appear only in the test split (flagged heldout)",
            "distractors": {n: _describe(c) for n, c in DISTRACTORS.items()},
            "distractor_rule": "never annotated (background)",
            **({"generic": {"class": GENERIC_CLASS, "urdf": "pybullet_data/random_urdfs/000..999",
                            "largest_side_m": [0.04, 0.10], "colour": "uniform 0.03..1 per channel"},
                "generic_rule": "train and val frames only, annotated as class 'other'"} if config.generic else {}),
        },
        randomisation=config.randomisation.as_json(), counts=counts)
    return {"out": str(out), "images": config.images, "splits": sizes, "counts": counts, "renderer": renderer,
            "image_size_hw": [cam.height_px, cam.width_px], "seed": config.seed, "wall_s": wall_s, "worlds": worlds,
            "frames_per_s": config.images / wall_s if wall_s > 0 else float("nan"),
            "render_frames_per_s": config.images / render_s if render_s > 0 else float("nan")}


def _describe(cls: ObjectClass) -> dict:
    d = {"shape": cls.shape, "size_low": list(cls.size_low), "size_high": list(cls.size_high)}
    if cls.urdf is not None:
        d["urdf"] = f"pybullet_data/{cls.urdf}"
    if cls.rgb_low is not None:
        d["rgb_low"], d["rgb_high"] = list(cls.rgb_low), list(cls.rgb_high)
    return d
