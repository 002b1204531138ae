"""The static parts of the cell: floor, one open-top bin per object class, the camera's mast."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.sim.client import BulletClient
from app.sim.config import JOINT1_XY_M, BinLayout, bin_centre_xy

FLOOR_RGBA = (0.78, 0.78, 0.74, 1.0)
FLOOR_HALF_SIZE_M = 6.0
FLOOR_HALF_THICKNESS_M = 0.05
MAST_RGBA = (0.3, 0.3, 0.32, 1.0)
# Bin colours: muted, distinct, none near the calibration sphere's green.
BIN_RGBA = ((0.85, 0.55, 0.15, 1.0), (0.2, 0.35, 0.75, 1.0), (0.7, 0.2, 0.25, 1.0), (0.55, 0.4, 0.7, 1.0),
            (0.4, 0.4, 0.42, 1.0), (0.75, 0.7, 0.3, 1.0))
DROP_CLEARANCE_M = 0.25  # the drop point sits this far above a bin's rim


@dataclass(frozen=True)
class Bin:
    """An open-top bin: body id, the class it collects, its floor-plan centre and rim height [m],
    inner size (x, y) [m], floor height [m], its name (the class, then "-2", "-3" for a class'
    further bins), wall thickness [m], and the point above it to release objects at."""

    body: int
    class_name: str
    centre_xy_m: tuple[float, float]
    rim_height_m: float
    inner_size_m: tuple[float, float]
    floor_height_m: float = 0.0
    name: str = ""
    wall_m: float = 0.0

    @property
    def drop_point(self) -> np.ndarray:
        return np.array([*self.centre_xy_m, self.rim_height_m + DROP_CLEARANCE_M])

    def contains(self, position) -> bool:
        """Whether a point (3,) [m] lies inside the bin's walls, below its rim."""
        return self._within_walls(position) and 0.0 <= float(position[2]) <= self.rim_height_m

    def above_opening(self, position) -> bool:
        """Whether a point (3,) [m] lies over the bin's opening, above its rim (an object let go
        there falls in)."""
        return self._within_walls(position) and float(position[2]) > self.rim_height_m

    def _within_walls(self, position) -> bool:
        """Whether a point's floor-plan position lies inside the bin's walls."""
        return (abs(float(position[0]) - self.centre_xy_m[0]) <= self.inner_size_m[0] / 2
                and abs(float(position[1]) - self.centre_xy_m[1]) <= self.inner_size_m[1] / 2)


def build_floor(sim: BulletClient) -> int:
    p = sim.p
    # A thin slab whose top is z = 0, placed by its base position: the EGL renderer draws box
    # visuals with a visualFramePosition offset measurably (1.4 mm) off.
    half = [FLOOR_HALF_SIZE_M, FLOOR_HALF_SIZE_M, FLOOR_HALF_THICKNESS_M]
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=sim.id)
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=FLOOR_RGBA, physicsClientId=sim.id)
    floor = p.createMultiBody(0.0, col, vis, [0, 0, -FLOOR_HALF_THICKNESS_M], physicsClientId=sim.id)
    p.changeDynamics(floor, -1, lateralFriction=0.8, physicsClientId=sim.id)
    return floor


def bin_name(class_name: str, copy: int) -> str:
    """The name of a class' bin number ``copy`` (0: the class' name itself, then "-2", "-3")."""
    return class_name if copy == 0 else f"{class_name}-{copy + 1}"


def build_bin(sim: BulletClient, layout: BinLayout, index: int, class_name: str,
              joint1_xy_m: tuple[float, float] = JOINT1_XY_M, name: str = "") -> Bin:
    """Bin ``index`` of the layout (its angle around the arm's joint 1 at ``joint1_xy_m`` [m],
    default the IRB 4600's), collecting ``class_name``, called ``name`` (default the class')."""
    p = sim.p
    sx, sy, h = layout.size_m
    w = layout.wall_m
    cx, cy = bin_centre_xy(layout, index, joint1_xy_m)
    parts = [([sx / 2, sy / 2, w / 2], [0, 0, w / 2])]  # bottom, then the four walls
    parts += [([w / 2, sy / 2, h / 2], [side * (sx / 2 - w / 2), 0, h / 2]) for side in (1, -1)]
    parts += [([sx / 2, w / 2, h / 2], [0, side * (sy / 2 - w / 2), h / 2]) for side in (1, -1)]
    rgba = BIN_RGBA[index % len(BIN_RGBA)]
    # Bottom as the base, walls as fixed links placed by linkPositions: no visualFramePosition
    # offsets, which the EGL renderer draws millimetres off (measured against TinyRenderer).
    cols = [p.createCollisionShape(p.GEOM_BOX, halfExtents=h, physicsClientId=sim.id) for h, _ in parts]
    vis = [p.createVisualShape(p.GEOM_BOX, halfExtents=h, rgbaColor=rgba, physicsClientId=sim.id) for h, _ in parts]
    bottom = np.array(parts[0][1])
    walls = range(1, len(parts))
    body = p.createMultiBody(
        0.0, cols[0], vis[0], [cx, cy, float(bottom[2])], linkMasses=[0.0] * len(walls),
        linkCollisionShapeIndices=[cols[i] for i in walls], linkVisualShapeIndices=[vis[i] for i in walls],
        linkPositions=[(np.array(parts[i][1]) - bottom).tolist() for i in walls],
        linkOrientations=[[0, 0, 0, 1]] * len(walls), linkInertialFramePositions=[[0, 0, 0]] * len(walls),
        linkInertialFrameOrientations=[[0, 0, 0, 1]] * len(walls), linkParentIndices=[0] * len(walls),
        linkJointTypes=[p.JOINT_FIXED] * len(walls), linkJointAxis=[[0, 0, 1]] * len(walls), physicsClientId=sim.id)
    return Bin(body, class_name, (cx, cy), h, (sx - 2 * w, sy - 2 * w), w, name or class_name, w)


def build_camera_mast(sim: BulletClient, T_base_cam: np.ndarray) -> int:
    """A drawn (collision-free) mast and camera housing, behind the camera's optical centre."""
    p = sim.p
    eye = T_base_cam[:3, 3]
    back = -T_base_cam[:3, 2]
    back_xy = back[:2] / max(np.linalg.norm(back[:2]), 1e-9)
    mast_xy = eye[:2] + 0.25 * back_xy
    housing = eye + 0.12 * back
    R = T_base_cam[:3, :3]
    from scipy.spatial.transform import Rotation

    quat = Rotation.from_matrix(R).as_quat().tolist()
    mast = p.createVisualShape(p.GEOM_CYLINDER, radius=0.04, length=float(eye[2] + 0.1), rgbaColor=MAST_RGBA,
                               physicsClientId=sim.id)
    head = p.createVisualShape(p.GEOM_BOX, halfExtents=[0.09, 0.04, 0.06], rgbaColor=(0.1, 0.1, 0.1, 1.0),
                               physicsClientId=sim.id)
    body = p.createMultiBody(0.0, -1, mast, [*mast_xy, (eye[2] + 0.1) / 2], linkMasses=[0.0],
                             linkCollisionShapeIndices=[-1], linkVisualShapeIndices=[head],
                             linkPositions=[(housing - np.array([*mast_xy, (eye[2] + 0.1) / 2])).tolist()],
                             linkOrientations=[quat], linkInertialFramePositions=[[0, 0, 0]],
                             linkInertialFrameOrientations=[[0, 0, 0, 1]], linkParentIndices=[0],
                             linkJointTypes=[p.JOINT_FIXED], linkJointAxis=[[0, 0, 1]], physicsClientId=sim.id)
    return body
