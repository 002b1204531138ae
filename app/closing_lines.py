"""Closing lines for parallel-jaw grasps sampled on an object's point cloud, and their approach
frames (pure numpy; the candidates' scoring is app/antipodal.py).

- Antipodal pairs: observed points (p1, n1), (p2, n2) whose connecting line lies inside both
  contacts' friction cones (half-angle atan(mu)) and whose separation is within the stroke.
- One-sided pairs: a point whose normal is within the tilt limit of horizontal (a side face),
  with the closing line along its inward normal; the far contact is found where the object ends
  along that line (a single view rarely sees both faces of a pair).

For each closing line the approach (TCP z) is the direction perpendicular to it nearest straight
down, and that direction turned about the closing line by +-APPROACH_TURN_DEG, each kept while
tilted at most ``max_tilt_deg`` from straight down. Frames: TCP y the closing axis, z the
approach, x = y cross z, in the robot base frame (z up); lengths in [m].
"""

from __future__ import annotations

import numpy as np

PREGRASP_MARGIN_M = 0.02  # the jaws open this much wider than the sampled width (perception error)
APPROACH_TURN_DEG = 20.0


def approach_frames(closing: np.ndarray, max_tilt_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Rotations R_base_tcp (K, 3, 3) for unit closing axes (L, 3) and, (K,), the line each came
    from: TCP y the closing axis, z an approach perpendicular to it within ``max_tilt_deg`` of
    straight down (the one nearest down and its turns by +-APPROACH_TURN_DEG about the axis),
    x = y cross z. A vertical closing line has no such approach."""
    closing = np.atleast_2d(np.asarray(closing, dtype=float))
    down = np.array([0.0, 0.0, -1.0])
    a0 = down[None, :] - (closing @ down)[:, None] * closing
    n = np.linalg.norm(a0, axis=1)
    ok = n >= 1e-6
    a0 = np.where(ok[:, None], a0 / np.maximum(n, 1e-12)[:, None], 0.0)
    side = np.cross(closing, a0)
    cos_max = np.cos(np.radians(max_tilt_deg)) - 1e-9
    Rs, lines = [], []
    for turn in np.radians([0.0, APPROACH_TURN_DEG, -APPROACH_TURN_DEG]):
        a = np.cos(turn) * a0 + np.sin(turn) * side
        keep = np.flatnonzero(ok & (-a[:, 2] >= cos_max))
        Rs.append(np.stack([np.cross(closing[keep], a[keep]), closing[keep], a[keep]], axis=2))
        lines.append(keep)
    order = np.argsort(np.concatenate(lines), kind="stable")  # each line's frames together
    return np.concatenate(Rs)[order], np.concatenate(lines)[order]


def closing_lines(pts, nrm, rng, seeds, per_seed, cos_cone, min_w, max_w, max_tilt_deg):
    """Closing lines from observed antipodal pairs and from one-sided side-face contacts:
    start points (L, 3), unit directions (L, 3) and widths (L,)."""
    idx = rng.choice(len(pts), size=min(seeds, len(pts)), replace=False)
    p1, n1 = pts[idx], nrm[idx]
    # Seed-to-point distances and the normals' components along the connecting line, from dot
    # products (matrix products, no (S, N, 3) array).
    sq = np.einsum("nk,nk->n", pts, pts)
    dist = np.sqrt(np.maximum(sq[None, :] + sq[idx, None] - 2.0 * p1 @ pts.T, 0.0))
    along1 = -(n1 @ pts.T - np.einsum("sk,sk->s", n1, p1)[:, None])  # -n1 . (p2 - p1)
    along2 = np.einsum("nk,nk->n", nrm, pts)[None, :] - p1 @ nrm.T  # n2 . (p2 - p1)
    ok = (dist >= min_w) & (dist <= max_w)
    ok &= along1 >= cos_cone * dist  # inside the first contact's cone
    ok &= along2 >= cos_cone * dist  # and the second's
    # Up to per_seed partners per seed, drawn at random: rank each seed's valid partners by a key.
    key = np.where(ok, rng.random(ok.shape), np.inf)
    partners = np.argsort(key, axis=1)[:, :per_seed]
    s_i, k_i = np.nonzero(np.take_along_axis(ok, partners, axis=1))
    j = partners[s_i, k_i]
    starts, widths = [pts[idx[s_i]]], [dist[s_i, j]]
    dirs = [(pts[j] - pts[idx[s_i]]) / np.maximum(dist[s_i, j], 1e-12)[:, None]]
    side = np.abs(nrm[idx, 2]) <= np.sin(np.radians(max_tilt_deg))  # a side face: close along -n,
    inward = -nrm[idx[side]] * [1.0, 1.0, 0.0]  # level with the contact (tilted lines come from pairs)
    inward /= np.maximum(np.linalg.norm(inward, axis=1), 1e-12)[:, None]
    starts.append(pts[idx[side]])
    dirs.append(inward)
    widths.append(np.full(int(side.sum()), max_w - PREGRASP_MARGIN_M))
    return np.concatenate(starts), np.concatenate(dirs), np.concatenate(widths)
