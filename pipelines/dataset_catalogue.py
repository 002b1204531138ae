"""What the training frames hold besides the cell's classes: held-out identities (test split only),
the generic ``random_urdfs`` blobs (class ``other``) and the distractors (never annotated).
See pipelines/dataset.py for what each means for the metrics."""

from __future__ import annotations

import functools

import numpy as np

from app.sim.objects import OBJECT_CLASSES, ObjectClass, object_class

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




def identity(kind: str, name: str) -> ObjectClass:
    """The ObjectClass behind an Item's kind and name."""
    if kind == "object":
        return object_class(name)
    if kind == "heldout":
        return HELDOUT_IDENTITIES[name]
    if kind == "generic":
        return blob_class(int(name[4:]))
    return DISTRACTORS[name]


