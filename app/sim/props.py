"""Bodies posed for a picture rather than simulated, and renders from any camera pose.

What rendering training frames needs beyond :class:`~app.sim.world.World`'s API, through the
world's client id: a body's floor-plan extent, a pose with roll (a cylinder on its side), a tint,
visual-only compound bodies, and a render from another camera pose with its own light.
"""

from __future__ import annotations

import math

import numpy as np

from app.sim import pinhole
from app.sim.client import native_output_silenced


def extent_xy(world, body: int) -> tuple[np.ndarray, np.ndarray]:
    """A body's axis-aligned x-y extent (2,), (2,) [m] relative to its base position."""
    p, cid = world.sim.p, world.sim.id
    lo, hi = (np.array(v) for v in p.getAABB(body, -1, physicsClientId=cid))
    base = np.array(p.getBasePositionAndOrientation(body, physicsClientId=cid)[0])
    return lo[:2] - base[:2], hi[:2] - base[:2]


def remove_body(world, body: int) -> None:
    """Remove a body the world does not track (a measurement or a prop)."""
    world.sim.p.removeBody(body, physicsClientId=world.sim.id)


def lay_on_side(world, body: int, centre_m, yaw_rad: float) -> None:
    """Turn a body's z axis horizontal, along its yawed local y, with its centre at ``centre_m`` (3,)."""
    p = world.sim.p
    quat = p.getQuaternionFromEuler([math.pi / 2, 0.0, yaw_rad])
    p.resetBasePositionAndOrientation(body, list(centre_m), quat, physicsClientId=world.sim.id)


def tint(world, body: int, rgb) -> None:
    """Colour a body's base link (rgb in 0..1)."""
    world.sim.p.changeVisualShape(body, -1, rgbaColor=[*rgb, 1.0], physicsClientId=world.sim.id)


def visual_parts(world, parts, xy, z_m: float, yaw_rad: float, rgb) -> tuple[int, ...]:
    """Static visual-only bodies, one per part (``shape`` "box" with full ``size`` x, y, z, "sphere"
    (radius), "cylinder" or "capsule" (radius, length); ``position`` (3,) and ``quat`` (x, y, z, w)
    in the object's frame), the object's frame at (xy, z_m) turned by ``yaw_rad``."""
    p, cid = world.sim.p, world.sim.id
    turn = p.getQuaternionFromEuler([0.0, 0.0, yaw_rad])
    rgba = [*rgb, 1.0]
    bodies = []
    for part in parts:
        if part.shape == "box":
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[v / 2 for v in part.size], rgbaColor=rgba,
                                      physicsClientId=cid)
        elif part.shape == "sphere":
            vis = p.createVisualShape(p.GEOM_SPHERE, radius=part.size[0], rgbaColor=rgba, physicsClientId=cid)
        else:
            geom = p.GEOM_CYLINDER if part.shape == "cylinder" else p.GEOM_CAPSULE
            vis = p.createVisualShape(geom, radius=part.size[0], length=part.size[1], rgbaColor=rgba,
                                      physicsClientId=cid)
        position, orientation = p.multiplyTransforms([xy[0], xy[1], z_m], turn, part.position, part.quat)
        bodies.append(p.createMultiBody(0.0, -1, vis, position, orientation, physicsClientId=cid))
    return tuple(bodies)


class ViewRenderer:
    """Renders the world at its camera's resolution and intrinsics from any pose ``T_base_cam``
    (OpenCV axes) with a light direction (unit, towards the light)."""

    def __init__(self, world):
        self.world = world
        c = world.config.camera
        self._projection = pinhole.projection_matrix_gl(c.width_px, c.height_px, c.fovy_deg, c.near_m, c.far_m)

    def render(self, T_base_cam: np.ndarray, light_direction) -> tuple[np.ndarray, np.ndarray]:
        """rgb (H, W, 3) uint8 and segmentation (H, W) int32 body ids (-1: none)."""
        world = self.world
        p, c = world.sim.p, world.config.camera
        flag = p.ER_BULLET_HARDWARE_OPENGL if world.renderer == "egl" else p.ER_TINY_RENDERER
        with native_output_silenced():  # the EGL plugin prints its vendor string on every frame
            _, _, rgba, _, seg = p.getCameraImage(
                c.width_px, c.height_px, pinhole.view_matrix_gl(T_base_cam), self._projection, renderer=flag,
                lightDirection=list(light_direction), shadow=0, physicsClientId=world.sim.id)
        H, W = c.height_px, c.width_px
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(H, W, 4)[..., :3].copy()
        return rgb, np.asarray(seg, dtype=np.int32).reshape(H, W)
