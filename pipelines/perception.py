"""Perception pipeline: detections + metric depth + K -> object point clouds, centroids and grasps.

Each detection's mask selects depth pixels that are
back-projected into the camera frame, cleaned with Open3D (voxel down-sampling, statistical
outlier removal), mapped into the robot base frame with the *calibrated* T_base_cam (read from
the calibration file, never the simulator's true pose), and summarised by a centroid, an
oriented bounding box and a top-down grasp pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.grasp import GraspPose, top_down_grasp
from app.sim.pinhole import depth_points, transform_points

# Masks are used as they come, not eroded: mixed-depth edge pixels fall to the belt or between
# object and belt, where the top-surface band and the outlier filter drop them, whereas eroding
# the top face's far edge (and only the far one: the near edge borders the object's own side)
# pulls the grasp point towards the camera (docs/perception.md).
VOXEL_M = 0.003
OUTLIER_NEIGHBOURS = 20
OUTLIER_STD_RATIO = 2.0
MIN_POINTS = 30
HEMMED_M = 0.01  # clouds this close touch (the 3 mm grid, depth noise and the masks' edges)
# A top-down pinch narrower than this [m] of an object with no feasible planned grasp, beside
# another, may hold a part of that one: a mug's handle (13 mm thick) gripped alone, 9-23 mm wide
# by the fallback in household and unseen episodes; the mug hangs from it and falls beside the bin.
HEMMED_PINCH_M = 0.025


@dataclass(frozen=True)
class PerceivedObject:
    """One detected object in the robot base frame."""

    class_name: str
    score: float
    points_base: np.ndarray  # (N, 3) [m], cleaned
    centroid_base: np.ndarray  # (3,) [m]
    obb_center_base: np.ndarray  # (3,) [m]
    obb_extent_m: np.ndarray  # (3,) [m]
    grasp: GraspPose
    pixels: int  # mask pixels used
    # Grasps planned on the cloud (pipelines/grasp_planner.py), best first, each as
    # (T_top_down_to_tcp (4, 4), width [m], family, opening [m]: how far each finger may stand open,
    # app.antipodal.GraspCandidate.opening_m): relative to ``grasp.T_base_tcp``, so they move with
    # the object wherever the top-down pose is tracked to. Empty when not planned.
    planned: tuple = ()
    class_share: float = 1.0  # the detection's (detectors.detection.Detection)
    # Its votes among its track's sightings, class -> weight (pipelines/class_check.py); None: its
    # class, wholly.
    votes: dict | None = None
    # Planned on its cloud with no feasible grasp and its cloud within HEMMED_M of another
    # object's: every grasp the planner tried meets a neighbour, so the unchecked top-down
    # fallback could push that one off the belt; it waits for the neighbour (TrackBook.deferred).
    crowded: bool = False
    # Crowded, and its top-down grasp a pinch narrower than HEMMED_PINCH_M: what the jaws would
    # close on may be a part of that neighbour (a mug's handle detected beside its body).
    hemmed_in: bool = False


def object_cloud(mask: np.ndarray, depth_m: np.ndarray, K: np.ndarray, T_base_cam: np.ndarray,
                 far_m: float | None = None):
    """Cleaned Open3D point cloud (robot base frame) of one mask, and the number of mask pixels used."""
    import open3d as o3d

    valid = np.asarray(mask, dtype=bool) & np.isfinite(depth_m) & (depth_m > 0)
    if far_m is not None:
        valid &= depth_m < 0.999 * far_m
    pts_cam = depth_points(K, depth_m, valid)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(transform_points(T_base_cam, pts_cam)))
    if len(cloud.points) >= MIN_POINTS:
        cloud = cloud.voxel_down_sample(VOXEL_M)
    if len(cloud.points) >= MIN_POINTS:
        cloud, _ = cloud.remove_statistical_outlier(nb_neighbors=OUTLIER_NEIGHBOURS, std_ratio=OUTLIER_STD_RATIO)
    return cloud, int(valid.sum())


def perceive(detections, depth_m: np.ndarray, K: np.ndarray, T_base_cam: np.ndarray, far_m: float | None = None,
             ply_dir: str | Path | None = None, grip_depth_m: float = 0.03, plan_for=None,
             support_z_m: float | None = None, rng: np.random.Generator | None = None,
             relabel=None) -> list[PerceivedObject]:
    """Objects (base frame) from detections (each with ``mask``, ``class_name``, ``score``).

    depth_m: (H, W) [m] along the optical axis; K: (3, 3); T_base_cam: (4, 4) from calibration.
    Detections whose cleaned cloud has fewer than MIN_POINTS points are dropped. With
    ``ply_dir`` each object's cloud is written there as PLY. ``plan_for(class_name) -> bool``:
    which objects also get grasps planned on their cloud (``planned``), the other objects' clouds
    as their scene, the belt at ``support_z_m``, sampled with ``rng``. ``relabel(object) ->
    (class_name, votes)``: the class each object is given before the planning (default: the
    detector's) and its votes among its track's sightings (class -> weight).
    """
    depth_m = np.asarray(depth_m)
    if depth_m.ndim != 2:
        raise ValueError(f"depth_m: expected an (H, W) array, got shape {depth_m.shape}")
    out = []
    for k, det in enumerate(detections):
        if det.mask.shape != depth_m.shape:
            raise ValueError(f"detection {k}: mask shape {det.mask.shape} differs from depth {depth_m.shape}")
        cloud, pixels = object_cloud(det.mask, depth_m, K, T_base_cam, far_m)
        if len(cloud.points) < MIN_POINTS:
            continue
        pts = np.asarray(cloud.points)
        obb = cloud.get_oriented_bounding_box(robust=True)  # robust: a top-face cloud is planar
        if ply_dir is not None:
            import open3d as o3d

            Path(ply_dir).mkdir(parents=True, exist_ok=True)
            o3d.io.write_point_cloud(str(Path(ply_dir) / f"object_{k:02d}_{det.class_name}.ply"), cloud)
        grasp = top_down_grasp(pts, grip_depth_m=grip_depth_m)
        out.append(PerceivedObject(det.class_name, float(det.score), pts, pts.mean(axis=0), np.asarray(obb.center),
                                   np.asarray(obb.extent), grasp, pixels,
                                   class_share=float(getattr(det, "class_share", 1.0))))
    if relabel is not None:
        import dataclasses

        out = [dataclasses.replace(o, **dict(zip(("class_name", "votes"), relabel(o)))) for o in out]
    if plan_for is not None:
        out = [_with_planned(o, out, T_base_cam, support_z_m, rng) if plan_for(o.class_name) else o for o in out]
    return out


def _with_planned(obj: PerceivedObject, others: list[PerceivedObject], T_base_cam, support_z_m, rng):
    """``obj`` with its grasps planned on its cloud, the others' clouds as the scene."""
    import dataclasses

    from pipelines.grasp_planner import CELL_MIN_WIDTH_M, ranked_grasps

    others_points = [o.points_base for o in others if o is not obj]
    scene = np.concatenate(others_points) if others_points else None
    candidates = ranked_grasps(obj.points_base, np.asarray(T_base_cam)[:3, 3],
                               rng if rng is not None else np.random.default_rng(0),
                               scene_points_base=scene, support_z_m=support_z_m, min_width_m=CELL_MIN_WIDTH_M)
    T_inv = np.linalg.inv(obj.grasp.T_base_tcp)
    planned = tuple((T_inv @ c.T_base_tcp, float(c.width_m), c.family, float(c.opening_m)) for c in candidates)
    crowded = not planned and scene is not None and nearest_distance(obj.points_base, scene) <= HEMMED_M
    hemmed = crowded and obj.grasp.width_m < HEMMED_PINCH_M
    return dataclasses.replace(obj, planned=planned, crowded=crowded, hemmed_in=hemmed)


def nearest_distance(points: np.ndarray, others: np.ndarray) -> float:
    """The smallest distance [m] between any of ``points`` (N, 3) and any of ``others`` (M, 3)
    (Open3D's nearest-neighbour distances); inf when either is empty."""
    import open3d as o3d

    P, Q = np.asarray(points, dtype=float), np.asarray(others, dtype=float)
    if not len(P) or not len(Q):
        return float("inf")
    clouds = [o3d.geometry.PointCloud(o3d.utility.Vector3dVector(X)) for X in (P, Q)]
    return float(np.min(np.asarray(clouds[0].compute_point_cloud_distance(clouds[1]))))
