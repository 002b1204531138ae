"""The parallel-jaw gripper as boxes in candidate TCP frames, and point columns against them (pure numpy).

The grasp planner (app/antipodal.py) checks each candidate's jaws against the object's and the
scene's points: a point counts with the column under it down to the support plane (what a
camera above cannot see past), so a finger cannot go under a mug's handle. Everything here is
vectorised over points (N) and candidates (C).

Frames: TCP z is the approach direction, TCP y the closing axis, x = y cross z. Lengths in [m].
"""

from __future__ import annotations

import numpy as np

from app.kinematics.urdf_export import GRIPPER

MAX_WIDTH_M = 2 * GRIPPER.finger_travel  # 0.12: the fingers' full opening
# Gripper geometry in the TCP frame (from the URDF's boxes): each finger pad is FINGER_WIDTH_M
# along x, FINGER_THICKNESS_M along y (outside the opening) and FINGER_DEPTH_M along z, its tip
# FINGERTIP_BEYOND_TCP_M past the TCP; the palm sits behind the fingers.
FINGER_WIDTH_M = GRIPPER.finger_size[0]
FINGER_THICKNESS_M = GRIPPER.finger_size[1]
FINGER_DEPTH_M = GRIPPER.finger_size[2]
FINGERTIP_BEYOND_TCP_M = GRIPPER.palm_size[2] + GRIPPER.finger_size[2] - GRIPPER.tcp_depth
PALM_SIZE_M = GRIPPER.palm_size
PAD_MARGIN_M = 0.003  # the pads' boxes grown by this along x for collisions (their edges)
# The arm's wrist (the IRB 4600's link-6 capsule, radius 69 mm along the tool axis, and link 5's
# behind it) comes within 44 mm of the TCP between the fingers, at every approach the cell uses
# (measured with PyBullet's closest points against an 18 cm box behind the TCP; checked by
# tests/test_wrist_reach.py). The object and the scene keep WRIST_REACH_M + PAD_MARGIN_M = 38 mm
# off it: a 6 mm margin for the depth noise of the object's top.
WRIST_REACH_M = 0.035
WRIST_RADIUS_M = 0.092
WRIST_LENGTH_M = 0.3
CONTACT_GAP_M = 0.002  # a point this far past a contact, between the open pads, is in the way

MIN_SUPPORT_CLEARANCE_M = 0.003  # the fingertips' least height above the support plane
OBJECT_COLLISION_POINTS = 2  # tolerated stray object points in the jaws (depth noise)
# The jaws go in open wider than the checked opening where nothing is in the way: each finger
# up to this much more [m], the widest step whose pads meet no scene point, at most
# OBJECT_COLLISION_POINTS of the object's own, and keep the tips above the support plane.
OPENING_STEPS_M = (0.005, 0.01, 0.015, 0.02, 0.03, 0.045)



def in_frames(P, origin, R):
    """Coordinates x, y, z, each (N, C) float32, of points P (N, 3) in C frames (origins (C, 3),
    axes R (C, 3, 3)). Single precision: millimetres matter here, and it halves the memory traffic
    of the (N, C) arrays that dominate the time."""
    P32 = P.astype(np.float32)
    return [P32 @ R[:, :, j].T.astype(np.float32) - np.einsum("ck,ck->c", origin, R[:, :, j]).astype(np.float32)
            for j in range(3)]


def gripper_boxes(open_w, width):
    """Per candidate, the boxes (lo, hi) in the TCP frame, each (C, 3), that the object and the scene
    must keep out of: each finger pad (grown by PAD_MARGIN_M along x) with the gap it closes
    beyond the contact (from CONTACT_GAP_M past it), and the palm, which also covers what the
    fingers sweep on the way in, and the wrist behind it."""
    C = len(open_w)
    tip, hx = FINGERTIP_BEYOND_TCP_M, FINGER_WIDTH_M / 2 + PAD_MARGIN_M
    inner = np.minimum(width / 2 + CONTACT_GAP_M, open_w / 2)
    outer = open_w / 2 + FINGER_THICKNESS_M
    x_lo, x_hi, z_lo, z_hi = np.full(C, -hx), np.full(C, hx), np.full(C, tip - FINGER_DEPTH_M), np.full(C, tip)
    right = (np.column_stack([x_lo, inner, z_lo]), np.column_stack([x_hi, outer, z_hi]))
    left = (np.column_stack([x_lo, -outer, z_lo]), np.column_stack([x_hi, -inner, z_hi]))
    px, py, _ = np.array(PALM_SIZE_M) / 2
    front = max(tip - FINGER_DEPTH_M, -WRIST_REACH_M - PAD_MARGIN_M)  # the palm's front, or the wrist's (nearer)
    px, py = max(px, WRIST_RADIUS_M), max(py, WRIST_RADIUS_M)
    palm = (np.tile([-px, -py, -WRIST_LENGTH_M], (C, 1)), np.tile([px, py, front], (C, 1)))
    return [right, left, palm]


