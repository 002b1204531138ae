"""What a training frame holds, drawn from the frame's own generator (pure: no simulator).

:class:`Scene` lists the items (objects, held-out and generic objects, distractors), the arm's
pose, the camera's jittered pose, the light and the photometric changes; :func:`draw_scene` draws
one for frame ``index``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.sim.objects import ObjectClass
from pipelines.dataset_catalogue import DISTRACTORS, HELDOUT_IDENTITIES, blob_extent, identity, usable_blobs
from pipelines.dataset_config import Randomisation
from pipelines.generic_objects import Part, compound, limbed
from pipelines.placement import Layout, PickZone, circle_footprint, rectangle_footprint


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
                name, (parts, local), primitives = "compound", compound(rng, r), ()
            else:
                name, parts, (primitives, local) = "limbed", (), limbed(rng, r)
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
