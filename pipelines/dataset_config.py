"""`graspdemo dataset`'s settings: what varies from frame to frame (:class:`Randomisation`) and
the run (:class:`DatasetConfig`), validated on construction."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from app.sim.config import CameraConfig, CellConfig
from app.sim.objects import OBJECT_CLASSES, object_class
from pipelines.dataset_catalogue import DISTRACTORS, GENERIC_CLASS, HELDOUT_IDENTITIES

MESH_LOADS_PER_WORLD = 250  # below the ~300 textured meshes after which EGL draws nothing new
SPLIT_FRACTIONS = {"val": 0.1, "test": 0.1}  # train takes the rest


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


