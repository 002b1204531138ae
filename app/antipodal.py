"""Parallel-jaw grasp candidates sampled and scored on an object's point cloud (pure numpy).

Two candidate families, scored alike:

- ``antipodal``: closing lines sampled on the cloud (app/closing_lines.py: antipodal pairs of
  observed points inside both friction cones, and one-sided side-face contacts), each with
  approaches perpendicular to it within ``max_tilt_deg`` of straight down.
- ``top_down``: :func:`app.grasp.top_down_grasp` and its quarter turn when the object's length
  fits between the open jaws.

Every candidate is then evaluated with the gripper's geometry (app/jaw_boxes.py, app.kinematics.urdf_export.GRIPPER):
the jaws are opened to the sampled width plus PREGRASP_MARGIN_M, the object's points between the
finger pads (the closing region) give the contacts (the extreme points along the closing axis),
the TCP is centred between them and the width is their separation. Terms, each in [0, 1]:

- ``antipodality``: 1 - (larger contact angle) / atan(mu), the contact angle being the angle
  between a contact's mean normal and the closing line. A contact whose observed normal is
  outside the cone and turned up towards the gripper by more than the cone's half-angle (the rim
  of a face the fingers slide past, e.g. the top face of a box seen from above, or the silhouette
  of a cylinder's flank), or whose normal points back into the object (the inside of a mug's far
  wall), touches a face the camera did not see, assumed parallel to the approach
  under the seen edge (the object fills the column under what is seen); its angle is
  UNSEEN_CONTACT_DEG plus the angle between that edge (a line fitted to the points near the
  extreme) and the pad's face, or plus POINT_CONTACT_DEG where the points there spread less than
  MIN_EDGE_SPREAD_M along the pad (a corner: no face to press on).
- ``centring``: 1 - d / CENTRING_SCALE_M, d the distance from the cloud's centroid (the mass
  estimate) to the closing line.
- ``support_clearance``: the fingertips' height above the support plane over SUPPORT_SCALE_M.
- ``scene_clearance``: the distance from scene points to the finger and palm boxes over
  SCENE_SCALE_M (1 without scene points).

score = sum of WEIGHTS[term] * term. A candidate is *infeasible* (``feasible`` False, never ranked
above a feasible one) when its width leaves the stroke, an antipodal contact is outside the
friction cone, the fingertips come within MIN_SUPPORT_CLEARANCE_M of the support plane (after the
TCP has backed off along the approach by at most MAX_BACKOFF_M to keep them above it), or the
jaws collide: a scene point, or more than OBJECT_COLLISION_POINTS of the object's own points, in
a pad's box (grown PAD_MARGIN_M along the pad's width, from CONTACT_GAP_M past the contact out to
the finger's back: what the closing pad sweeps and where it ends) or in the palm's box (which also
covers what the fingers sweep on the way in). For the pads each point counts with the column under
it down to the support plane (what a camera above cannot see past), so a finger cannot go under a
mug's handle. Those counts are reported as the terms ``scene_collisions`` and
``object_collisions``, beside ``contact_angle_deg`` and ``fingertip_height_m``. Equal scores go to
the smaller tilt.

Frames: every pose is T_base_tcp (4, 4) in the robot base frame (z up); TCP z is the approach
direction, TCP y the closing axis, x = y cross z. Lengths in [m].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from app.closing_lines import PREGRASP_MARGIN_M, approach_frames, closing_lines
from app.grasp import top_down_grasp
from app.jaw_boxes import (
    FINGER_DEPTH_M,
    FINGER_THICKNESS_M,
    FINGER_WIDTH_M,
    FINGERTIP_BEYOND_TCP_M,
    MAX_WIDTH_M,
    MIN_SUPPORT_CLEARANCE_M,
    OBJECT_COLLISION_POINTS,
    WRIST_REACH_M,
    columns_enter,
    distance_to,
    free_opening,
    gripper_boxes,
    in_box,
    in_frames,
)

MAX_TILT_DEG = 45.0  # approach at most this far from straight down
FRICTION_COEF = 0.5
MIN_WIDTH_M = 0.004

CONTACT_BAND_M = 0.004  # points this close to a contact's extreme give its mean normal
UNSEEN_CONTACT_DEG = 15.0
MIN_EDGE_SPREAD_M = 0.002  # an unseen contact's edge needs this standard deviation along the pad
POINT_CONTACT_DEG = 45.0  # the edge angle given to a contact too short to fit
MAX_BACKOFF_M = 0.04  # the contacts then still 5 cm from the pads' back ends
SCENE_RADIUS_M = 0.3  # scene points farther than this from the centroid cannot touch the gripper
CENTRING_SCALE_M = 0.05
SUPPORT_SCALE_M = 0.01
SCENE_SCALE_M = 0.02
WEIGHTS = {"antipodality": 0.4, "centring": 0.3, "support_clearance": 0.1, "scene_clearance": 0.2}
MIN_POINTS = 10
@dataclass(frozen=True)
class GraspCandidate:
    """One parallel-jaw grasp: T_base_tcp (4, 4) (z approach, y closing), the contacts' separation
    width_m [m], the weighted score, the terms by name, the family ("antipodal" or "top_down"),
    and opening_m: how far [m] each finger may stand open from the TCP on the way in (the checked
    opening, widened by up to the largest of OPENING_STEPS_M while its pads stay clear)."""

    T_base_tcp: np.ndarray
    width_m: float
    score: float
    terms: dict[str, float] = field(default_factory=dict)
    family: str = "antipodal"
    feasible: bool = True
    opening_m: float = float("nan")

    @property
    def tilt_deg(self) -> float:
        """Angle of the approach from straight down [deg]."""
        return float(np.degrees(np.arccos(np.clip(-self.T_base_tcp[2, 2], -1.0, 1.0))))


def _points(name: str, value, min_rows: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name}: expected shape (N, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected finite values, got {int((~np.isfinite(arr)).any(axis=1).sum())} "
                         "rows with NaN or inf")
    if len(arr) < min_rows:
        raise ValueError(f"{name}: expected at least {min_rows} points, got {len(arr)}")
    return arr


def _check_inputs(points, normals, scene, support_z_m, friction_coef, min_width_m, max_width_m, max_tilt_deg, rng):
    pts = _points("points_base", points, MIN_POINTS)
    nrm = _points("normals_base", normals, 0)
    if nrm.shape != pts.shape:
        raise ValueError(f"normals_base: expected shape {pts.shape} (one per point), got {nrm.shape}")
    lengths = np.linalg.norm(nrm, axis=1)
    if np.any(np.abs(lengths - 1.0) > 1e-3):
        bad = float(lengths[np.argmax(np.abs(lengths - 1.0))])
        raise ValueError(f"normals_base: expected unit vectors, got a norm of {bad:.4g}")
    sc = np.zeros((0, 3)) if scene is None else _points("scene_points_base", scene, 0)
    checks = [
        ("support_z_m", support_z_m, np.isfinite(support_z_m), "a finite height [m]"),
        ("friction_coef", friction_coef, np.isfinite(friction_coef) and friction_coef > 0, "a number > 0"),
        ("min_width_m", min_width_m, np.isfinite(min_width_m) and 0 <= min_width_m < max_width_m,
         f"0 <= min_width_m < max_width_m ({max_width_m})"),
        ("max_width_m", max_width_m, np.isfinite(max_width_m) and 0 < max_width_m <= MAX_WIDTH_M,
         f"in (0, {MAX_WIDTH_M}] (the fingers' full opening)"),
        ("max_tilt_deg", max_tilt_deg, np.isfinite(max_tilt_deg) and 0 <= max_tilt_deg < 90, "in [0, 90)"),
    ]
    for name, value, ok, expected in checks:
        if not ok:
            raise ValueError(f"{name}: got {value!r}; expected {expected}")
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng: got {type(rng).__name__}; expected a numpy.random.Generator")
    return pts, nrm / lengths[:, None], sc


def _evaluate(R, origin, widths, families, pts, nrm, scene, support_z_m, cone_rad, min_w, max_w):
    C = len(R)
    open_w = np.minimum(np.asarray(widths, dtype=float) + PREGRASP_MARGIN_M, max_w)
    tip, hx = FINGERTIP_BEYOND_TCP_M, FINGER_WIDTH_M / 2

    def lowest_tip(origin, open_w, k=slice(None)):
        return (origin[k, 2] + tip * R[k, 2, 2] - hx * np.abs(R[k, 2, 0])
                - (open_w / 2 + FINGER_THICKNESS_M) * np.abs(R[k, 2, 1]))

    # Back off along the approach until the fingertips clear the support plane.
    deficit = support_z_m + MIN_SUPPORT_CLEARANCE_M - lowest_tip(origin, open_w)
    backoff = np.clip(deficit / np.maximum(-R[:, 2, 2], 1e-6), 0.0, MAX_BACKOFF_M)
    origin = origin - backoff[:, None] * R[:, :, 2]

    x, y, z = in_frames(pts, origin, R)
    slab = (np.abs(x) <= hx) & (z <= tip) & (z >= tip - FINGER_DEPTH_M)
    inside = slab & (np.abs(y) <= open_w[None, :] / 2)
    found = inside.any(axis=0)
    y_hi = np.where(found, np.where(inside, y, -np.inf).max(axis=0), 0.0)
    y_lo = np.where(found, np.where(inside, y, np.inf).min(axis=0), 0.0)
    shift = 0.5 * (y_hi + y_lo)  # centre the TCP between the contacts
    width = y_hi - y_lo
    origin = origin + shift[:, None] * R[:, :, 1]
    y = y - shift[None, :]
    open_w = np.minimum(width + PREGRASP_MARGIN_M, max_w)
    inside = slab & (np.abs(y) <= open_w[None, :] / 2)

    # Contact angles from the mean normals near each extreme, in the TCP frame; for a contact on an
    # unseen face, from the direction of the seen edge above it (a line fit to the band's x, y).
    n_tcp = [nrm @ R[:, :, j].T for j in range(3)]
    angles = []
    for sign in (1.0, -1.0):
        band = inside & (sign * y >= width[None, :] / 2 - CONTACT_BAND_M)
        count = band.sum(axis=0)
        mean = np.stack([(band * n).sum(axis=0) for n in n_tcp], axis=1) / np.maximum(count, 1)[:, None]
        norm = np.maximum(np.linalg.norm(mean, axis=1), 1e-9)
        outward, facing_gripper = sign * mean[:, 1] / norm, -mean[:, 2] / norm
        angle = np.arccos(np.clip(outward, -1.0, 1.0))
        bx, by = band * x, band * y
        sx, sy = bx.sum(axis=0), by.sum(axis=0)
        var_x = count * (bx * x).sum(axis=0) - sx * sx
        cov = count * (bx * y).sum(axis=0) - sx * sy
        # Too short an edge to fit (a corner, a point): no face is known there.
        edge = np.where(var_x >= (count * MIN_EDGE_SPREAD_M) ** 2, np.arctan(np.abs(cov) / np.maximum(var_x, 1e-12)),
                        np.radians(POINT_CONTACT_DEG))
        # A seen extreme whose surface turns up towards the gripper beyond the cone is the edge of
        # what the camera saw: the object goes on, wider, under it. One whose normal points back
        # into the object is the inside of a wall (a mug's far wall): its outer face is unseen.
        unseen = (angle > cone_rad) & ((facing_gripper > np.sin(cone_rad)) | (outward < 0.0))
        angles.append(np.where(unseen, np.radians(UNSEEN_CONTACT_DEG) + edge, angle))
    worst = np.maximum(*angles)

    # Jaw collisions: each seen point and the column under it (what a camera above cannot see
    # past: the space under a mug's handle) against the pads' boxes; the points alone against the
    # palm, which stays above what it could meet.
    boxes = gripper_boxes(open_w, width)
    drop = -R[:, 2, :]
    q = (x, y, z)
    depth = np.maximum(pts[:, 2] - support_z_m, 0.0)
    obj_hits = (columns_enter(q, drop, depth, boxes[:2]) | in_box(q, *boxes[2])).sum(axis=0)
    near = scene[np.linalg.norm(scene - pts.mean(axis=0), axis=1) <= SCENE_RADIUS_M]
    scene_hits, scene_gap = np.zeros(C, int), np.full(C, np.inf)
    qs = depth_s = None
    if len(near):
        qs = in_frames(near, origin, R)
        depth_s = np.maximum(near[:, 2] - support_z_m, 0.0)
        scene_hits = (columns_enter(qs, drop, depth_s, boxes[:2]) | in_box(qs, *boxes[2])).sum(axis=0)
        scene_gap = np.min([distance_to(qs, lo, hi).min(axis=0) for lo, hi in boxes], axis=0)

    centroid = pts.mean(axis=0)
    rel = centroid - origin
    off_line = np.linalg.norm(rel - np.einsum("cj,cj->c", rel, R[:, :, 1])[:, None] * R[:, :, 1], axis=1)
    tip_height = lowest_tip(origin, open_w) - support_z_m
    terms = {
        "antipodality": np.clip(1.0 - worst / cone_rad, 0.0, 1.0),
        "centring": np.clip(1.0 - off_line / CENTRING_SCALE_M, 0.0, 1.0),
        "support_clearance": np.clip(tip_height / SUPPORT_SCALE_M, 0.0, 1.0),
        "scene_clearance": np.clip(scene_gap / SCENE_SCALE_M, 0.0, 1.0),
    }
    score = sum(WEIGHTS[k] * v for k, v in terms.items())
    antipodal = np.array([f == "antipodal" for f in families])
    feasible = (found & (width >= min_w) & (width <= max_w - 1e-9) & (tip_height >= MIN_SUPPORT_CLEARANCE_M - 1e-9)
                & (obj_hits <= OBJECT_COLLISION_POINTS) & (scene_hits == 0) & (~antipodal | (worst <= cone_rad)))
    opening = free_opening(q, drop, depth, qs, depth_s, open_w, width, feasible,
                            tip_height_of=lambda k, w: lowest_tip(origin, w, k) - support_z_m)
    out = []
    for c in range(C):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R[c], origin[c]
        named = {k: float(v[c]) for k, v in terms.items()}
        named.update(contact_angle_deg=float(np.degrees(worst[c])), fingertip_height_m=float(tip_height[c]),
                     object_collisions=float(obj_hits[c]), scene_collisions=float(scene_hits[c]))
        out.append(GraspCandidate(T, float(width[c]), float(score[c]), named, families[c], bool(feasible[c]),
                                  float(opening[c])))
    return out


def plan_grasps(points_base, normals_base, rng: np.random.Generator, scene_points_base=None,
                support_z_m: float | None = None, friction_coef: float = FRICTION_COEF,
                min_width_m: float = MIN_WIDTH_M, max_width_m: float = MAX_WIDTH_M,
                max_tilt_deg: float = MAX_TILT_DEG, seeds: int = 48, pairs_per_seed: int = 3,
                max_candidates: int = 96, keep_infeasible: bool = False) -> list[GraspCandidate]:
    """Grasp candidates for one object, best first.

    points_base, normals_base: (N, 3) the object's points [m] and outward unit normals in the base
    frame; scene_points_base: (M, 3) other points that the jaws must not touch (neighbouring
    objects), or None; support_z_m: the support plane's height [m] (default: the object's lowest
    point); rng: draws the seed points and pairs (same generator state, same candidates).
    At most ``max_candidates`` closing lines are evaluated (a random subset), plus the top-down
    family. Infeasible candidates are left out unless ``keep_infeasible`` (then they follow the
    feasible ones, each ranked by score).
    """
    if support_z_m is None:
        pts0 = _points("points_base", points_base, MIN_POINTS)
        support_z_m = float(pts0[:, 2].min())
    pts, nrm, scene = _check_inputs(points_base, normals_base, scene_points_base, support_z_m, friction_coef,
                                    min_width_m, max_width_m, max_tilt_deg, rng)
    for name, value in (("seeds", seeds), ("pairs_per_seed", pairs_per_seed), ("max_candidates", max_candidates)):
        if not isinstance(value, int | np.integer) or value < 1:
            raise ValueError(f"{name}: got {value!r}; expected an integer >= 1")
    cone = float(np.arctan(friction_coef))
    starts, dirs, line_w = closing_lines(pts, nrm, rng, seeds, pairs_per_seed, np.cos(cone), min_width_m,
                                         max_width_m, max_tilt_deg)
    R, line = approach_frames(dirs, max_tilt_deg) if len(dirs) else (np.zeros((0, 3, 3)), np.zeros(0, int))
    if len(R) > max_candidates:
        keep = np.sort(rng.choice(len(R), size=max_candidates, replace=False))
        R, line = R[keep], line[keep]
    origin = starts[line] + 0.5 * line_w[line, None] * dirs[line]
    widths = line_w[line]
    top = top_down_grasp(pts, grip_depth_m=WRIST_REACH_M)  # the wrist allows no deeper
    R_top = [top.T_base_tcp[:3, :3]]
    w_top = [top.width_m]
    if top.length_m + PREGRASP_MARGIN_M <= max_width_m:
        Rq = R_top[0].copy()
        Rq[:, :2] = np.column_stack([Rq[:, 1], -Rq[:, 0]])  # a quarter turn about the approach
        R_top.append(Rq)
        w_top.append(top.length_m)
    R = np.concatenate([R, np.stack(R_top)])
    origin = np.concatenate([origin, np.tile(top.T_base_tcp[:3, 3], (len(R_top), 1))])
    widths = np.concatenate([widths, np.minimum(w_top, max_width_m - PREGRASP_MARGIN_M)])
    families = ["antipodal"] * (len(R) - len(R_top)) + ["top_down"] * len(R_top)
    found = _evaluate(R, origin, widths, families, pts, nrm, scene, float(support_z_m), cone, min_width_m, max_width_m)
    # Equal scores (a candidate and its turns about the closing line often tie) go to the smaller tilt.
    order = sorted(range(len(found)), key=lambda k: (not found[k].feasible, -round(found[k].score, 9),
                                                     round(found[k].tilt_deg, 6), k))
    ranked = [found[k] for k in order]
    return ranked if keep_infeasible else [c for c in ranked if c.feasible]
