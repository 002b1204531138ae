"""Procedural generic objects for the training frames: compounds of blobs and limbed bodies
(a cylinder, box or sphere body with handles, limbs and knobs), drawn from a frame's generator. Pure numpy."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipelines.dataset_catalogue import blob_extent, usable_blobs
from pipelines.dataset_config import Randomisation
from pipelines.placement import circle_footprint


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



def compound(rng: np.random.Generator, r: Randomisation):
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


def limbed(rng: np.random.Generator, r: Randomisation):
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
