"""The calibration sphere on the tool flange, tool0 (the paper's Figure 3).

The sphere is a drawn, collision-free body that the world re-places on the tool flange after every
physics step: T_base_sphere = T_base_tool0 (from PyBullet's link state) · Tz(offset). That makes
it rigid on the tool flange by construction (a fixed constraint would let it sag under its own weight
by an amount that depends on the solver), and it can touch nothing. Its mesh is a fine icosphere
(see app/sim/icosphere.py): PyBullet's own sphere is faceted enough to bias a depth fit by mm.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from app.sim.client import BulletClient
from app.sim.config import SphereToolConfig
from app.sim.icosphere import sphere_mesh, write_obj


class SphereTool:
    """A sphere of known radius at a known offset along the tool flange's z axis (the gripper's axis)."""

    def __init__(self, sim: BulletClient, robot: int, tool_link: int, config: SphereToolConfig):
        self.sim = sim
        self.robot = robot
        self.tool_link = tool_link
        self.config = config
        self.T_tool_sphere = np.eye(4)
        self.T_tool_sphere[2, 3] = config.offset_m
        self._mesh_dir = tempfile.TemporaryDirectory(prefix="graspdemo_sphere_")
        path = Path(self._mesh_dir.name) / "sphere.obj"
        write_obj(path, *sphere_mesh(config.radius_m, config.mesh_level))
        p = sim.p
        vis = p.createVisualShape(p.GEOM_MESH, fileName=str(path), rgbaColor=[*config.rgb, 1.0],
                                  specularColor=[0.0, 0.0, 0.0], physicsClientId=sim.id)
        self.body = p.createMultiBody(0.0, -1, vis, [0, 0, 0], physicsClientId=sim.id)
        self.follow()

    def centre_base(self) -> np.ndarray:
        """The sphere's true centre (3,) [m] in the base frame, from PyBullet's tool-flange pose."""
        return (self.sim.link_pose(self.robot, self.tool_link) @ self.T_tool_sphere)[:3, 3]

    def follow(self) -> None:
        """Re-place the sphere on the tool flange (called by the world after every step)."""
        centre = self.centre_base()
        self.sim.p.resetBasePositionAndOrientation(self.body, centre.tolist(), [0, 0, 0, 1],
                                                   physicsClientId=self.sim.id)

    def close(self) -> None:
        self._mesh_dir.cleanup()
