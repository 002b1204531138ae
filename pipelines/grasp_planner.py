"""Grasp planning from the point cloud: normals, sampled and scored grasps, the first one reachable.

A cloud (robot base frame) is thinned on a PLANNING_VOXEL_M grid, its normals are estimated with
Open3D (a local plane fit over neighbours within NORMAL_RADIUS_M) and oriented towards the camera
that saw it, and app.antipodal samples and ranks the grasp candidates. The caller's
``reachable(T_base_tcp) -> bool`` (an IK check) is tried on them best first. ``benchmark`` times
the planning (no IK) on real clouds rendered in the simulated cell (``sim_clouds``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from app.antipodal import GraspCandidate, plan_grasps

PLANNING_VOXEL_M = 0.005
# Scene points only keep the jaws off neighbours: a 1 cm grid still puts a point in every finger
# box a surface crosses (the boxes are 2 cm and more on every side) and cut the scoring time by
# two thirds on the cell's clouds (2,200 neighbour points down to 500).
SCENE_VOXEL_M = 0.01
NORMAL_RADIUS_M = 0.015
NORMAL_MAX_NEIGHBOURS = 20
BENCH_CLASSES = ("box", "cylinder", "duck", "mug", "lego")
# The cell plans no grasp narrower than this: measured on household and unseen episodes, the
# antipodal grasps under 15 mm (a mug's wall pinched, a sliver of a partial view) held 8 of 23.
CELL_MIN_WIDTH_M = 0.015
SETTLE_STEPS = 120  # objects dropped onto the (stopped) belt come to rest within 0.5 s


@dataclass(frozen=True)
class GraspPlan:
    """The best reachable candidate (None when there is none), why not, and the counts: candidates
    ranked (feasible ones) and those tried against ``reachable``."""

    candidate: GraspCandidate | None
    reason: str
    feasible: int
    tried: int


@dataclass(frozen=True)
class ObjectCloud:
    """One object's cloud as the cell sees it: points (N, 3) [m] in the base frame, its
    neighbours' points (M, 3), the camera's position (3,) and the belt top's height [m]."""

    class_name: str
    points_base: np.ndarray
    scene_points_base: np.ndarray
    camera_position_base: np.ndarray
    support_z_m: float


def estimate_normals(points_base, camera_position_base, voxel_m: float | None = PLANNING_VOXEL_M,
                     radius_m: float = NORMAL_RADIUS_M) -> tuple[np.ndarray, np.ndarray]:
    """(points (K, 3), unit normals (K, 3)): the cloud thinned on a ``voxel_m`` grid (None: as
    given) and its normals from Open3D, each turned to face ``camera_position_base`` (3,) [m]."""
    import open3d as o3d

    pts = np.asarray(points_base, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points_base: expected shape (N, 3), got {pts.shape}")
    eye = np.asarray(camera_position_base, dtype=float)
    if eye.shape != (3,) or not np.all(np.isfinite(eye)):
        raise ValueError(f"camera_position_base: expected 3 finite numbers [m], got {camera_position_base!r}")
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    if voxel_m is not None:
        cloud = cloud.voxel_down_sample(voxel_m)
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius_m, max_nn=NORMAL_MAX_NEIGHBOURS))
    cloud.orient_normals_towards_camera_location(eye)
    normals = np.asarray(cloud.normals)
    normals = normals / np.maximum(np.linalg.norm(normals, axis=1), 1e-12)[:, None]
    return np.asarray(cloud.points), normals


def thin(points_base, voxel_m: float) -> np.ndarray:
    """Points (N, 3) thinned on a ``voxel_m`` grid (Open3D: one averaged point per occupied cell)."""
    import open3d as o3d

    pts = np.asarray(points_base, dtype=float).reshape(-1, 3)
    if len(pts) == 0:
        return pts
    return np.asarray(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)).voxel_down_sample(voxel_m).points)


def plan_grasp(points_base, camera_position_base, rng: np.random.Generator, reachable=None,
               scene_points_base=None, support_z_m: float | None = None, **sampler) -> GraspPlan:
    """The best candidate that ``reachable`` accepts (all do when it is None). points_base (N, 3):
    the object's cloud [m]; camera_position_base (3,): where the camera that saw it is;
    scene_points_base (M, 3): neighbouring objects (the belt is the support plane at
    ``support_z_m``, default the cloud's lowest point). ``sampler``: keyword arguments of
    app.antipodal.plan_grasps (friction_coef, max_tilt_deg, min/max_width_m, counts)."""
    pts, normals = estimate_normals(points_base, camera_position_base)
    if scene_points_base is not None:
        scene_points_base = thin(scene_points_base, SCENE_VOXEL_M)
    every = plan_grasps(pts, normals, rng, scene_points_base=scene_points_base, support_z_m=support_z_m,
                        keep_infeasible=True, **sampler)
    ranked = [c for c in every if c.feasible]
    if not ranked:
        return GraspPlan(None, f"no feasible grasp among {len(every)} candidates: {_why(every)}", 0, 0)
    for tried, candidate in enumerate(ranked, start=1):
        if reachable is None or reachable(candidate.T_base_tcp):
            return GraspPlan(candidate, "", len(ranked), tried)
    return GraspPlan(None, f"none of the {len(ranked)} feasible grasps is reachable", len(ranked), len(ranked))


