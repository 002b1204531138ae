"""Whether a detection's measured height fits its class: the sizes a cell's classes come in.

A cell knows what it sorts: the built-in primitives' size ranges (app.sim.objects) and, for a
class of object files, its models' heights at rest (app.sim.object_models) times their scale ranges. The detector's
label is kept when the object's height above the belt, measured on its cloud, lies within its
class's range (HEIGHT_TOLERANCE_M either side) and the class holds at least MIN_CLASS_SHARE of
the detection's object probability; otherwise, in a cell with ``other`` bins, the object is
``other``. A yellow brick labelled duck stands 4.7-6.4 cm; a duck 7.1-9.5 cm upright.
"""

from __future__ import annotations

# The cloud's top lies 0-2 mm below the object's (measured on 74 household detections against
# their bodies' tops), and a brick the detector calls duck stands at most 6.4 cm, a duck at least 7.1.
HEIGHT_TOLERANCE_M = 0.003
MIN_CLASS_SHARE = 0.6  # below this the label is the detector's guess among several classes


def class_heights(classes, models=()) -> dict[str, tuple[float, float]]:
    """(lowest, highest) standing height [m] of each of ``classes`` that has a known one: a
    class of models from their extents and scales, a built-in box, cylinder (upright) or sphere
    from its size range. Classes of neither kind (``other``, a built-in mesh) are left out."""
    from app.sim.objects import OBJECT_CLASSES

    out = {}
    for name in classes:
        own = [m for m in models if m.class_name == name]
        if own:
            out[name] = (min(_rest(m) * m.scale[0] for m in own), max(_rest(m) * m.scale[1] for m in own))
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


def checked_class(class_name: str, class_share: float, height_m: float, heights: dict, fallback: str) -> str:
    """``class_name`` when the detection fits it (module docstring), else ``fallback``."""
    if class_name not in heights:
        return class_name
    lo, hi = heights[class_name]
    fits = lo - HEIGHT_TOLERANCE_M <= height_m <= hi + HEIGHT_TOLERANCE_M
    return class_name if fits and class_share >= MIN_CLASS_SHARE else fallback


def _rest(model) -> float:
    return model.rest_height_m if model.rest_height_m is not None else model.extent_m[2]
