"""The cell's overview camera, framed from the cell's own geometry, and the overview picture
(docs/cell.png): that view beside the RGB-D camera's frame.

:func:`overview_pose` looks at the cell from above its upstream end, beyond the belt's far side
from the robot, from as close as keeps the belt (feed to the far end, pick zone), every bin and the robot
(base and arm at home) in the frame; the episode video uses it.

    python -m pipelines.cell_overview [--out docs/cell.png] [--seed 0]
"""

from __future__ import annotations

import argparse

import numpy as np

from app.paths import REPO_ROOT
from app.sim import CellConfig, World, pinhole
from app.sim.arm import top_down_pose
from app.sim.camera import render_rgbd

OVERVIEW_FOVY_DEG = 45.0
OVERVIEW_ELEVATION_DEG = 50.0  # the viewing direction above the floor plan
OVERVIEW_MARGIN = 0.04  # share of the half-width and half-height kept free at the frame's edges
ARM_HEADROOM_M = 0.25  # above the arm's joints at home, for the links around them
OVERVIEW_SIZE_PX = (960, 720)
SETTLE_STEPS = 1200  # the belt carries the objects on before the picture is taken
OVERVIEW_OBJECTS, OVERVIEW_SPACING_M = 8, 0.35


def cell_points(world) -> np.ndarray:
    """(N, 3) [m], base frame: what the overview must show. The belt's corners at the floor and at
    its top (the feed end and the far end, so the pick zone between), every bin's corners from the
    floor to the rim (walls included), and the robot: its base on the floor, and ARM_HEADROOM_M
    above each joint and the TCP at home (for the links around them)."""
    points = []
    c = world.conveyor
    if c is not None:
        half_l, half_w = c.config.length_m / 2, c.config.width_m / 2
        centre = c.pick_point - c.config.pick_offset_m * c.direction
        for a in (-half_l, half_l):
            for b in (-half_w, half_w):
                top = centre + a * c.direction + b * c.lateral
                points += [top, [top[0], top[1], 0.0]]
    for b in world.bins.values():
        hx, hy = b.inner_size_m[0] / 2 + b.wall_m, b.inner_size_m[1] / 2 + b.wall_m
        for dx in (-hx, hx):
            for dy in (-hy, hy):
                for z in (0.0, b.rim_height_m):
                    points.append([b.centre_xy_m[0] + dx, b.centre_xy_m[1] + dy, z])
    x0, y0 = world.config.robot.profile.joint1_xy_m
    points.append([x0, y0, 0.0])
    home = np.asarray(world.config.arm.home_q, dtype=float)
    frames, T_tip = world.chain.joint_frames(home)
    for T in (*frames, T_tip):
        points.append(T[:3, 3] + [0.0, 0.0, ARM_HEADROOM_M])
    return np.asarray(points, dtype=float)


def overview_direction(world, elevation_deg: float = OVERVIEW_ELEVATION_DEG) -> np.ndarray:
    """Unit vector (3,) from the cell towards the overview camera: back along the belt (upstream)
    and out over its far side from the robot, ``elevation_deg`` above the floor plan: the belt in
    front, the arm and the bins behind it, none hiding another."""
    c = world.conveyor
    x0, y0 = world.config.robot.profile.joint1_xy_m
    if c is None:
        horizontal = np.array([-1.0, -1.0])
    else:
        to_robot = np.array([x0, y0]) - c.pick_point[:2]
        to_robot = to_robot - (to_robot @ c.direction[:2]) * c.direction[:2]
        norm = np.linalg.norm(to_robot)
        side = to_robot / norm if norm > 1e-9 else c.lateral[:2]
        horizontal = -c.direction[:2] - 0.75 * side
    horizontal = horizontal / np.linalg.norm(horizontal)
    e = np.radians(elevation_deg)
    return np.array([np.cos(e) * horizontal[0], np.cos(e) * horizontal[1], np.sin(e)])


def frame_points(points, direction, width_px: int, height_px: int, fovy_deg: float,
                 margin: float = OVERVIEW_MARGIN, iterations: int = 6) -> np.ndarray:
    """(4, 4) T_base_view, OpenCV axes: a camera looking along ``-direction`` (unit, (3,)) from as
    close as keeps every point of ``points`` (N, 3) [m] inside a ``width_px`` x ``height_px`` frame
    of vertical field of view ``fovy_deg``, ``margin`` of each half-extent left free, the points'
    projection centred in the frame."""
    pts = np.asarray(points, dtype=float)
    u = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    tan_y = np.tan(np.radians(fovy_deg) / 2) * (1.0 - margin)
    tan_x = np.tan(np.radians(fovy_deg) / 2) * width_px / height_px * (1.0 - margin)
    target = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    R = pinhole.look_at(target + u, target)[:3, :3]
    right, down, forward = R[:, 0], R[:, 1], R[:, 2]
    for _ in range(iterations):
        rel = pts - target
        x, y, z = rel @ right, rel @ down, rel @ forward
        # Every point in view: |x| <= (z + D) tan_x and |y| <= (z + D) tan_y, so D is a maximum.
        distance = float(np.max(np.maximum(np.abs(x) / tan_x, np.abs(y) / tan_y) - z))
        a, b = x / (z + distance), y / (z + distance)
        depth = float(np.mean(z + distance))
        target = target + right * depth * (a.max() + a.min()) / 2 + down * depth * (b.max() + b.min()) / 2
    rel = pts - target
    distance = float(np.max(np.maximum(np.abs(rel @ right) / tan_x, np.abs(rel @ down) / tan_y) - rel @ forward))
    return pinhole.look_at(target + distance * u, target)


