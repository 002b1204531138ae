"""Pure-numpy kinematics: DH tables, serial chains from DH or URDF, FK and Jacobians."""

from app.kinematics.chain import PRISMATIC, REVOLUTE, Chain, chain_from_dh
from app.kinematics.dh import DHTable, dh_forward, load_dh_table
from app.kinematics.robots import ROBOT_NAMES, load_robot, robot_urdf
from app.kinematics.urdf import chain_from_urdf

__all__ = [
    "PRISMATIC", "REVOLUTE", "Chain", "chain_from_dh", "DHTable", "dh_forward", "load_dh_table",
    "ROBOT_NAMES", "load_robot", "robot_urdf", "chain_from_urdf",
]
