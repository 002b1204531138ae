"""Objects that have come to rest: their speeds, and fusing them to what they rest in.

A pile in a bin costs the physics engine every step while its objects are dynamic (awake or not,
every touching pair is tested again). A fused object is static (mass 0), asleep, and in the
static collision group: moving bodies still collide with it and land on it, but no pair of static
bodies is tested, so thirty objects in the bins cost a step as little as none.
"""

from __future__ import annotations

import numpy as np

from app.sim.client import BulletClient

STATIC_GROUP = 2  # PyBullet's collision filter group of fixed bodies (mass 0 at creation)
ALL_GROUPS = 0xFFFF


def base_speeds(sim: BulletClient, body: int) -> tuple[float, float]:
    """(linear [m/s], angular [rad/s]) speed of a body's base."""
    linear, angular = sim.p.getBaseVelocity(body, physicsClientId=sim.id)
    return float(np.linalg.norm(linear)), float(np.linalg.norm(angular))


def fuse_static(sim: BulletClient, body: int) -> None:
    """Make ``body`` static where it lies (it no longer moves, whatever hits it)."""
    p, cid = sim.p, sim.id
    p.changeDynamics(body, -1, mass=0.0, physicsClientId=cid)
    p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_SLEEP, physicsClientId=cid)
    p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_DISABLE_WAKEUP, physicsClientId=cid)
    p.setCollisionFilterGroupMask(body, -1, STATIC_GROUP, ALL_GROUPS & ~STATIC_GROUP, physicsClientId=cid)
