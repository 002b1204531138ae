"""`graspdemo calibrate --sim`: the paper's calibration, done in the simulated cell.

The robot carries a sphere of known radius on its flange (the paper's Figure 3) to N poses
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
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from app.calibration import DEFAULT_METHOD, PairSet, check_method, estimate, write_calibration
from app.calibration.calibration_file import DEFAULT_PATH
from app.calibration.metrics import paper_metric, rotation_error_deg, translation_error_mm
from app.calibration.ransac import DEFAULT_THRESHOLD_MM
from app.ik import ProductionSolver
from app.paths import REPO_ROOT
from app.sim import pinhole
from app.sim.config import CameraConfig, CellConfig, SphereToolConfig
from app.sim.sphere_fit import detect_sphere, hue_band_for
from app.sim.world import World

CANDIDATES = 600
TILT_DEG = 25.0  # the flange's z axis points at the camera within this angle
MIN_CLEARANCE_M = 0.05  # arm to belt, bins and floor at every chosen pose
PATH_CLEARANCE_M = 0.02  # ... and along the joint paths between them
IMAGE_MARGIN_PX = 8
MIN_VISIBLE_FRACTION = 0.6  # detected pixels / the full disc's, after the mask's erosion
MAX_PLAN_ATTEMPTS = 200
SPARE_POSES = 3  # planned beyond the asked-for count, visited only to replace frames that lost the sphere
COPLANAR_RATIO = 0.2  # smallest / largest singular value of the centred centres must exceed this
PAPER_METRIC_REPORTED = 1.788e-7
TARGETS = {  # the acceptance targets: (poses, depth noise [mm at 1 m]) -> (mm, deg)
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
        if not isinstance(self.poses, int) or self.poses < 4:
            raise ValueError(f"poses: got {self.poses!r}; expected an integer >= 4 (aTb needs 4 points)")
        if not (self.depth_noise_mm >= 0):
            raise ValueError(f"depth_noise_mm: got {self.depth_noise_mm!r}; expected a number >= 0")
        check_method(self.method)


@dataclass(frozen=True)
class PlannedPose:
    """q (n,) [rad]; the planned sphere centre (3,) [m]; whether the arm goes there via home;
    the smallest clearance [m] to the scenery on the joint path there."""

    q: np.ndarray
    centre_base_m: np.ndarray
    via_home: bool = False
    path_clearance_m: float = float("inf")


def _flange_pose(centre: np.ndarray, z_axis: np.ndarray, roll: float, offset_m: float) -> np.ndarray:
    """T_base_flange putting the sphere (offset_m along flange z) at ``centre`` with flange z = z_axis."""
    helper = np.array([0.0, 0.0, 1.0]) if abs(z_axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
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
    set is not coplanar. Raises ValueError if the candidates run out."""
    tool = world.config.sphere_tool
    cam = world.config.camera
    T_base_cam = pinhole.look_at(cam.eye_m, cam.target_m, cam.up)
    K = world.camera.K
    flange_solver = ProductionSolver(world.flange_chain, tolerance=1e-10, rng=rng)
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
        result = flange_solver.solve(_flange_pose(centres[k], z_axes[k], rolls[k], tool.offset_m), seed_q)
        if not result.success or world.arm_clearance(result.q) < MIN_CLEARANCE_M:
            continue
        chosen.append(PlannedPose(result.q, centres[k]))
    if len(chosen) < count:
        raise ValueError(f"calibration: found {len(chosen)} usable poses of {count} asked for; "
                         f"widen the {world.config.robot.model} calibration_region_m (app/sim/config.py) "
                         "or ask for fewer")
    pts = np.array([p.centre_base_m for p in chosen])
    sv = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
    if sv[-1] < COPLANAR_RATIO * sv[0]:
        raise ValueError(f"calibration: chosen centres are nearly coplanar (singular values {np.round(sv, 3)})")
    # Visit order: the nearest pose (smallest largest-joint change) whose straight joint path from
    # the current one stays clear of the scenery; if none is clear, the next one goes via home.
    route: list[PlannedPose] = []
    left, q = list(range(count)), seed_q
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


