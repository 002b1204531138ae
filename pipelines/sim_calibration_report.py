"""What `graspdemo calibrate --sim` leaves behind: the calibration file, a PNG mosaic of the
frames with the detected sphere, and the console report (or one JSON object).

The procedure itself is pipelines/sim_calibration.py (SimCalibrationConfig, calibrate_in_sim).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from app.calibration import write_calibration
from app.calibration.calibration_file import DEFAULT_PATH
from app.paper import PAPER_REPORTED_METRIC
from app.paths import REPO_ROOT
from pipelines.sim_calibration import SimCalibrationConfig, calibrate_in_sim

MOSAIC_COLUMNS = 5
CROP_HALF_PX = 40  # the enlarged crop spans 2 * CROP_HALF_PX pixels around the detected centre ...
CROP_ZOOM = 2  # ... shown this many times larger in the tile's corner
MARKER_PX = 12
LABEL_SCALE = 0.5


def write_frames_png(path, frames, rows, radius_m: float, columns: int = MOSAIC_COLUMNS) -> Path:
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
            cv2.drawMarker(img, (u, v), (0, 0, 255), cv2.MARKER_CROSS, MARKER_PX, 1)
            half = CROP_HALF_PX
            u0, v0 = int(np.clip(u - half, 0, W - 2 * half)), int(np.clip(v - half, 0, H - 2 * half))
            crop = cv2.resize(img[v0:v0 + 2 * half, u0:u0 + 2 * half], (2 * CROP_ZOOM * half, 2 * CROP_ZOOM * half),
                              interpolation=cv2.INTER_NEAREST)
        else:
            crop = np.zeros((2 * CROP_ZOOM * CROP_HALF_PX, 2 * CROP_ZOOM * CROP_HALF_PX, 3), np.uint8)
        tile = cv2.resize(img, (W // 2, H // 2), interpolation=cv2.INTER_AREA)
        tile[:crop.shape[0], -crop.shape[1]:] = crop[:tile.shape[0], :tile.shape[1]]
        label = f"{row['pose']}: {row['detection_error_mm']:.3f} mm" if det.found else f"{row['pose']}: not found"
        cv2.putText(tile, label, (6, tile.shape[0] - 8), cv2.FONT_HERSHEY_SIMPLEX, LABEL_SCALE, (255, 255, 255), 1)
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
    """out/sim_calibration_seed<S>_poses<N>_noise<D>mm.png under the repository."""
    return REPO_ROOT / "out" / (f"sim_calibration_seed{config.seed}_poses{config.poses}"
                                f"_noise{config.depth_noise_mm:g}mm.png")


def _verdict(report: dict) -> str:
    """The errors against the setting's accuracy limit (TARGETS), in words."""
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
          f"(the paper reports {PAPER_REPORTED_METRIC:.3e})")
    print(f"wrote {out_path} and {png_path}")
    return report
