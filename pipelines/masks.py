"""Detection masks made fit for perception: each object once (pure numpy on (H, W) boolean masks).

Mask R-CNN's box NMS keeps a box inside a larger one when their IoU is low: a part of an object
detected beside the whole, an object detected in two overlapping pieces, a mask over touching
objects beside their own detections. :func:`distinct_detections` leaves one detection per object.

A mask that stops short of its object is left as it is, not grown into the adjacent pixels that
continue its surface: touching objects meet without a depth step, so a grown mask takes in an
undetected neighbour, and the grasp on the pair knocks or drags one off the belt
(docs/perception.md).
"""

from __future__ import annotations

import numpy as np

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
# other) are one object cut in two: on household frames 9 of 10 such pairs were one body (the union
# covering 81-95 % of it where each piece covered 26-80 %), the tenth two touching objects that
# both masks spanned. They become one detection: the higher-scored one with the union of the masks.
OVERLAP_SHARE = 0.4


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
    """Pairs that share OVERLAP_SHARE of the smaller mask made one (module docstring), until none do."""
    import dataclasses

    out = list(detections)
    while (pair := _overlapping_pair(out)) is not None:
        i, j = pair
        best = out[i] if out[i].score >= out[j].score else out[j]
        out[i] = dataclasses.replace(best, mask=np.asarray(out[i].mask, bool) | np.asarray(out[j].mask, bool))
        del out[j]
    return out


def _overlapping_pair(detections):
    """The first (i, j), i < j, whose masks share OVERLAP_SHARE of the smaller one; None when none do."""
    masks = [np.asarray(d.mask, bool) for d in detections]
    for i in range(len(masks)):
        for j in range(i + 1, len(masks)):
            if (masks[i] & masks[j]).sum() >= OVERLAP_SHARE * min(masks[i].sum(), masks[j].sum()):
                return i, j
    return None