def _options(config: SimCalibrationConfig, pixels: np.ndarray) -> dict:
    if config.method in ("regression", "regression-orthonormal"):
        return {"anchor": config.anchor}
    if config.method == "umeyama-ransac":
        return {"threshold_mm": config.threshold_mm, "rng": np.random.default_rng(config.seed)}
    if config.method == "dlt":
        return {"pixels": pixels}
    return {}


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
        if np.min(np.linalg.norm(seen - pose.centre_base_m, axis=1)) < 0.05:
            continue
        yield replace(pose, via_home=True)  # the route was planned for the first set: go via home
        missing = config.poses - sum(r["used"] for r in rows)


def calibrate_in_sim(config: SimCalibrationConfig) -> tuple[dict, list, PairSet, object]:
    """Run the whole procedure; returns (report dict, frames, pairs, Calibration)."""
    camera = replace(config.camera, depth_noise_m_at_1m=config.depth_noise_mm / 1000.0, renderer=config.renderer)
    cell = replace(config.cell or CellConfig(), camera=camera, sphere_tool=config.sphere)
    rng = np.random.default_rng(config.seed)
    with World(cell, rng=rng) as world:
        poses = plan_poses(world, config.poses, rng)
        band = hue_band_for(config.sphere.rgb)
        T_flange_sphere = world.sphere_tool.T_flange_sphere
        rows, frames = [], []
        for k, pose in enumerate(_with_spares(world, poses, config, rows)):
            if pose.via_home:
                world.arm.move_joints(world.config.arm.home_q)
            move = world.arm.move_joints(pose.q)
            frame = world.camera.render(world.steps)
            detection = detect_sphere(frame.rgb, frame.depth_m, frame.K, config.sphere.radius_m, band)
            q = world.arm.q()
            centre_fk = (world.flange_chain.forward(q) @ T_flange_sphere)[:3, 3]
            centre_true = world.sphere_tool.centre_base()
            centre_cam_true = pinhole.transform_points(frame.T_cam_base, centre_true)[0]
            r_px = frame.K[0, 0] * config.sphere.radius_m / centre_cam_true[2]
            visible = detection.n_points / (np.pi * r_px ** 2) if detection.found else 0.0
            rows.append({
                "pose": k, "q": q.tolist(), "settled": move.ok, "via_home": pose.via_home,
                "path_clearance_m": pose.path_clearance_m,
                "robot_m": centre_fk.tolist(), "camera_m": detection.centre_cam_m.tolist(),
                "camera_true_m": centre_cam_true.tolist(), "pixel": detection.pixel.tolist(),
                "pixels_used": detection.n_points, "visible_fraction": float(visible),
                "fit_rms_mm": 1000.0 * detection.rms_residual_m,
                "detection_error_mm": 1000.0 * float(np.linalg.norm(detection.centre_cam_m - centre_cam_true)),
                "fk_error_mm": 1000.0 * float(np.linalg.norm(centre_fk - centre_true)),
                "used": bool(detection.found and visible >= MIN_VISIBLE_FRACTION),
            })
            frames.append((frame, detection))
        T_cam_base_true = frames[0][0].T_cam_base
        renderer, fps = world.renderer, world.camera.fps
    used = [r for r in rows if r["used"]]
    if len(used) < 4:
        raise ValueError(f"calibration: the sphere was found in only {len(used)} of {len(rows)} frames; need 4")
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
        "paper_metric_reported": PAPER_METRIC_REPORTED,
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


