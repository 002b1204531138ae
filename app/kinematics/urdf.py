"""Serial chains read from any URDF file (xml only: no simulator import).

The chain runs from ``base_link`` to ``tip_link``; fixed joints are folded into the fixed
transforms; revolute, continuous and prismatic joints are kept. Continuous joints get
infinite limits.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from app.kinematics.chain import PRISMATIC, REVOLUTE, Chain
from app.spatial import make_transform, rpy_to_matrix

_MOVABLE = {"revolute": REVOLUTE, "continuous": REVOLUTE, "prismatic": PRISMATIC}


def _floats(text: str | None, count: int, default: list[float], where: str) -> np.ndarray:
    if text is None:
        return np.array(default, dtype=float)
    try:
        values = [float(v) for v in text.split()]
    except ValueError as exc:
        raise ValueError(f"{where}: expected {count} numbers, got {text!r}") from exc
    if len(values) != count:
        raise ValueError(f"{where}: expected {count} numbers, got {text!r}")
    return np.array(values)


def chain_from_urdf(path: str | Path, base_link: str, tip_link: str, name: str | None = None) -> Chain:
    """Build the :class:`Chain` from ``base_link`` to ``tip_link`` of the URDF at ``path``."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"urdf: file not found: {path}")
    root = ET.parse(path).getroot()
    links = {link.get("name") for link in root.findall("link")}
    for role, link in (("base link", base_link), ("tip link", tip_link)):
        if link not in links:
            raise ValueError(f"urdf {path.name}: unknown {role} {link!r}; links are {sorted(links)}")
    parent_joint = {}
    for joint in root.findall("joint"):
        parent_joint[joint.find("child").get("link")] = joint

    # Walk up from the tip to the base.
    path_joints = []
    link = tip_link
    while link != base_link:
        if link not in parent_joint:
            raise ValueError(f"urdf {path.name}: {tip_link!r} is not below {base_link!r}")
        joint = parent_joint[link]
        path_joints.append(joint)
        link = joint.find("parent").get("link")
    path_joints.reverse()

    fixed, names, types, axes, lower, upper, velocity = [], [], [], [], [], [], []
    acc = np.eye(4)
    for joint in path_joints:
        jname, jtype = joint.get("name"), joint.get("type")
        origin = joint.find("origin")
        xyz = _floats(origin.get("xyz") if origin is not None else None, 3, [0, 0, 0], f"joint {jname} origin xyz")
        rpy = _floats(origin.get("rpy") if origin is not None else None, 3, [0, 0, 0], f"joint {jname} origin rpy")
        acc = acc @ make_transform(rpy_to_matrix(rpy), xyz)
        if jtype == "fixed":
            continue
        if jtype not in _MOVABLE:
            raise ValueError(f"urdf {path.name}: joint {jname!r} has type {jtype!r}; "
                             f"supported are fixed, {', '.join(_MOVABLE)}")
        axis_el = joint.find("axis")
        axis = _floats(axis_el.get("xyz") if axis_el is not None else None, 3, [1, 0, 0], f"joint {jname} axis")
        norm = np.linalg.norm(axis)
        if norm == 0.0:
            raise ValueError(f"urdf {path.name}: joint {jname!r} has a zero axis")
        limit = joint.find("limit")
        if jtype == "continuous" or limit is None:
            lo, hi = -np.inf, np.inf
        else:
            lo, hi = float(limit.get("lower", 0.0)), float(limit.get("upper", 0.0))
        vel = float(limit.get("velocity", np.inf)) if limit is not None else np.inf
        fixed.append(acc)
        acc = np.eye(4)
        names.append(jname)
        types.append(_MOVABLE[jtype])
        axes.append(axis / norm)
        lower.append(lo)
        upper.append(hi)
        velocity.append(vel)
    fixed.append(acc)
    return Chain(
        name=name or path.stem, base_link=base_link, tip_link=tip_link, joint_names=tuple(names),
        joint_types=np.array(types, dtype=np.int64), axes=np.array(axes).reshape(-1, 3),
        fixed=np.array(fixed), lower=np.array(lower), upper=np.array(upper), velocity=np.array(velocity),
    )
