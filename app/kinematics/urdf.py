"""Serial chains read from any URDF file (xml only: no simulator import).

The chain runs from ``base_link`` to ``tip_link``; fixed joints are folded into the fixed
transforms; revolute, continuous and prismatic joints are kept. Continuous joints, and
revolute or prismatic joints without a ``<limit>`` element, are unbounded: their limits are
+-inf (see :meth:`Chain.sampling_limits` for how they are sampled and seeded).

Every problem with the file is a ValueError that names the file and the element: unparsable
XML, a link or joint without a name, a joint whose parent or child is missing or unknown, a
link with two parent joints, joints that form a loop, non-finite or malformed numbers, lower
limit above upper, a zero axis, and a chain without a movable joint.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from app.kinematics.chain import PRISMATIC, REVOLUTE, Chain
from app.spatial import make_transform, rpy_to_matrix

_MOVABLE = {"revolute": REVOLUTE, "continuous": REVOLUTE, "prismatic": PRISMATIC}
_SUPPORTED = ("fixed", *_MOVABLE)


def _floats(text: str | None, count: int, default: list[float], where: str) -> np.ndarray:
    if text is None:
        return np.array(default, dtype=float)
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        raise ValueError(f"{where}: expected {count} numbers, got {text!r}") from None
    if len(values) != count:
        raise ValueError(f"{where}: expected {count} numbers, got {text!r}")
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"{where}: non-finite value in {text!r}")
    return np.array(values)


def _number(element, key: str, default: float, where: str, finite: bool = True) -> float:
    text = element.get(key)
    if text is None:
        return default
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{where} {key}: expected a number, got {text!r}") from None
    if math.isnan(value) or (finite and not math.isfinite(value)):
        raise ValueError(f"{where} {key}: expected a finite number, got {text!r}")
    return value


def _parse(path: Path) -> ET.Element:
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ValueError(f"urdf {path}: not valid XML ({exc})") from None
    except OSError as exc:
        raise ValueError(f"urdf {path}: cannot read ({exc.strerror or exc})") from None
    if root.tag != "robot":
        raise ValueError(f"urdf {path}: the root element is <{root.tag}>, expected <robot>")
    return root


def _link_ref(joint, role: str, where: str) -> str:
    el = joint.find(role)
    name = el.get("link") if el is not None else None
    if not name:
        raise ValueError(f"{where}: missing <{role} link=\"...\"/>")
    return name


def _path_joints(root, links: set[str], base_link: str, tip_link: str, where: str) -> list:
    """The joints from ``base_link`` down to ``tip_link``, in order; ValueError if there is no such path."""
    parent_joint = {}
    for joint in root.findall("joint"):
        jname = joint.get("name")
        if not jname:
            raise ValueError(f"{where}: a <joint> has no name")
        jwhere = f"{where}: joint {jname!r}"
        child, parent = _link_ref(joint, "child", jwhere), _link_ref(joint, "parent", jwhere)
        for role, link in (("child", child), ("parent", parent)):
            if link not in links:
                raise ValueError(f"{jwhere}: {role} link {link!r} is not a <link> of the file")
        if child in parent_joint:
            other = parent_joint[child].get("name")
            raise ValueError(f"{where}: link {child!r} is the child of two joints, {other!r} and {jname!r}")
        parent_joint[child] = joint

    path_joints = []
    link = tip_link
    seen = {link}
    while link != base_link:  # bounded: every step visits a new link, or raises
        if link not in parent_joint:
            raise ValueError(f"{where}: tip link {tip_link!r} is not below base link {base_link!r}")
        joint = parent_joint[link]
        path_joints.append(joint)
        link = joint.find("parent").get("link")
        if link in seen:
            raise ValueError(f"{where}: joints form a loop through link {link!r} (a URDF must be a tree)")
        seen.add(link)
    path_joints.reverse()
    return path_joints


def chain_from_urdf(path: str | Path, base_link: str, tip_link: str, name: str | None = None) -> Chain:
    """Build the :class:`Chain` from ``base_link`` to ``tip_link`` of the URDF at ``path``."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"urdf {path}: file not found" if not path.exists() else f"urdf {path}: not a file")
    root = _parse(path)
    where = f"urdf {path.name}"
    links = set()
    for link in root.findall("link"):
        if not link.get("name"):
            raise ValueError(f"{where}: a <link> has no name")
        links.add(link.get("name"))
    for role, link in (("base link", base_link), ("tip link", tip_link)):
        if link not in links:
            raise ValueError(f"{where}: unknown {role} {link!r}; links are {sorted(links)}")
    if base_link == tip_link:
        raise ValueError(f"{where}: base link and tip link are both {base_link!r}; a chain needs a movable joint")
    path_joints = _path_joints(root, links, base_link, tip_link, where)

    fixed, names, types, axes, lower, upper, velocity = [], [], [], [], [], [], []
    acc = np.eye(4)
    for joint in path_joints:
        jname, jtype = joint.get("name"), joint.get("type")
        jwhere = f"{where}: joint {jname!r}"
        if jtype not in _SUPPORTED:
            raise ValueError(f"{jwhere} has type {jtype!r}; supported are {', '.join(_SUPPORTED)}")
        origin = joint.find("origin")
        xyz = _floats(origin.get("xyz") if origin is not None else None, 3, [0, 0, 0], f"{jwhere} origin xyz")
        rpy = _floats(origin.get("rpy") if origin is not None else None, 3, [0, 0, 0], f"{jwhere} origin rpy")
        acc = acc @ make_transform(rpy_to_matrix(rpy), xyz)
        if jtype == "fixed":
            continue
        axis_el = joint.find("axis")
        axis = _floats(axis_el.get("xyz") if axis_el is not None else None, 3, [1, 0, 0], f"{jwhere} axis xyz")
        norm = np.linalg.norm(axis)
        if not norm > 1e-12:
            raise ValueError(f"{jwhere} has a zero axis")
        limit = joint.find("limit")
        if jtype == "continuous" or limit is None:
            lo, hi = -np.inf, np.inf
        else:
            lo = _number(limit, "lower", 0.0, f"{jwhere} limit")
            hi = _number(limit, "upper", 0.0, f"{jwhere} limit")
            if lo > hi:
                raise ValueError(f"{jwhere} limit: lower {lo:g} is above upper {hi:g}")
        vel = _number(limit, "velocity", np.inf, f"{jwhere} limit", finite=False) if limit is not None else np.inf
        if vel < 0:
            raise ValueError(f"{jwhere} limit velocity: expected >= 0, got {vel:g}")
        fixed.append(acc)
        acc = np.eye(4)
        names.append(jname)
        types.append(_MOVABLE[jtype])
        axes.append(axis / norm)
        lower.append(lo)
        upper.append(hi)
        velocity.append(vel)
    fixed.append(acc)
    if not names:
        raise ValueError(f"{where}: the chain {base_link!r} -> {tip_link!r} has no movable joint (all fixed)")
    return Chain(
        name=name or path.stem, base_link=base_link, tip_link=tip_link, joint_names=tuple(names),
        joint_types=np.array(types, dtype=np.int64), axes=np.array(axes).reshape(-1, 3),
        fixed=np.array(fixed), lower=np.array(lower), upper=np.array(upper), velocity=np.array(velocity),
    )
