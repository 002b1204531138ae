"""Whether a detection's measured height and shape fit its class: what a cell's classes look like.

A cell knows what it sorts: the built-in primitives' size ranges (app.sim.objects) and, for a
class of object files, its models' heights (app.sim.object_models) from the lowest of their
poses at rest and in their files' orientation (a pose an object can keep on the belt, propped by a
neighbour) to their longest side (tilted against a neighbour), times their scale ranges, and how
flat their top surfaces are. The detector's label is kept when the object's height above the
belt, measured on its cloud, lies within its class's range (HEIGHT_TOLERANCE_M either
side), the class holds at least MIN_CLASS_SHARE of the detection's object probability, and, for a
curved class (every model's top surface below CURVED_MODEL_SHARE on one plane), the cloud shows
no flat face (its largest plane holds at most CURVED_CLOUD_SHARE of its points above the belt);
otherwise, in a cell with ``other`` bins, the object is ``other``. A track's class is the most
voted over its sightings (:func:`class_vote`): a misfit height or shape votes wholly ``other``; a
fitting one splits its vote between the label (its class share) and ``other`` (the rest). A label
of a class the cell has no bin for (a mug the detector calls box, in a cell sorting ducks) votes
``other``, where that object is sent, with its class share (the rest of the detector's belief is
spread over classes it does not name): ignored, two sure box labels of a mug lost to one unsure
duck label; given a whole vote, one unsure box label of a duck outweighed a sure duck label.

The duck stands 7.1-9.5 cm upright, 5.4-7.2 cm on its side and up to 10.9 cm tilted; a yellow
brick the detector calls duck stands 4.7-6.4 cm, so height alone cannot tell a lying duck from
it. The brick's flat top can: on household clouds the largest plane (3 mm) held 0.23-0.42 of a
duck's points, upright or lying (330 detections), 0.43-0.63 of a brick's labelled duck (52) and
0.50-0.64 of a prism's.
"""

from __future__ import annotations

from collections.abc import Collection

import numpy as np

from app.cloud_shape import largest_plane_share

# The cloud's top lies 0-2 mm below the object's (measured on 74 household detections against
# their bodies' tops), and a brick the detector calls duck stands at most 6.4 cm, a duck at least 7.1.
HEIGHT_TOLERANCE_M = 0.003
MIN_CLASS_SHARE = 0.6  # below this the label is the detector's guess among several classes
CURVED_MODEL_SHARE = 0.45  # a model whose top surface has less than this on one plane is curved (the duck: 0.40)
CURVED_CLOUD_SHARE = 0.45  # a curved class's detection with more of its cloud on one plane is not of it
ABOVE_BELT_M = 0.005  # the shape check's cloud: its points this far above the belt


def class_heights(classes, models=()) -> dict[str, tuple[float, float]]:
    """(lowest, highest) standing height [m] of each of ``classes`` that has a known one: a
    class of models from their extents and scales, a built-in box, cylinder (upright) or sphere
    from its size range. Classes of neither kind (``other``, a built-in mesh) are left out."""
    from app.sim.objects import OBJECT_CLASSES

    out = {}
    for name in classes:
        own = _models_of(name, models)
        if own:
            out[name] = (min(min(_poses(m)) * m.scale[0] for m in own), max(_tallest(m) * m.scale[1] for m in own))
            continue
        cls = OBJECT_CLASSES.get(name)
        if cls is None or cls.shape == "mesh":
            continue
        if cls.shape == "box":
            out[name] = (cls.size_low[2], cls.size_high[2])
        elif cls.shape == "cylinder":
            out[name] = (cls.size_low[1], cls.size_high[1])
        else:
            out[name] = (2 * cls.size_low[0], 2 * cls.size_high[0])
    return out


def curved_classes(classes, models=()) -> frozenset[str]:
    """Those of ``classes`` made of models whose top surfaces were all measured curved (below
    CURVED_MODEL_SHARE on one plane); a built-in class, or one with a model not measured, is not."""
    out = set()
    for name in classes:
        own = _models_of(name, models)
        if own and all(m.top_plane_share is not None and m.top_plane_share < CURVED_MODEL_SHARE for m in own):
            out.add(name)
    return frozenset(out)


def class_vote(class_name: str, class_share: float, height_m: float, heights: dict, fallback: str,
               plane_share=None, curved: frozenset[str] = frozenset(),
               binned: Collection[str] | None = None) -> tuple[str, dict[str, float]]:
    """The class a detection is given (module docstring), and its votes among its track's
    sightings: class -> weight, summing to 1 (to the class share for a label with no bin).

    The object's height or shape does not fit the label's class: ``fallback``, its whole vote
    (what the object measures). Height and shape fit: the label when its class share reaches
    MIN_CLASS_SHARE, else ``fallback``; the vote split between the label (its class share) and
    ``fallback`` (the rest), so that one unsure sighting of a duck does not outvote a sure one and
    several unsure ones still add up to the label the detector keeps giving. A class with no known
    height: the label, its whole vote. plane_share: the cloud's largest plane share above the belt
    (app.cloud_shape), or a function returning it (called only where ``class_name`` is one of
    ``curved`` and its height fits). binned: the classes the cell has bins for (None: every class);
    a label of another class is ``fallback``, voted with the label's class share."""
    share = min(max(float(class_share), 0.0), 1.0)
    if binned is not None and class_name not in binned:
        return fallback, {fallback: share}
    if class_name not in heights:
        return class_name, {class_name: 1.0}
    lo, hi = heights[class_name]
    measured = lo - HEIGHT_TOLERANCE_M <= height_m <= hi + HEIGHT_TOLERANCE_M
    if measured and class_name in curved and plane_share is not None:
        plane = plane_share() if callable(plane_share) else plane_share
        measured = plane <= CURVED_CLOUD_SHARE
    if not measured or class_name == fallback:
        return fallback, {fallback: 1.0}
    return (class_name if share >= MIN_CLASS_SHARE else fallback), {class_name: share, fallback: 1.0 - share}


def cloud_plane_share(points_base, belt_top_z: float) -> float:
    """The largest plane share (app.cloud_shape) of a cloud's points ABOVE_BELT_M above the belt."""
    P = np.asarray(points_base, dtype=float).reshape(-1, 3)
    return largest_plane_share(P[P[:, 2] > belt_top_z + ABOVE_BELT_M])


def _models_of(class_name: str, models) -> list:
    return [m for m in models if m.class_name == class_name]


def _tallest(model) -> float:
    """The tallest a model stands at scale 1 [m]: upright, in its file's pose, or leaning on a
    neighbour as tall as its longest side (its extent's largest)."""
    return max(*_poses(model), *model.extent_m)


def _poses(model) -> tuple[float, ...]:
    """A model's heights at scale 1 [m]: at rest and in its file's orientation (where measured)."""
    rest = model.rest_height_m if model.rest_height_m is not None else model.extent_m[2]
    return (rest,) if model.file_height_m is None else (rest, model.file_height_m)
