"""`graspdemo calibrate --sim`: the paper's calibration, done in the simulated cell.

The robot carries a sphere of known radius on its tool flange (the paper's Figure 3) to N poses
chosen to be reachable, collision-free, inside the camera's view, well spread and not coplanar.
In each rendered RGB-D frame the sphere is found by colour (OpenCV threshold and morphology)
and its centre fitted to its back-projected depth pixels with the radius known
(app/sim/sphere_fit.py); its robot-frame centre comes from forward kinematics of the measured
joint angles. An estimator from app.calibration turns the N pairs into aTb (T_cam_base), which is
compared with the simulator's true camera pose. The same estimate fed the exact sphere centres
(the simulator's, mapped into the true camera frame) shows what is left without the vision step.

Pose choice uses the camera's nominal placement (the cell drawing, CameraConfig), never the
rendered truth; a pose whose sphere is not seen in full is skipped. The cell is the default one
(the IRB 4600) unless ``SimCalibrationConfig.cell`` gives another (an episode passes its own: robot,
belt, bins); the sphere centres are drawn in the robot's box above the belt's pick point
(``RobotProfile.calibration_region_m``).

The poses are planned in pipelines/sphere_poses.py; the frames PNG and the console report of
`calibrate --sim` are in pipelines/sim_calibration_report.py.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from app.calibration import DEFAULT_METHOD, PairSet, check_method, estimate
from app.calibration.metrics import paper_metric, rotation_error_deg, translation_error_mm
from app.calibration.ransac import DEFAULT_THRESHOLD_MM
from app.paper import PAPER_REPORTED_METRIC
from app.sim import pinhole
from app.sim.config import CameraConfig, CellConfig, SphereToolConfig
from app.sim.sphere_fit import detect_sphere, hue_band_for
from app.sim.world import World
from pipelines.sphere_poses import plan_poses

MIN_VISIBLE_FRACTION = 0.6  # detected pixels / the full disc's, after the mask's erosion
SPARE_POSES = 3  # planned beyond the asked-for count, visited only to replace frames that lost the sphere
SPARE_SEPARATION_M = 0.05  # a spare pose's centre at least this far from every centre already visited
MIN_PAIRS = 4  # aTb needs 4 points
# The documented accuracy limits: (poses, depth noise [mm at 1 m]) -> (translation [mm], rotation [deg]).
TARGETS = {
    (4, 0.0): (1.0, 0.1),
    (20, 0.0): (0.3, 0.03),
    (20, 1.0): (2.0, 0.1),
}


@dataclass(frozen=True)
class SimCalibrationConfig:
    """poses: N >= 4; depth_noise_mm: depth sigma at 1 m (grows as z^2); method: an estimator of
    app.calibration; seed: the cell's generator (pose choice, noise) and RANSAC's; cell: the cell
    to calibrate in (robot, belt, bins; its camera and sphere tool are replaced by ``camera``,
    ``renderer`` and ``sphere``), None: the default cell."""

    poses: int = 4
    depth_noise_mm: float = 0.0
    method: str = DEFAULT_METHOD
    seed: int = 0
    threshold_mm: float = DEFAULT_THRESHOLD_MM
    anchor: int = 0
    renderer: str = "auto"
    sphere: SphereToolConfig = field(default_factory=SphereToolConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    cell: CellConfig | None = None

    def __post_init__(self):
        if not isinstance(self.poses, int) or self.poses < MIN_PAIRS:
            raise ValueError(f"poses: got {self.poses!r}; expected an integer >= {MIN_PAIRS} "
                             f"(aTb needs {MIN_PAIRS} points)")
        if not (self.depth_noise_mm >= 0):
            raise ValueError(f"depth_noise_mm: got {self.depth_noise_mm!r}; expected a number >= 0")
        check_method(self.method)


def _options(config: SimCalibrationConfig, pixels: np.ndarray) -> dict:
    """The keyword options ``estimate`` takes for config.method."""
    from app.calibration import method_options

    return method_options(config.method, anchor=config.anchor, threshold_mm=config.threshold_mm, seed=config.seed,
                          pixels=pixels)


def _errors(T_est: np.ndarray, T_true: np.ndarray) -> dict:
    return {"translation_error_mm": translation_error_mm(T_est, T_true),
            "rotation_error_deg": rotation_error_deg(T_est, T_true),
            "paper_metric": paper_metric(T_est, T_true)}


def _with_spares(world: World, poses: list, config, rows: list):
    """The planned poses, then, only while frames have lost the sphere (the arm can hide it),
    up to SPARE_POSES more from a second plan, away from the centres already visited."""
    yield from poses
    missing = config.poses - sum(r["used"] for r in rows)
    if missing <= 0:
        return
    try:
        spares = plan_poses(world, config.poses + SPARE_POSES, np.random.default_rng([config.seed, 1]))
    except ValueError:
        return
    seen = np.array([p.centre_base_m for p in poses])
    for pose in spares:
        if missing <= 0:
            return
        if np.min(np.linalg.norm(seen - pose.centre_base_m, axis=1)) < SPARE_SEPARATION_M:
            continue
        yield replace(pose, via_home=True)  # the route was planned for the first set: go via home
        missing = config.poses - sum(r["used"] for r in rows)


def _visit(world: World, k: int, pose, radius_m: float, band) -> tuple[dict, object, object]:
    """Move to ``pose`` (via home if it says so), render, find the sphere; returns the pose's row
    (measured and true centres, detection quality, whether the pair is used), the frame and the detection."""
    if pose.via_home:
        world.arm.move_joints(world.config.arm.home_q)
    move = world.arm.move_joints(pose.q)
    frame = world.camera.render(world.steps)
    detection = detect_sphere(frame.rgb, frame.depth_m, frame.K, radius_m, band)
    q = world.arm.q()
    centre_fk = (world.tool_chain.forward(q) @ world.sphere_tool.T_tool_sphere)[:3, 3]
    centre_true = world.sphere_tool.centre_base()
    centre_cam_true = pinhole.transform_points(frame.T_cam_base, centre_true)[0]
    r_px = frame.K[0, 0] * radius_m / centre_cam_true[2]
    visible = detection.n_points / (np.pi * r_px ** 2) if detection.found else 0.0
    row = {
        "pose": k, "q": q.tolist(), "settled": move.ok, "via_home": pose.via_home,
        "path_clearance_m": pose.path_clearance_m,
        "robot_m": centre_fk.tolist(), "camera_m": detection.centre_cam_m.tolist(),
        "camera_true_m": centre_cam_true.tolist(), "pixel": detection.pixel.tolist(),
        "pixels_used": detection.n_points, "visible_fraction": float(visible),
        "fit_rms_mm": 1000.0 * detection.rms_residual_m,
        "detection_error_mm": 1000.0 * float(np.linalg.norm(detection.centre_cam_m - centre_cam_true)),
        "fk_error_mm": 1000.0 * float(np.linalg.norm(centre_fk - centre_true)),
        "used": bool(detection.found and visible >= MIN_VISIBLE_FRACTION),
    }
    return row, frame, detection


def calibrate_in_sim(config: SimCalibrationConfig) -> tuple[dict, list, PairSet, object]:
    """Run the whole procedure; returns (report dict, frames, pairs, Calibration)."""
    camera = replace(config.camera, depth_noise_m_at_1m=config.depth_noise_mm / 1000.0, renderer=config.renderer)
    cell = replace(config.cell or CellConfig(), camera=camera, sphere_tool=config.sphere)
    rng = np.random.default_rng(config.seed)
    with World(cell, rng=rng) as world:
        poses = plan_poses(world, config.poses, rng)
        band = hue_band_for(config.sphere.rgb)
        rows, frames = [], []
        for k, pose in enumerate(_with_spares(world, poses, config, rows)):
            row, frame, detection = _visit(world, k, pose, config.sphere.radius_m, band)
            rows.append(row)
            frames.append((frame, detection))
        T_cam_base_true = frames[0][0].T_cam_base
        renderer, fps = world.renderer, world.camera.fps
    used = [r for r in rows if r["used"]]
    if len(used) < MIN_PAIRS:
        raise ValueError(f"calibration: the sphere was found in only {len(used)} of {len(rows)} frames; "
                         f"need {MIN_PAIRS}")
    points_base = np.array([r["robot_m"] for r in used])
    points_cam = np.array([r["camera_m"] for r in used])
    pixels = np.array([r["pixel"] for r in used])
    calibration = estimate(points_base, points_cam, method=config.method, **_options(config, pixels))
    exact = estimate(points_base, np.array([r["camera_true_m"] for r in used]), method=config.method,
                     **_options(config, pixels))
    pairs = PairSet(points_base, points_cam, pixels,
                    f"sim:seed{config.seed}:poses{config.poses}:depth_noise_mm{config.depth_noise_mm:g}")
    report = {
        "method": config.method, "seed": config.seed, "poses": len(rows), "poses_used": len(used),
        "depth_noise_mm_at_1m": config.depth_noise_mm, "renderer": renderer, "fps": fps,
        "T_cam_base": calibration.T_cam_base.tolist(), "T_cam_base_true": T_cam_base_true.tolist(),
        **_errors(calibration.T_cam_base, T_cam_base_true),
        "exact_centres": _errors(exact.T_cam_base, T_cam_base_true),
        "paper_metric_reported": PAPER_REPORTED_METRIC,
        "detection_error_mm_mean": float(np.mean([r["detection_error_mm"] for r in used])),
        "detection_error_mm_max": float(np.max([r["detection_error_mm"] for r in used])),
        "residual_rms_mm": calibration.rms_mm,
        "target": _target(config),
        "per_pose": rows,
    }
    return report, frames, pairs, calibration


def _target(config: SimCalibrationConfig) -> dict | None:
    key = (config.poses, config.depth_noise_mm)
    if key not in TARGETS:
        return None
    mm, deg = TARGETS[key]
    return {"translation_mm": mm, "rotation_deg": deg}