def write_frames_png(path, frames, rows, radius_m: float, columns: int = 5) -> Path:
    """A mosaic of the calibration frames, each with the detected centre (cross, mask outline)
    and an enlarged crop around the sphere."""
    import cv2

    tiles = []
    for (frame, det), row in zip(frames, rows):
        img = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR)
        H, W = img.shape[:2]
        if det.found:
            contours, _ = cv2.findContours(det.mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            cv2.drawContours(img, contours, -1, (255, 0, 255), 1)
            u, v = (int(round(x)) for x in det.pixel)
            cv2.drawMarker(img, (u, v), (0, 0, 255), cv2.MARKER_CROSS, 12, 1)
            half = 40
            u0, v0 = int(np.clip(u - half, 0, W - 2 * half)), int(np.clip(v - half, 0, H - 2 * half))
            crop = cv2.resize(img[v0:v0 + 2 * half, u0:u0 + 2 * half], (4 * half, 4 * half),
                              interpolation=cv2.INTER_NEAREST)
        else:
            crop = np.zeros((160, 160, 3), np.uint8)
        tile = cv2.resize(img, (W // 2, H // 2), interpolation=cv2.INTER_AREA)
        tile[:crop.shape[0], -crop.shape[1]:] = crop[:tile.shape[0], :tile.shape[1]]
        label = f"{row['pose']}: {row['detection_error_mm']:.3f} mm" if det.found else f"{row['pose']}: not found"
        cv2.putText(tile, label, (6, tile.shape[0] - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1)
        tiles.append(tile)
    blank = np.zeros_like(tiles[0])
    while len(tiles) % columns:
        tiles.append(blank)
    grid = np.concatenate([np.concatenate(tiles[i:i + columns], axis=1) for i in range(0, len(tiles), columns)])
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), grid)
    return path


def default_png(config: SimCalibrationConfig) -> Path:
    return REPO_ROOT / "out" / (f"sim_calibration_seed{config.seed}_poses{config.poses}"
                                f"_noise{config.depth_noise_mm:g}mm.png")


def _verdict(report: dict) -> str:
    t = report["target"]
    if t is None:
        return "no target for this setting"
    ok = report["translation_error_mm"] <= t["translation_mm"] and report["rotation_error_deg"] <= t["rotation_deg"]
    return f"{'met' if ok else 'NOT met'} (target <= {t['translation_mm']} mm and <= {t['rotation_deg']} deg)"


def run_sim_calibration(config: SimCalibrationConfig, out=DEFAULT_PATH, png=None, as_json: bool = False) -> dict:
    """Calibrate in the cell, write the calibration file and the frames PNG, print the report."""
    report, frames, pairs, calibration = calibrate_in_sim(config)
    options = {k: v for k, v in (("anchor", config.anchor), ("threshold_mm", config.threshold_mm),
                                 ("seed", config.seed)) if k != "anchor" or config.method.startswith("regression")}
    out_path = write_calibration(out, calibration, pairs, options=options)
    png_path = write_frames_png(png or default_png(config), frames, report["per_pose"], config.sphere.radius_m)
    report["out"], report["png"] = str(out_path), str(png_path)
    if as_json:
        print(json.dumps(report))
        return report
    r = report
    print(f"calibration in the simulated cell: {r['poses_used']}/{r['poses']} poses, method {r['method']}, "
          f"depth noise {r['depth_noise_mm_at_1m']:g} mm at 1 m, seed {r['seed']}")
    print(f"renderer {r['renderer']}, {r['fps']:.1f} frames/s")
    print("  pose  pixels  visible  fit rms [mm]  centre error [mm]  robot centre [m]")
    for row in r["per_pose"]:
        centre = np.round(row["robot_m"], 3).tolist()
        print(f"  {row['pose']:>4}  {row['pixels_used']:>6}  {row['visible_fraction']:>7.2f}"
              f"  {row['fit_rms_mm']:>12.3f}  {row['detection_error_mm']:>17.3f}  {centre}"
              f"{'' if row['used'] else '  (not used)'}")
    print("T_cam_base (aTb) estimated [m]")
    print("\n".join("  [" + "  ".join(f"{v:>10.6f}" for v in row) + " ]" for row in r["T_cam_base"]))
    print(f"error against the simulator's camera pose: {r['translation_error_mm']:.4f} mm, "
          f"{r['rotation_error_deg']:.5f} deg, paper metric {r['paper_metric']:.3e}: {_verdict(r)}")
    e = r["exact_centres"]
    print(f"same computation fed the exact sphere centres: {e['translation_error_mm']:.2e} mm, "
          f"{e['rotation_error_deg']:.2e} deg, paper metric {e['paper_metric']:.3e} "
          f"(the paper reports {PAPER_METRIC_REPORTED:.3e})")
    print(f"wrote {out_path} and {png_path}")
    return report
