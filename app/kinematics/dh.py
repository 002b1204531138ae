"""Standard Denavit-Hartenberg tables: loading, link matrices and their derivatives.

A link matrix is T(theta, d, a, alpha) = Rz(theta) Tz(d) Tx(a) Rx(alpha); angles in [rad],
lengths in [m]. The paper's Table-1 adds a fixed first row bT0 and stores each joint's offset
in the theta column, so joint i contributes T(offset_i + q_i, d_i, a_i, alpha_i).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class DHJoint:
    name: str
    theta_offset: float  # [rad]
    d: float  # [m]
    a: float  # [m]
    alpha: float  # [rad]
    lower: float  # [rad]
    upper: float  # [rad]
    velocity: float  # [rad/s]
    effort: float  # [N m]
    link_mass: float  # [kg]


@dataclass(frozen=True)
class DHTable:
    """A revolute serial arm in standard DH form with a fixed base row (bT0)."""

    name: str
    description: str
    base: tuple[float, float, float, float]  # theta [rad], d [m], a [m], alpha [rad]
    joints: tuple[DHJoint, ...]

    @property
    def dof(self) -> int:
        return len(self.joints)


_BASE_KEYS = {"theta_deg", "d_m", "a_m", "alpha_deg"}
_JOINT_KEYS = {
    "name", "theta_offset_deg", "d_m", "a_m", "alpha_deg", "lower_deg", "upper_deg",
    "velocity_deg_s", "effort_nm", "link_mass_kg",
}


def _check_keys(section: dict, valid: set[str], where: str) -> None:
    unknown = set(section) - valid
    missing = valid - set(section)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {sorted(unknown)}; valid keys are {sorted(valid)}")
    if missing:
        raise ValueError(f"{where}: missing key(s) {sorted(missing)}")
    for key, value in section.items():
        if key != "name" and not (isinstance(value, int | float) and math.isfinite(value)):
            raise ValueError(f"{where}.{key}: expected a finite number, got {value!r}")


def load_dh_table(path: str | Path) -> DHTable:
    """Read a DH table from TOML (see assets/robots/irb4600.toml for the format)."""
    path = Path(path)
    with path.open("rb") as fh:
        data = tomllib.load(fh)
    for key in ("name", "base", "joints"):
        if key not in data:
            raise ValueError(f"{path.name}: missing top-level key {key!r}")
    _check_keys(data["base"], _BASE_KEYS, f"{path.name}: base")
    b = data["base"]
    base = (math.radians(b["theta_deg"]), b["d_m"], b["a_m"], math.radians(b["alpha_deg"]))
    joints = []
    for i, j in enumerate(data["joints"]):
        _check_keys(j, _JOINT_KEYS, f"{path.name}: joints[{i}]")
        if j["lower_deg"] >= j["upper_deg"]:
            raise ValueError(f"{path.name}: joints[{i}]: lower_deg must be < upper_deg")
        joints.append(DHJoint(
            name=str(j["name"]), theta_offset=math.radians(j["theta_offset_deg"]), d=float(j["d_m"]),
            a=float(j["a_m"]), alpha=math.radians(j["alpha_deg"]), lower=math.radians(j["lower_deg"]),
            upper=math.radians(j["upper_deg"]), velocity=math.radians(j["velocity_deg_s"]),
            effort=float(j["effort_nm"]), link_mass=float(j["link_mass_kg"]),
        ))
    return DHTable(str(data["name"]), str(data.get("description", "")), base, tuple(joints))


def dh_matrix(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Rz(theta) Tz(d) Tx(a) Rx(alpha) as a (4, 4) array."""
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array([
        [ct, -st * ca, st * sa, a * ct],
        [st, ct * ca, -ct * sa, a * st],
        [0.0, sa, ca, d],
        [0.0, 0.0, 0.0, 1.0],
    ])


def dh_matrix_derivative(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """d/dtheta of :func:`dh_matrix` (the paper's derivative matrix, eqs. 42-43)."""
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array([
        [-st, -ct * ca, ct * sa, -a * st],
        [ct, -st * ca, st * sa, a * ct],
        [0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0],
    ])


def dh_link_matrices(table: DHTable, q) -> list[np.ndarray]:
    """[bT0, 0T1(q0), ..., (n-1)Tn(q_{n-1})] for joint values q [rad]."""
    mats = [dh_matrix(*table.base)]
    for j, qi in zip(table.joints, q):
        mats.append(dh_matrix(j.theta_offset + qi, j.d, j.a, j.alpha))
    return mats


def dh_forward(table: DHTable, q) -> np.ndarray:
    """bTn(q): the product of the link matrices (eq. 39's left side), (4, 4)."""
    T = np.eye(4)
    for M in dh_link_matrices(table, q):
        T = T @ M
    return T