def overview_pose(world, width_px: int, height_px: int, fovy_deg: float = OVERVIEW_FOVY_DEG) -> np.ndarray:
    """(4, 4) T_base_view of the overview camera for a ``width_px`` x ``height_px`` frame of this
    world's cell (:func:`cell_points`, :func:`overview_direction`, :func:`frame_points`)."""
    return frame_points(cell_points(world), overview_direction(world), width_px, height_px, fovy_deg)


def render_overview(out, seed: int = 0) -> dict:
    import cv2

    with World(CellConfig(), rng=np.random.default_rng(seed)) as world:
        c = world.conveyor
        for i in range(OVERVIEW_OBJECTS):  # along the belt from its feed end, the classes in turn
            world.spawn(world.config.classes[i % len(world.config.classes)],
                        c.spawn_point[:2] + OVERVIEW_SPACING_M * i * c.direction[:2])
        world.step(SETTLE_STEPS)
        move = world.arm.move_to_pose(top_down_pose(world.conveyor.pick_point + [0.0, 0.0, 0.35]))
        frame = world.camera.render(world.steps)
        W, H = OVERVIEW_SIZE_PX
        T_view = overview_pose(world, W, H)
        overview, _, _ = render_rgbd(world.sim, world.renderer, pinhole.view_matrix_gl(T_view),
                                     pinhole.projection_matrix_gl(W, H, OVERVIEW_FOVY_DEG, 0.1, 20.0), W, H, 0.1, 20.0)
        # Mark the RGB-D camera's optical centre in the overview.
        K_view = pinhole.intrinsics(W, H, OVERVIEW_FOVY_DEG)
        eye_uv, _ = pinhole.project(K_view, pinhole.transform_points(np.linalg.inv(T_view), frame.T_base_cam[:3, 3]))
        overview = cv2.cvtColor(overview, cv2.COLOR_RGB2BGR)
        u, v = (int(round(x)) for x in eye_uv[0])
        cv2.circle(overview, (u, v), 10, (0, 0, 255), 2)
        (text_w, _), _ = cv2.getTextSize("RGB-D camera", cv2.FONT_HERSHEY_SIMPLEX, 0.6, 2)
        x = u + 14 if u + 14 + text_w < W else u - 14 - text_w  # the label inside the picture
        cv2.putText(overview, "RGB-D camera", (x, v + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 255), 2)
        pick_uv, _ = pinhole.project(K_view, pinhole.transform_points(np.linalg.inv(T_view), world.conveyor.pick_point))
        pu, pv = (int(round(x)) for x in pick_uv[0])
        cv2.drawMarker(overview, (pu, pv), (0, 200, 255), cv2.MARKER_TILTED_CROSS, 14, 2)
        cv2.putText(overview, "pick zone", (pu + 12, pv + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 120, 200), 2)
        for name, b in world.bins.items():
            bu, bv = (int(round(x)) for x in pinhole.project(
                K_view, pinhole.transform_points(np.linalg.inv(T_view), [*b.centre_xy_m, b.rim_height_m]))[0][0])
            cv2.putText(overview, f"bin: {name}", (bu - 40, bv - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (20, 20, 20), 1)
        view = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR)
        scale = H / view.shape[0]
        view = cv2.resize(view, (int(view.shape[1] * scale), H), interpolation=cv2.INTER_AREA)
        cv2.putText(view, f"camera frame ({frame.rgb.shape[1]}x{frame.rgb.shape[0]}, {frame.renderer})", (12, 28),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2)
        cv2.putText(overview, f"cell overview, seed {seed}", (12, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (20, 20, 20), 2)
        image = np.concatenate([overview, view], axis=1)
        cv2.imwrite(str(out), image)
        return {"out": str(out), "renderer": world.renderer, "arm_move": move.reason or "ok",
                "objects": len(world.objects)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default=str(REPO_ROOT / "docs" / "cell.png"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    print(render_overview(args.out, args.seed))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
