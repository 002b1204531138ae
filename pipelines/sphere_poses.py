"""Where the calibration sphere goes: poses that are reachable, clear, seen and well spread.

Candidate sphere centres are drawn in the robot's calibration box (``sphere_region``), each with
the tool flange's z axis pointing at the camera within TILT_DEG; only those inside the nominal view
(the cell drawing's camera, never the rendered truth) compete. They are taken in farthest-point
order, the fourth maximising the tetrahedron's volume, each kept when the IK reaches it with the
arm clear of the scenery. The visit order then keeps the joint paths between poses clear.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.ik import ProductionSolver
from app.sim import pinhole
from app.sim.config import CameraConfig
from app.sim.world import World

CANDIDATES = 600
TILT_DEG = 25.0  # the tool flange's z axis points at the camera within this angle
MIN_CLEARANCE_M = 0.05  # arm to belt, bins and floor at every chosen pose
PATH_CLEARANCE_M = 0.02  # ... and along the joint paths between them
IMAGE_MARGIN_PX = 8
MAX_PLAN_ATTEMPTS = 200
COPLANAR_RATIO = 0.2  # smallest / largest singular value of the centred centres must exceed this
PLAN_DRAWS = 5  # draws of a pose set before a nearly coplanar one is refused
IK_TOLERANCE = 1e-10  # the tool-flange solver's, tight: the sphere centre comes from the reached pose
HELPER_SWITCH = 0.9  # |z_axis . world z| above which the tool flange's x axis is built from world x


@dataclass(frozen=True)
class PlannedPose:
    """q (n,) [rad]; the planned sphere centre (3,) [m]; whether the arm goes there via home;
    the smallest clearance [m] to the scenery on the joint path there."""

    q: np.ndarray
    centre_base_m: np.ndarray
    via_home: bool = False
    path_clearance_m: float = float("inf")


def _tool_pose(centre: np.ndarray, z_axis: np.ndarray, roll: float, offset_m: float) -> np.ndarray:
    """T_base_tool0 putting the sphere (offset_m along the tool flange's z) at ``centre`` with its z = z_axis."""
    helper = np.array([0.0, 0.0, 1.0]) if abs(z_axis[2]) < HELPER_SWITCH else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z_axis)
    x /= np.linalg.norm(x)
    y = np.cross(z_axis, x)
    c, s = np.cos(roll), np.sin(roll)
    R = np.column_stack([c * x + s * y, -s * x + c * y, z_axis])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = centre - offset_m * z_axis
    return T


def _tilted(direction: np.ndarray, max_tilt_rad: float, rng: np.random.Generator) -> np.ndarray:
    """``direction`` tilted by a random angle up to max_tilt_rad about a random perpendicular axis."""
    from scipy.spatial.transform import Rotation

    d = direction / np.linalg.norm(direction)
    perp = np.cross(d, rng.normal(size=3))
    perp /= np.linalg.norm(perp)
    angle = max_tilt_rad * np.sqrt(rng.uniform())
    return Rotation.from_rotvec(angle * perp).apply(d)


def _in_view(camera: CameraConfig, K: np.ndarray, T_base_cam: np.ndarray, centre: np.ndarray,
             radius_m: float) -> bool:
    """Whether the whole sphere at ``centre`` (base frame) projects inside the image, with a margin."""
    p_cam = pinhole.transform_points(np.linalg.inv(T_base_cam), centre)[0]
    if p_cam[2] <= camera.near_m + radius_m:
        return False
    uv, _ = pinhole.project(K, p_cam[None])
    u, v = uv[0]
    r_px = K[0, 0] * radius_m / p_cam[2] + IMAGE_MARGIN_PX
    return r_px <= u <= camera.width_px - 1 - r_px and r_px <= v <= camera.height_px - 1 - r_px


def sphere_region(world: World) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) corners [m], base frame, of the box the sphere centres are drawn in: the robot's
    box (RobotProfile.calibration_region_m) placed on the belt's pick point (the camera's target
    in a cell without a belt). For the IRB 4600's default cell: (0.65, -0.45, 0.95) to (1.45, 0.45, 1.65)."""
    anchor = world.conveyor.pick_point if world.conveyor is not None else np.asarray(world.config.camera.target_m)
    low, high = world.config.robot.profile.calibration_region_m
    return anchor + np.asarray(low), anchor + np.asarray(high)


