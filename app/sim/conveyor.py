"""The conveyor belt: a static box that carries whatever rests on it at the belt speed.

PyBullet exposes no moving-surface contact, so the belt is emulated the way most PyBullet cells
do it: the belt's top has zero friction, and before every physics step each body touching it
gets its horizontal velocity set to the belt velocity (its vertical velocity and its tipping are
left to the physics, its spin about the vertical is stopped as a real belt's friction would).
A frictionless top means the step itself does not slow the object down, so it travels at the
set speed exactly. Only the world's objects are carried (never the robot: its fixed base would
move if its velocity were set), and objects that also touch the robot (being grasped) are left
alone: the gripper, not the belt, moves them.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from app.sim.client import BulletClient
from app.sim.config import BeltConfig

BELT_RGBA = (0.16, 0.17, 0.18, 1.0)
FRAME_RGBA = (0.55, 0.57, 0.6, 1.0)


class Conveyor:
    """The belt body and its per-step velocity rule."""

    def __init__(self, sim: BulletClient, config: BeltConfig):
        self.sim = sim
        self.config = config
        self.speed_mps = config.speed_mps
        yaw = math.radians(config.yaw_deg)
        self.direction = np.array([math.cos(yaw), math.sin(yaw), 0.0])  # travel direction, base frame
        self.lateral = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
        p = sim.p
        half = [config.length_m / 2, config.width_m / 2, config.thickness_m / 2]
        centre = [config.centre_xy_m[0], config.centre_xy_m[1], config.top_height_m - config.thickness_m / 2]
        quat = p.getQuaternionFromEuler([0.0, 0.0, yaw])
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=sim.id)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=BELT_RGBA, physicsClientId=sim.id)
        leg_h = config.top_height_m - config.thickness_m
        leg_half = [0.03, 0.03, leg_h / 2]
        leg_vis = p.createVisualShape(p.GEOM_BOX, halfExtents=leg_half, rgbaColor=FRAME_RGBA, physicsClientId=sim.id)
        leg_z = -config.thickness_m / 2 - leg_h / 2
        legs = [(sx * (config.length_m / 2 - 0.1), sy * (config.width_m / 2 - 0.05), leg_z)
                for sx in (-1, 0, 1) for sy in (-1, 1)]
        self.body = p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
                                      basePosition=centre, baseOrientation=quat, physicsClientId=sim.id)
        # The legs are drawn, not simulated (a separate collision-free body: a belt multibody with
        # links would put every object it carries into the multibody solver).
        self.legs = p.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=-1, basePosition=centre,
            baseOrientation=quat, linkMasses=[0.0] * len(legs), linkCollisionShapeIndices=[-1] * len(legs),
            linkVisualShapeIndices=[leg_vis] * len(legs), linkPositions=legs,
            linkOrientations=[[0, 0, 0, 1]] * len(legs), linkInertialFramePositions=[[0, 0, 0]] * len(legs),
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * len(legs), linkParentIndices=[0] * len(legs),
            linkJointTypes=[p.JOINT_FIXED] * len(legs), linkJointAxis=[[0, 0, 1]] * len(legs),
            physicsClientId=sim.id)
        p.changeDynamics(self.body, -1, lateralFriction=0.0, spinningFriction=0.0, rollingFriction=0.0,
                         physicsClientId=sim.id)
        self.centre = np.array(centre[:2] + [config.top_height_m])

    def point(self, along_m: float, across_m: float = 0.0, above_m: float = 0.0) -> np.ndarray:
        """A point (3,) [m] on the belt: ``along_m`` downstream of its centre, ``across_m`` to its left."""
        return self.centre + along_m * self.direction + across_m * self.lateral + np.array([0.0, 0.0, above_m])

    @functools.cached_property
    def spawn_point(self) -> np.ndarray:
        return _frozen(self.point(-self.config.length_m / 2 + self.config.spawn_offset_m))

    @functools.cached_property
    def pick_point(self) -> np.ndarray:
        return _frozen(self.point(self.config.pick_offset_m))

    def over(self, point, margin_m: float = 0.0) -> bool:
        """Whether ``point`` (3,) [m] lies above the belt's footprint grown by ``margin_m`` on every side."""
        x, y = float(point[0]) - self.centre[0], float(point[1]) - self.centre[1]
        d, lat, c = self.direction, self.lateral, self.config
        return (abs(x * lat[0] + y * lat[1]) <= c.width_m / 2 + margin_m
                and abs(x * d[0] + y * d[1]) <= c.length_m / 2 + margin_m)

    def carried_bodies(self) -> list[int]:
        """Bodies touching the belt's top, in id order (deterministic)."""
        contacts = self.sim.p.getContactPoints(bodyA=self.body, physicsClientId=self.sim.id)
        return sorted({c[2] for c in contacts if c[2] != self.body})

    def update(self, carriable: set[int], exempt: set[int] = frozenset()) -> list[int]:
        """Set the belt velocity on every body touching the belt that is in ``carriable`` and not in
        ``exempt``; returns the bodies moved."""
        p = self.sim.p
        moved = []
        for body in self.carried_bodies():
            if body not in carriable or body in exempt:
                continue
            v, w = p.getBaseVelocity(body, physicsClientId=self.sim.id)
            linear = self.speed_mps * self.direction + np.array([0.0, 0.0, v[2]])
            p.resetBaseVelocity(body, linear.tolist(), [w[0], w[1], 0.0], physicsClientId=self.sim.id)
            moved.append(body)
        return moved


def _frozen(a: np.ndarray) -> np.ndarray:
    """``a`` made read-only: a point the belt hands out cannot be changed in place by a caller."""
    a.flags.writeable = False
    return a