def ranked_grasps(points_base, camera_position_base, rng: np.random.Generator, scene_points_base=None,
                  support_z_m: float | None = None, top: int = 4, **sampler) -> list[GraspCandidate]:
    """The ``top`` best feasible candidates, best first (reachability is the caller's to try)."""
    pts, normals = estimate_normals(points_base, camera_position_base)
    if scene_points_base is not None and len(scene_points_base):
        scene_points_base = thin(scene_points_base, SCENE_VOXEL_M)
    else:
        scene_points_base = None
    return plan_grasps(pts, normals, rng, scene_points_base=scene_points_base, support_z_m=support_z_m,
                       **sampler)[:top]


def _why(candidates) -> str:
    """How many infeasible candidates failed each check (one may fail several)."""
    from app import antipodal, jaw_boxes

    counts = {
        "collide with the scene": sum(c.terms["scene_collisions"] > 0 for c in candidates),
        "collide with the object": sum(c.terms["object_collisions"] > jaw_boxes.OBJECT_COLLISION_POINTS
                                       for c in candidates),
        "have the fingertips too low": sum(c.terms["fingertip_height_m"] < jaw_boxes.MIN_SUPPORT_CLEARANCE_M - 1e-9
                                           for c in candidates),
        "are too wide or too narrow": sum(not antipodal.MIN_WIDTH_M <= c.width_m < jaw_boxes.MAX_WIDTH_M
                                          for c in candidates),
    }
    return ", ".join(f"{n} {what}" for what, n in counts.items() if n) or "contacts outside the friction cone"


def sim_clouds(classes=BENCH_CLASSES, seed: int = 0, renderer: str = "auto") -> list[ObjectCloud]:
    """Real clouds from the simulated cell: ``classes`` spawned side by side on the stopped belt at
    the pick zone, settled, rendered once; each object's cloud is pipelines.perception.object_cloud
    of its segmentation mask, its scene the other objects' clouds."""
    from app.sim.config import BeltConfig, CameraConfig, CellConfig
    from app.sim.world import World
    from pipelines.perception import object_cloud

    config = CellConfig(belt=BeltConfig(speed_mps=0.0), camera=CameraConfig(renderer=renderer))
    with World(config, rng=np.random.default_rng(seed)) as world:
        belt = world.conveyor
        rng = np.random.default_rng(seed)
        spawned = []
        for k, name in enumerate(classes):
            # Two rows across the belt, 12 cm apart along it, under the camera's view.
            across = (k // 2 - (len(classes) - 1) / 4) * 0.14
            point = belt.point(belt.config.pick_offset_m + (0.06 if k % 2 else -0.06), across)
            spawned.append(world.spawn(name, point[:2], float(rng.uniform(-np.pi, np.pi)),
                                       bottom_z=belt.config.top_height_m + 0.002))
        world.step(SETTLE_STEPS)
        frame = world.camera.render(world.steps)
        clouds = []
        for obj in spawned:
            cloud, _ = object_cloud(frame.segmentation == obj.body, frame.depth_m, frame.K, frame.T_base_cam,
                                    world.config.camera.far_m)
            clouds.append((obj.class_name, np.asarray(cloud.points)))
        eye = frame.T_base_cam[:3, 3].copy()
        top = float(belt.config.top_height_m)
    out = []
    for k, (name, pts) in enumerate(clouds):
        others = [p for j, (_, p) in enumerate(clouds) if j != k and len(p)]
        scene = np.vstack(others) if others else np.zeros((0, 3))
        out.append(ObjectCloud(name, pts, scene, eye, top))
    return out


def benchmark(clouds: list[ObjectCloud], repeats: int = 5, seed: int = 0) -> dict:
    """Wall time of plan_grasp without IK (normals + sampling + scoring) per object and call:
    median and 90th percentile [ms] over ``repeats`` calls on every cloud with at least 10 points,
    and the median number of feasible candidates."""
    if repeats < 1:
        raise ValueError(f"repeats: got {repeats}; expected >= 1")
    times, counts, points = [], [], []
    for c in clouds:
        if len(c.points_base) < 10:
            continue
        for r in range(repeats):
            t0 = time.perf_counter()
            plan = plan_grasp(c.points_base, c.camera_position_base, np.random.default_rng([seed, r]),
                              scene_points_base=c.scene_points_base, support_z_m=c.support_z_m)
            times.append(time.perf_counter() - t0)
            counts.append(plan.feasible)
        points.append(len(c.points_base))
    if not times:
        raise ValueError("clouds: none has 10 points or more")
    ms = 1e3 * np.array(times)
    return {"median_ms": float(np.median(ms)), "p90_ms": float(np.percentile(ms, 90)), "calls": len(times),
            "objects": len(points), "points_median": float(np.median(points)),
            "candidates_median": float(np.median(counts))}
