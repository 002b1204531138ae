"""Detection masks made fit for perception: each object once, and each mask out to its object's edges.

Pure numpy on (H, W) boolean masks and a metric depth image:

- :func:`distinct_detections`: a part detected beside its whole, or a mask over touching objects
  that have their own detections, leaves one detection per object.
- :func:`completed_mask`: Mask R-CNN's masks (28 x 28 cells scaled to the box) often stop short of
  an object's far or shaded end; a mask is grown into the neighbouring pixels that lie above the
  belt, belong to no other detection and continue its surface (no depth step), so that the cloud
  ends where the object does.
"""

from __future__ import annotations

import numpy as np

from app.sim.pinhole import depth_points, transform_points

# A detection whose mask lies CONTAINED_SHARE or more inside a larger detection's mask is the same
# object seen twice (a part and the whole), unless two or more such detections, mostly apart,
# cover MERGE_COVER_SHARE of the larger one: then the larger mask joins touching objects that
# have their own detections. Measured on 124 household detections against the renderer's
# segmentation: 10 of 11 contained pairs were one body, the eleventh a mask over a ball and a
# duck, each also detected alone. Left in, a duplicate's cloud is its twin's "scene" and every
# grasp on the twin collides with it.
CONTAINED_SHARE = 0.8
MERGE_COVER_SHARE = 0.7
# Two detections that share OVERLAP_SHARE of the smaller one's pixels (and neither lies inside the
# other) are one object cut in two: on the same frames 10 of 11 such pairs were one body (the union
# covering 81-95 % of it where each piece covered 26-80 %), the eleventh two touching objects that
# both masks spanned. They become one detection: the higher-scored one with the union of the masks.
OVERLAP_SHARE = 0.4
GROW_ABOVE_M = 0.008  # a pixel joins a mask only where it lies this far above the belt
GROW_STEP_M = 0.008  # and its depth differs by at most this from the mask pixel beside it
GROW_MAX_PX = 12  # rings of growth at most (the cell's objects span 20-60 pixels)


def distinct_detections(detections) -> list:
    """``detections`` (each with a boolean ``mask``) with each object once, in their order: of a
    detection and those inside it (CONTAINED_SHARE of their pixels), the larger mask is kept and
    the contained ones dropped, or, where two or more contained ones mostly apart cover
    MERGE_COVER_SHARE of it (a mask over touching objects), those are kept and it is dropped."""
    masks = [np.asarray(d.mask, dtype=bool) for d in detections]
    areas = [int(m.sum()) for m in masks]
    dropped: set[int] = set()
    for a in sorted(range(len(masks)), key=lambda k: -areas[k]):
        if a in dropped or not areas[a]:
            continue
        inside = [b for b in range(len(masks)) if b != a and b not in dropped and 0 < areas[b] <= areas[a]
                  and (masks[a] & masks[b]).sum() >= CONTAINED_SHARE * areas[b]]
        if not inside:
            continue
        union = np.logical_or.reduce([masks[b] for b in inside])
        apart = sum(areas[b] for b in inside) <= 1.2 * union.sum()
        if len(inside) >= 2 and apart and (union & masks[a]).sum() >= MERGE_COVER_SHARE * areas[a]:
            dropped.add(a)
        else:
            dropped.update(inside)
    kept = [d for k, d in enumerate(detections) if k not in dropped]
    return _joined(kept)


def _joined(detections) -> list:
    """Pairs that share OVERLAP_SHARE of the smaller mask made one (module docstring), repeatedly."""
    import dataclasses

    out = list(detections)
    joined = True
    while joined:
        joined = False
        for i in range(len(out)):
            for j in range(i + 1, len(out)):
                a, b = np.asarray(out[i].mask, bool), np.asarray(out[j].mask, bool)
                if (a & b).sum() >= OVERLAP_SHARE * min(a.sum(), b.sum()):
                    best = out[i] if out[i].score >= out[j].score else out[j]
                    out[i] = dataclasses.replace(best, mask=a | b)
                    del out[j]
                    joined = True
                    break
            if joined:
                break
    return out


def heights_above(depth_m: np.ndarray, K: np.ndarray, T_base_cam: np.ndarray, support_z_m: float) -> np.ndarray:
    """(H, W) height [m] of each pixel's point above the plane z = ``support_z_m`` (base frame);
    -inf where the depth is not finite or not positive."""
    depth_m = np.asarray(depth_m, dtype=float)
    valid = np.isfinite(depth_m) & (depth_m > 0)
    out = np.full(depth_m.shape, -np.inf)
    out[valid] = transform_points(T_base_cam, depth_points(K, depth_m, valid))[:, 2] - support_z_m
    return out


def completed_detections(detections, depth_m, K, T_base_cam, support_z_m: float) -> list:
    """Each of ``detections`` with its mask completed (:func:`completed_mask`) against the others'."""
    import dataclasses

    if not detections:
        return []
    height = heights_above(depth_m, K, T_base_cam, support_z_m)
    masks = [np.asarray(d.mask, bool) for d in detections]
    counts = np.sum(masks, axis=0)
    return [dataclasses.replace(d, mask=completed_mask(m, depth_m, height, (counts - m) > 0))
            for d, m in zip(detections, masks)]


def completed_mask(mask: np.ndarray, depth_m: np.ndarray, height_m: np.ndarray, taken: np.ndarray,
                   above_m: float = GROW_ABOVE_M, step_m: float = GROW_STEP_M, rings: int = GROW_MAX_PX) -> np.ndarray:
    """``mask`` grown, ring by ring (4-neighbours, at most ``rings``), into the pixels that lie
    ``above_m`` over the belt (``height_m``, from :func:`heights_above`), are not ``taken`` (other
    detections' masks) and whose depth is within ``step_m`` of the mask pixel beside them."""
    full = np.asarray(mask, dtype=bool)
    rows, cols = np.nonzero(full)
    if not len(rows):
        return full.copy()
    H, W = full.shape
    r0, r1 = max(rows.min() - rings, 0), min(rows.max() + rings + 1, H)
    c0, c1 = max(cols.min() - rings, 0), min(cols.max() + rings + 1, W)
    window = (slice(r0, r1), slice(c0, c1))
    mask = full[window].copy()
    depth = np.asarray(depth_m, dtype=float)[window]
    free = (np.asarray(height_m)[window] >= above_m) & ~np.asarray(taken, dtype=bool)[window] & ~mask
    for _ in range(rings):
        grow = np.zeros_like(mask)
        for axis, shift in ((0, 1), (0, -1), (1, 1), (1, -1)):
            beside = np.roll(mask, shift, axis=axis)
            d_beside = np.roll(depth, shift, axis=axis)
            edge = [slice(None)] * 2
            edge[axis] = 0 if shift == 1 else -1
            beside[tuple(edge)] = False  # no wrap-around
            grow |= beside & (np.abs(depth - d_beside) <= step_m)
        grow &= free
        if not grow.any():
            break
        mask |= grow
        free &= ~grow
    out = full.copy()
    out[window] = mask
    return out