def columns_enter(q, drop, depth, boxes):
    """(N, C): whether the segment from each point q down its column (``drop`` (C, 3), the base's
    -z in each TCP frame, for ``depth`` (N,) [m]) meets any of ``boxes`` ((lo, hi), each (C, 3)):
    slab method, a zero drop component made tiny (1e-6: the columns are at most a few decimetres
    long) so that no branch is needed."""
    inv = [(1.0 / np.where(np.abs(drop[:, k]) < 1e-6, 1e-6, drop[:, k])).astype(np.float32) for k in range(3)]
    scaled = [q[k] * inv[k][None, :] for k in range(3)]
    hit = np.zeros(q[0].shape, bool)
    for lo, hi in boxes:
        s_lo = np.zeros(q[0].shape, np.float32)
        s_hi = np.broadcast_to(depth.astype(np.float32)[:, None], q[0].shape)
        for k in range(3):
            t1 = (lo[:, k] * inv[k]).astype(np.float32)[None, :] - scaled[k]
            t2 = (hi[:, k] * inv[k]).astype(np.float32)[None, :] - scaled[k]
            s_lo = np.maximum(s_lo, np.minimum(t1, t2))
            s_hi = np.minimum(s_hi, np.maximum(t1, t2))
        hit |= s_lo <= s_hi
    return hit


def free_opening(q, drop, depth, q_scene, depth_scene, open_w, width, feasible, tip_height_of):
    """(C,): each finger's opening [m] from the TCP: half the checked opening ``open_w``, widened
    step by step (OPENING_STEPS_M, the full stroke at most) while the pads' boxes, each point with
    its column, meet at most OBJECT_COLLISION_POINTS object points (``q``, ``depth``) and no scene
    point (``q_scene``, ``depth_scene``, or None), and ``tip_height_of(k, opening_w)`` (the lowest
    fingertip's height above the support plane for candidates ``k``) stays at least
    MIN_SUPPORT_CLEARANCE_M; only ``feasible`` candidates are widened. The boxes only grow
    outwards with the opening: the first step that fails ends the widening."""
    opening = open_w / 2
    going = np.asarray(feasible, bool).copy()
    for extra in OPENING_STEPS_M:
        k = np.flatnonzero(going)
        if not len(k):
            break
        wide = np.minimum(open_w[k] + 2 * extra, MAX_WIDTH_M)
        pads = [(lo, hi) for lo, hi in gripper_boxes(wide, width[k])[:2]]
        ok = columns_enter(tuple(a[:, k] for a in q), drop[k], depth, pads).sum(axis=0) <= OBJECT_COLLISION_POINTS
        if q_scene is not None:
            ok &= ~columns_enter(tuple(a[:, k] for a in q_scene), drop[k], depth_scene, pads).any(axis=0)
        ok &= tip_height_of(k, wide) >= MIN_SUPPORT_CLEARANCE_M - 1e-9
        opening[k[ok]] = wide[ok] / 2
        going[k[~ok]] = False
    return opening


def in_box(q, lo, hi):
    """(N, C): whether points q lie in the box lo..hi (each (C, 3))."""
    return ((q[0] >= lo[None, :, 0]) & (q[0] <= hi[None, :, 0]) & (q[1] >= lo[None, :, 1]) & (q[1] <= hi[None, :, 1])
            & (q[2] >= lo[None, :, 2]) & (q[2] <= hi[None, :, 2]))


def distance_to(q, lo, hi):
    """(N, C) Euclidean distance of points q to the box lo..hi (0 inside)."""
    sq = sum(np.maximum(np.maximum(lo[None, :, k] - q[k], q[k] - hi[None, :, k]), 0.0) ** 2 for k in range(3))
    return np.sqrt(sq)
