"""Named robots: the IRB 4600 from its DH file, and the 7-DOF arms that ship in pybullet_data."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from app.kinematics.chain import Chain, chain_from_dh
from app.kinematics.dh import DHTable, load_dh_table
from app.kinematics.urdf import chain_from_urdf
from app.paths import ROBOTS, URDF

IRB4600_DH = ROBOTS / "irb4600.toml"
IRB4600_URDF = URDF / "irb4600.urdf"


def pybullet_data_path() -> Path:
    import pybullet_data  # a data-only package: it does not import the simulator

    return Path(pybullet_data.getDataPath())


# name -> (URDF relative to pybullet_data, base link, tip link)
PYBULLET_ARMS = {
    "kuka_iiwa": ("kuka_iiwa/model.urdf", "lbr_iiwa_link_0", "lbr_iiwa_link_7"),
    "franka_panda": ("franka_panda/panda.urdf", "panda_link0", "panda_link8"),
}
ROBOT_NAMES = ("irb4600", *PYBULLET_ARMS)


@lru_cache(maxsize=1)
def irb4600_dh() -> DHTable:
    return load_dh_table(IRB4600_DH)


def robot_urdf(name: str) -> tuple[Path, str, str]:
    """(URDF path, base link, tip link) of a named robot."""
    if name == "irb4600":
        return IRB4600_URDF, "base_link", "flange"
    if name in PYBULLET_ARMS:
        rel, base, tip = PYBULLET_ARMS[name]
        return pybullet_data_path() / rel, base, tip
    raise ValueError(f"robot: unknown name {name!r}; valid names are {list(ROBOT_NAMES)}")


def load_robot(name: str) -> Chain:
    """The kinematic chain of a named robot (the IRB 4600 comes from its DH table)."""
    if name == "irb4600":
        return chain_from_dh(irb4600_dh())
    path, base, tip = robot_urdf(name)
    return chain_from_urdf(path, base, tip, name=name)
