"""`graspdemo grasp-bench`: time grasp planning from the point cloud on clouds the cell renders."""

from __future__ import annotations

import json

FIGURE_CLASSES = ("mug", "box")
PAD_DRAWN_M = 0.06  # the lower part of each pad drawn (the whole 12 cm hides the object)


def register(sub) -> None:
    p = sub.add_parser(
        "grasp-bench", help="median/p90 time of grasp planning (normals + sampling + scoring, no IK) on sim clouds",
        description="Spawns the objects side by side on the stopped belt at the pick zone, renders one frame, makes "
        "each object's cloud from its segmentation mask (pipelines.perception.object_cloud) and times "
        "pipelines.grasp_planner.plan_grasp on each (docs/perception.md, Grasp planning from the point cloud).")
    p.add_argument("--classes", default="box,cylinder,duck,mug,lego", metavar="C,C,...",
                   help="objects to spawn, one each (default %(default)s)")
    p.add_argument("--repeats", type=int, default=20, help="timed calls per object (default %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="(default %(default)s)")
    p.add_argument("--renderer", choices=("auto", "egl", "tiny"), default="auto", help="(default %(default)s)")
    p.add_argument("--figure", metavar="PATH", help="write a PNG of the best candidates on a mug's and a box's cloud")
    p.add_argument("--top", type=int, default=4, help="candidates drawn per object in the figure (default %(default)s)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args) -> int:
    from pipelines.grasp_planner import benchmark, sim_clouds

    classes = tuple(c for c in args.classes.split(",") if c)
    if not classes:
        raise ValueError(f"--classes: got {args.classes!r}; expected comma-separated class names")
    if args.repeats < 1:
        raise ValueError(f"--repeats: got {args.repeats}; expected >= 1")
    wanted = classes + tuple(c for c in FIGURE_CLASSES if args.figure and c not in classes)
    clouds = sim_clouds(wanted, seed=args.seed, renderer=args.renderer)
    result = benchmark([c for c in clouds if c.class_name in classes], repeats=args.repeats, seed=args.seed)
    if args.figure:
        write_figure([c for c in clouds if c.class_name in FIGURE_CLASSES], args.figure, args.top, args.seed)
        result["figure"] = args.figure
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"grasp planning on {result['objects']} objects ({', '.join(classes)}), {result['calls']} calls, "
          f"median {result['points_median']:.0f} points per cloud:")
    print(f"  median {result['median_ms']:.1f} ms, p90 {result['p90_ms']:.1f} ms per object; "
          f"median {result['candidates_median']:.0f} feasible candidates")
    if args.figure:
        print(f"  figure: {args.figure}")
    return 0


def write_figure(clouds, path: str, top: int, seed: int) -> None:
    """PNG: each cloud (coloured by height) with its ``top`` best candidates, each drawn as its two
    pads' inner faces (open to the grasp width) and its approach axis, best in the darkest colour."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from app import antipodal
    from app.antipodal import plan_grasps
    from pipelines.grasp_planner import SCENE_VOXEL_M, estimate_normals, thin

    fig = plt.figure(figsize=(5.2 * len(clouds), 5.0))
    for k, c in enumerate(clouds):
        ax = fig.add_subplot(1, len(clouds), k + 1, projection="3d")
        pts, normals = estimate_normals(c.points_base, c.camera_position_base)
        found = plan_grasps(pts, normals, np.random.default_rng(seed), scene_points_base=thin(c.scene_points_base,
                            SCENE_VOXEL_M), support_z_m=c.support_z_m)
        ax.scatter(*pts.T, c=pts[:, 2], cmap="Greys", s=3, depthshade=False)
        colours = plt.cm.plasma(np.linspace(0.0, 0.75, max(1, min(top, len(found)))))
        tip = antipodal.FINGERTIP_BEYOND_TCP_M
        hx = antipodal.FINGER_WIDTH_M / 2
        for rank, (cand, colour) in enumerate(zip(found[:top], colours)):
            T = cand.T_base_tcp
            for side in (1.0, -1.0):
                y = side * cand.width_m / 2
                face = np.array([[-hx, y, tip], [hx, y, tip], [hx, y, tip - PAD_DRAWN_M], [-hx, y, tip - PAD_DRAWN_M],
                                 [-hx, y, tip]])
                ax.plot(*(face @ T[:3, :3].T + T[:3, 3]).T, color=colour, lw=2.2 if rank == 0 else 1.2)
            axis = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -0.08]]) @ T[:3, :3].T + T[:3, 3]
            ax.plot(*axis.T, color=colour, lw=1.0, ls="--")
        centre = pts.mean(axis=0)
        half = 0.09
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(c.support_z_m, c.support_z_m + 2 * half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=40, azim=25)  # roughly from the camera's side (it looks down from +x)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        best = found[0] if found else None
        title = f"{c.class_name}: {len(pts)} points, {len(found)} feasible"
        if best is not None:
            title += f"\nbest: {best.family}, width {1e3 * best.width_m:.0f} mm, tilt {best.tilt_deg:.0f} deg"
        ax.set_title(title, fontsize=9)
    fig.suptitle(f"grasp candidates on rendered clouds (best {top}, seed {seed}; pads drawn at the grasp width)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
