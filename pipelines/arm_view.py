"""What the camera sees of the arm and of the belt, from the calibration and a frame's K and size.

The tracking cycle takes its frames while the arm is out of the camera's view, after each
release. Where the stretch of belt the camera sees upstream of the arm's reach is shorter than
the belt could travel from one frame to the end of the follow after the next, an object may come
into view and pass out of reach between two frames (a short arm's window: the iiwa's). The cycle
then stops the belt at the start of the carry and takes a frame as soon as the arm and the
object it holds have left the belt's outline in the image (:func:`first_clear_of_belt`: the
frame may show them beside the belt, where no track starts), and decides the belt on it.
"""

from __future__ import annotations

import numpy as np

from app.sim import pinhole

# The forearm, the wrist, the gripper and a held object lie within this distance [m] of the
# chain's axis from FIRST_SEEN_JOINT on (the IRB 4600's forearm is about 0.25 m across, the
# gripper with a held object about 0.2 m).
ARM_RADIUS_M = 0.3
FIRST_SEEN_JOINT = 2  # axis 3 (the elbow) to the TCP: the part of the arm that swings over the belt
SAMPLES_PER_LINK = 4  # points along each link between joint origins
PATH_STRIDE = 6  # a path's samples checked every this many physics steps
OBJECT_HEIGHT_M = 0.2  # the belt's outline in the image reaches this high above its top


def arm_points(chain, q) -> np.ndarray:
    """(N, 3) points [m] along the arm at ``q``: the joint origins from FIRST_SEEN_JOINT on, the
    TCP, and SAMPLES_PER_LINK points along each link between them."""
    frames, T_tip = chain.joint_frames(q)
    nodes = np.vstack([frames[FIRST_SEEN_JOINT:, :3, 3], T_tip[:3, 3]])
    s = np.linspace(0.0, 1.0, SAMPLES_PER_LINK + 1)[:-1, None]
    segments = [a + s * (b - a) for a, b in zip(nodes[:-1], nodes[1:])]
    return np.vstack([*segments, nodes[-1:]])


def belt_outline_px(belt, K, T_cam_base, from_m: float, ahead_m: float,
                    height_m: float = OBJECT_HEIGHT_M) -> np.ndarray:
    """(M, 2) float32 convex outline [px] of the belt's tracked stretch (``from_m`` upstream to
    ``ahead_m`` downstream of the pick line, the belt's width, from its top to ``height_m`` above
    it) in the image. ``belt``: pipelines.cell_interface.BeltGeometry."""
    import cv2

    w = belt.width_m / 2
    corners = [belt.pick_point + a * belt.direction + c * belt.lateral + np.array([0.0, 0.0, h])
               for a in (-from_m, ahead_m) for c in (-w, w) for h in (0.0, height_m)]
    uv, _ = pinhole.project(K, pinhole.transform_points(T_cam_base, corners))
    return cv2.convexHull(uv.astype(np.float32)).reshape(-1, 2)


def arm_over_belt(chain, q, K, T_cam_base, outline_px, radius_m: float = ARM_RADIUS_M) -> bool:
    """Whether any part of the arm at ``q`` (:func:`arm_points`, ``radius_m`` around them) shows
    over the belt's outline in the image (:func:`belt_outline_px`): where a frame could see the
    arm or a held object among the objects on the belt."""
    import cv2

    cam = pinhole.transform_points(T_cam_base, arm_points(chain, q))
    if np.any(cam[:, 2] < radius_m):
        return True  # at the camera, or behind it
    uv, z = pinhole.project(K, cam)
    grow = K[0, 0] * radius_m / z
    outline = outline_px.reshape(-1, 1, 2)
    return any(cv2.pointPolygonTest(outline, (float(u), float(v)), True) > -g for (u, v), g in zip(uv, grow))


def first_clear_of_belt(chain, positions, K, T_cam_base, outline_px, stride: int = PATH_STRIDE) -> int | None:
    """The first sample index of a joint path ``positions`` (steps, n) from which the arm stays
    clear of the belt's outline in the image to the path's end (checked every ``stride`` samples
    and at the last), None when it is over the belt at the end."""
    n = len(positions)
    first = None
    for k in reversed(sorted({*range(0, n, stride), n - 1})):
        if arm_over_belt(chain, positions[k], K, T_cam_base, outline_px):
            break
        first = k
    return first


def view_start_m(belt, K, size_hw, T_cam_base, from_m: float, margin_px: float = 0.0) -> float:
    """The most upstream point [m along the belt from the pick line, >= -``from_m``] of the belt's
    centre line that lies in the frame, ``margin_px`` inside its edges; +inf when none up to the
    pick line does. ``belt``: pipelines.cell_interface.BeltGeometry."""
    H, W = size_hw
    for along in np.arange(-from_m, 1e-9, 0.01):
        p = belt.pick_point + along * belt.direction
        uv, z = pinhole.project(K, pinhole.transform_points(T_cam_base, p[None]))
        u, v = uv[0]
        if z[0] > 0 and margin_px <= u < W - margin_px and margin_px <= v < H - margin_px:
            return float(along)
    return float("inf")
