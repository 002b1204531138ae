"""An overview picture of the cell (docs/cell.png): a bird's-eye view beside the RGB-D camera's frame.

    python -m pipelines.cell_overview [--out docs/cell.png] [--seed 0]
"""

from __future__ import annotations

import argparse

import numpy as np

from app.paths import REPO_ROOT
from app.sim import CellConfig, SpawnSchedule, World, pinhole
from app.sim.arm import top_down_pose
from app.sim.camera import render_rgbd

OVERVIEW_EYE_M = (-1.6, -3.6, 3.4)
OVERVIEW_TARGET_M = (0.4, 0.0, 0.6)
OVERVIEW_FOVY_DEG = 55.0
OVERVIEW_SIZE_PX = (960, 720)
SETTLE_STEPS = 1200  # objects flow onto the belt before the picture is taken


def render_overview(out, seed: int = 0) -> dict:
    import cv2

    with World(CellConfig(), rng=np.random.default_rng(seed)) as world:
        world.schedule(SpawnSchedule(count=8, spacing_m=0.35))
        world.step(SETTLE_STEPS)
        move = world.arm.move_to_pose(top_down_pose(world.conveyor.pick_point + [0.0, 0.0, 0.35]))
        frame = world.camera.render(world.steps)
        W, H = OVERVIEW_SIZE_PX
        T_view = pinhole.look_at(OVERVIEW_EYE_M, OVERVIEW_TARGET_M)
        overview, _, _ = render_rgbd(world.sim, world.renderer, pinhole.view_matrix_gl(T_view),
                                     pinhole.projection_matrix_gl(W, H, OVERVIEW_FOVY_DEG, 0.1, 20.0), W, H, 0.1, 20.0)
        # Mark the RGB-D camera's optical centre in the overview.
        K_view = pinhole.intrinsics(W, H, OVERVIEW_FOVY_DEG)
        eye_uv, _ = pinhole.project(K_view, pinhole.transform_points(np.linalg.inv(T_view), frame.T_base_cam[:3, 3]))
        overview = cv2.cvtColor(overview, cv2.COLOR_RGB2BGR)
        u, v = (int(round(x)) for x in eye_uv[0])
        cv2.circle(overview, (u, v), 10, (0, 0, 255), 2)
        cv2.putText(overview, "RGB-D camera", (u + 14, v + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 255), 2)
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