def plan_poses(world: World, count: int, rng: np.random.Generator) -> list[PlannedPose]:
    """``count`` sphere poses: farthest-point order over random candidates, each reachable, clear of
    the scenery and in the nominal view; the fourth point maximises the tetrahedron's volume so the
    set is not coplanar (a set that still is, is drawn again, up to PLAN_DRAWS times). Returned in
    visit order. Raises ValueError if the candidates run out."""
    for _ in range(PLAN_DRAWS):  # a nearly coplanar set is drawn again (the same generator goes on)
        chosen = _choose(world, count, rng)
        if len(chosen) < count:
            raise ValueError(f"calibration: found {len(chosen)} usable poses of {count} asked for; "
                             f"widen the {world.config.robot.model} calibration_region_m (app/sim/config.py) "
                             "or ask for fewer")
        pts = np.array([p.centre_base_m for p in chosen])
        sv = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
        if sv[-1] >= COPLANAR_RATIO * sv[0]:
            return _visit_order(world, chosen)
    raise ValueError(f"calibration: the chosen centres were nearly coplanar in {PLAN_DRAWS} draws (singular "
                     f"values of the last {np.round(sv, 3)}); ask for more poses")


def _choose(world: World, count: int, rng: np.random.Generator) -> list[PlannedPose]:
    """Up to ``count`` reachable, clear poses in farthest-point order (fewer if the candidates run out)."""
    tool = world.config.sphere_tool
    cam = world.config.camera
    T_base_cam = pinhole.look_at(cam.eye_m, cam.target_m, cam.up)
    K = world.camera.K
    tool_solver = ProductionSolver(world.tool_chain, tolerance=IK_TOLERANCE, rng=rng)
    region_low, region_high = sphere_region(world)
    centres = rng.uniform(region_low, region_high, size=(CANDIDATES, 3))
    eye = np.asarray(cam.eye_m, dtype=float)
    z_axes = np.array([_tilted(eye - c, np.radians(TILT_DEG), rng) for c in centres])
    rolls = rng.uniform(-np.pi, np.pi, size=CANDIDATES)
    # Only candidates in the nominal view compete (a narrow field of view rejects most of the region).
    alive = np.array([_in_view(cam, K, T_base_cam, c, tool.radius_m) for c in centres])
    chosen: list[PlannedPose] = []
    seed_q = np.asarray(world.config.arm.home_q, dtype=float)
    middle = 0.5 * (region_low + region_high)
    for _ in range(MAX_PLAN_ATTEMPTS):
        if len(chosen) == count:
            break
        if not alive.any():
            break
        pts = np.array([p.centre_base_m for p in chosen]) if chosen else None
        if pts is None:
            score = np.linalg.norm(centres - middle, axis=1)  # start at a corner of the region
        elif len(chosen) == 3:
            normal = np.cross(pts[1] - pts[0], pts[2] - pts[0])
            score = np.abs((centres - pts[0]) @ normal)  # 6x the tetrahedron's volume
        else:
            score = np.min(np.linalg.norm(centres[:, None] - pts[None], axis=2), axis=1)
        score[~alive] = -np.inf
        k = int(np.argmax(score))
        alive[k] = False
        result = tool_solver.solve(_tool_pose(centres[k], z_axes[k], rolls[k], tool.offset_m), seed_q)
        if not result.success or world.arm_clearance(result.q) < MIN_CLEARANCE_M:
            continue
        chosen.append(PlannedPose(result.q, centres[k]))
    return chosen


def _visit_order(world: World, chosen: list[PlannedPose]) -> list[PlannedPose]:
    """From home, the nearest pose (smallest largest-joint change) whose straight joint path from
    the current one stays clear of the scenery; if none is clear, the next one goes via home."""
    seed_q = np.asarray(world.config.arm.home_q, dtype=float)
    route: list[PlannedPose] = []
    left, q = list(range(len(chosen))), seed_q
    while left:
        left.sort(key=lambda i: float(np.max(np.abs(chosen[i].q - q))))
        j = next((i for i in left if world.path_clearance(q, chosen[i].q) >= PATH_CLEARANCE_M), None)
        via_home = j is None
        j = left[0] if via_home else j
        clearance = world.path_clearance(seed_q if via_home else q, chosen[j].q)
        route.append(PlannedPose(chosen[j].q, chosen[j].centre_base_m, via_home, clearance))
        left.remove(j)
        q = chosen[j].q
    return route
