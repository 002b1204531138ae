"""Objects from files: OBJ or STL meshes and one-link URDFs, measured once, built as rigid bodies.

An :class:`ObjectModel` is data (the cell carries its models in ``CellConfig.models``; nothing
here is a registry): the file, its class name, the scale and mass ranges drawn per object, its
friction, and what :func:`measure_model` found in the file (extent, centre of mass, concavity,
own colour). :func:`measure_model` refuses what the cell could not pick: a missing, unreadable or
empty file, a mesh that encloses no volume, an object whose narrowest horizontal side at its
largest scale does not fit the open jaws (JAW_OPENING_M less JAW_MARGIN_M).

Collision: a concave mesh is decomposed into convex parts by PyBullet's V-HACD once per file
content (the cache file is named by the mesh's SHA-256 and the V-HACD settings, in
:func:`model_cache_dir`, never beside the mesh) and reused at every scale; a convex mesh (it fills
CONVEX_FILL of its hull) collides as its own hull. The visual is the file itself: its .mtl colour
or texture, a URDF's materials, or else the colour drawn per object. The body's frame is the
mesh's centre of mass (uniform density), so the belt and the bins see where the object's mass is.
"""

from __future__ import annotations

import hashlib
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.cloud_shape import largest_plane_share
from app.sim.client import BulletClient, native_output_silenced
from app.sim.config import JAW_MARGIN_M, JAW_OPENING_M
from app.sim.mesh_file import MESH_SUFFIXES, obj_look, read_mesh, write_obj
from app.sim.objects import finish_body

MODEL_SUFFIXES = (*MESH_SUFFIXES, ".urdf")
PYBULLET_DATA_PREFIX = "pybullet_data:"
CONVEX_FILL = 0.95  # a closed mesh filling this share of its convex hull collides as the hull
VHACD_RESOLUTION = 100_000  # voxels; a small mesh decomposes in about 0.3 s on these 2 cores
MIN_SOLID_M3 = 1e-12  # a hull smaller than a 0.1 mm cube at scale 1 encloses no volume


@dataclass(frozen=True)
class ObjectModel:
    """An object kind read from a file.

    name: unique among the cell's models; class_name: the class it is sorted (and detected) as;
    path: the file (OBJ, STL or URDF); scale and mass_kg: (low, high) ranges drawn uniformly per
    object (scale is uniform in x, y, z); friction: lateral friction coefficient. Measured at scale
    1 in the file's frame: extent_m (3,) [m] (a URDF's: its collision AABB), centre_m (3,) [m]
    (a mesh's centre of mass), concave (a mesh V-HACD decomposes), rgb (the .mtl's diffuse colour,
    None when it has a texture) and own_look (the file brings its own colour or texture: no colour
    is drawn), sha256 (the file's content), footprint_centre_m (2,) [m]: the centre of the
    horizontal extent relative to the point the body is placed at (a mesh: its centre of mass; a
    URDF: its base frame), for laying objects side by side (app.sim.objects.footprint_across_m);
    rest_height_m [m]: its height once at rest on a floor, dropped in its file's orientation (a
    URDF, measured by settling it; a mesh: its extent in z); file_height_m [m]: its height standing
    in its file's orientation (a pose it can keep on a belt, propped by a neighbour: pybullet_data's
    duck lies on its side there); top_plane_share: seen from straight above in either pose, the
    largest share of its top surface on one plane at the middle of its scale range (app.cloud_shape;
    a URDF's, measured by vertical rays REST_RAY_PITCH_M apart; None for a mesh, not measured).
    """

    name: str
    class_name: str
    path: str
    scale: tuple[float, float]
    mass_kg: tuple[float, float]
    friction: float
    kind: str
    extent_m: tuple[float, float, float]
    centre_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    concave: bool = False
    rgb: tuple[float, float, float] | None = None
    own_look: bool = False
    sha256: str = ""
    footprint_centre_m: tuple[float, float] = (0.0, 0.0)
    rest_height_m: float | None = None  # at scale 1: how tall it stands once at rest from its file's orientation
    file_height_m: float | None = None  # at scale 1: how tall it stands in its file's orientation
    top_plane_share: float | None = None  # the flattest of its two poses' top surfaces, seen from above


def resolve_model_path(text: str, base_dir: str | Path | None = None) -> Path:
    """A model file's path: ``pybullet_data:REL`` inside the installed pybullet_data folder, a
    relative path under ``base_dir`` (None: the working directory), an absolute path as it is."""
    if text.startswith(PYBULLET_DATA_PREFIX):
        from app.kinematics.robots import pybullet_data_path

        return pybullet_data_path() / text[len(PYBULLET_DATA_PREFIX):]
    path = Path(text).expanduser()
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    return path


def max_object_width_m() -> float:
    """The widest narrowest-horizontal-side [m] an object may have: the open jaws less the margin."""
    return JAW_OPENING_M - JAW_MARGIN_M


def measure_model(text: str, class_name: str, scale: tuple[float, float], mass_kg: tuple[float, float],
                  friction: float, key: str, name: str = "", base_dir: str | Path | None = None) -> ObjectModel:
    """Read and measure a model file (see the module docstring for what is refused).

    text: the path as written (:func:`resolve_model_path`); key: the prefix of the error lines
    (``objects.models[0]`` gives ``objects.models[0].path: got 'x.obj'; expected ...``); name:
    the model's name (default: the file's stem)."""
    path = resolve_model_path(text, base_dir)

    def refuse(field_name: str, value, expected: str):
        raise ValueError(f"{key}.{field_name}: got {value!r}; expected {expected}")

    if not path.is_file():
        where = "" if str(path) == text else f" (no file at {path})"
        refuse("path", text, f"an existing OBJ, STL or URDF file{where}")
    suffix = path.suffix.lower()
    if suffix not in MODEL_SUFFIXES:
        refuse("path", text, f"an OBJ, STL or URDF file (a name ending in {', '.join(MODEL_SUFFIXES)})")
    try:
        content = path.read_bytes()
    except OSError as exc:
        refuse("path", text, f"a readable file (cannot read it: {exc.strerror or exc})")
    common = dict(name=name or path.stem, class_name=class_name, path=str(path), scale=tuple(scale),
                  mass_kg=tuple(mass_kg), friction=float(friction), sha256=hashlib.sha256(content).hexdigest())
    if suffix == ".urdf":
        extent, centre_xy, own_look, poses = _measure_urdf(path, float(np.mean(mass_kg)), float(friction),
                                                           float(np.mean(scale)), lambda why: refuse("path", text, why))
        (file_height, file_share), (rest, rest_share) = poses
        model = ObjectModel(kind="urdf", extent_m=extent, own_look=own_look, footprint_centre_m=centre_xy,
                            rest_height_m=rest, file_height_m=file_height,
                            top_plane_share=max(file_share, rest_share), **common)
    else:
        try:
            mesh = read_mesh(path)
        except ValueError as exc:
            refuse("path", text, f"a readable, non-empty {suffix[1:].upper()} mesh ({exc})")
        extent = tuple(float(v) for v in mesh.extent)
        hull = mesh.hull_volume()
        if hull < MIN_SOLID_M3:
            size = " x ".join(f"{v:.3g}" for v in extent)
            refuse("path", text, f"a solid mesh (this one encloses no volume: {size} m at scale 1)")
        concave = not (mesh.is_closed() and abs(mesh.signed_volume()) >= CONVEX_FILL * hull)
        look = obj_look(path)
        centroid = mesh.centroid()
        box_centre = (mesh.lower + mesh.upper) / 2 - centroid
        model = ObjectModel(kind="mesh", extent_m=extent, centre_m=tuple(float(v) for v in centroid),
                            concave=concave, rgb=None if look.textured else look.rgb, own_look=look.own,
                            footprint_centre_m=(float(box_centre[0]), float(box_centre[1])),
                            rest_height_m=extent[2], file_height_m=extent[2],
                            **common)  # a texture is drawn untinted (white)
    narrowest = min(model.extent_m[0], model.extent_m[1])
    limit = max_object_width_m()
    if narrowest * model.scale[1] > limit:
        hint = "; is the mesh in millimetres? (scale 0.001 makes them metres)" if narrowest > 1.0 else ""
        value = model.scale[1] if model.scale[0] == model.scale[1] else list(model.scale)
        refuse("scale", value, f"a scale at which {path.name} fits the open jaws: its narrowest horizontal side "
               f"is {narrowest * model.scale[1]:.3g} m at scale {model.scale[1]:g}, at most {limit:.3g} m fits "
               f"(the jaws open {JAW_OPENING_M:g} m), so a scale up to {limit / narrowest:.3g}{hint}")
    return model


def _measure_urdf(path: Path, mass_kg: float, friction: float, scale: float, refuse) \
        -> tuple[tuple[float, float, float], tuple[float, float], bool, tuple[tuple[float, float], ...]]:
    """(collision extent at scale 1 [m], the centre of its horizontal extent relative to the base
    frame (2,) [m], whether its visuals carry materials, and (height [m], top plane share at
    ``scale``) in its file's orientation and at rest) of a one-link URDF, loaded once at the
    origin in a throwaway physics server, then dropped on a floor with ``mass_kg`` and
    ``friction`` as the cell gives them (a file's duck lies on its side and stands up)."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        refuse(f"a URDF (XML) file ({exc})")
    links = root.findall("link") if root.tag == "robot" else []
    if len(links) != 1:
        refuse(f"a URDF with one link, a rigid object (it has {len(links)} <link> elements under <robot>)")
    own_look = root.find("material") is not None or any(v.find("material") is not None
                                                         for v in links[0].findall("visual"))
    for mesh in links[0].findall("visual/geometry/mesh"):
        filename = mesh.get("filename", "")
        own_look = own_look or obj_look(path.parent / filename).own
    with BulletClient() as sim:
        try:
            body = sim.load_urdf(path, maximal_coordinates=True)
        except Exception as exc:  # PyBullet raises its own error type for a file it cannot load
            refuse(f"a URDF PyBullet can load ({str(exc).strip() or type(exc).__name__})")
        lo, hi = (np.array(v) for v in sim.p.getAABB(body, -1, physicsClientId=sim.id))
        extent = tuple(float(v) for v in np.maximum(hi - lo, 0.0))
        if min(extent) <= 1e-4:
            refuse(f"a solid object (its collision shape has no volume: {' x '.join(f'{v:.3g}' for v in extent)} m)")
        in_file = _top_surface(sim, body, scale)
        at_rest = _rest_pose(sim, body, mass_kg, friction, scale)
    centre = (lo + hi) / 2
    return extent, (float(centre[0]), float(centre[1])), own_look, (in_file, at_rest)


def _rest_pose(sim: BulletClient, body: int, mass_kg: float, friction: float, scale: float) -> tuple[float, float]:
    """(height [m], top plane share) of ``body`` once it has come to rest on a floor (z = 0),
    dropped from REST_DROP_M (:func:`_top_surface`)."""
    p = sim.p
    floor = p.createMultiBody(0, p.createCollisionShape(p.GEOM_PLANE, physicsClientId=sim.id), physicsClientId=sim.id)
    p.changeDynamics(floor, -1, lateralFriction=0.8, physicsClientId=sim.id)
    finish_body(sim, body, mass_kg, friction, REST_DROP_M, box_inertia=True)
    for _ in range(REST_SETTLE_STEPS):
        p.stepSimulation(physicsClientId=sim.id)
    return _top_surface(sim, body, scale, 0.0)


def _top_surface(sim: BulletClient, body: int, scale: float, bottom_z: float | None = None) -> tuple[float, float]:
    """(height of ``body``'s top above ``bottom_z`` [m] (None: above its own lowest point), the
    largest plane share of its top surface at ``scale``) as vertical rays cast REST_RAY_PITCH_M
    apart (at that scale) over its footprint hit it, down from above (up from below for its
    lowest point); the share counts the hits more than TOP_SURFACE_ABOVE_M above the bottom at
    that scale (as the cell's clouds leave out the belt). Not its bounding box: that grows by the
    collision margin at both ends (2-4 mm for a convex hull), and a hull that sinks into the floor
    stretches it further (the teddy's by 22 mm)."""
    lo, hi = (np.array(v) for v in sim.p.getAABB(body, -1, physicsClientId=sim.id))
    pitch = REST_RAY_PITCH_M / scale  # REST_RAY_PITCH_M apart at that scale
    X, Y = np.meshgrid(np.arange(lo[0], hi[0] + pitch, pitch), np.arange(lo[1], hi[1] + pitch, pitch))
    xy = np.column_stack([X.ravel(), Y.ravel()])
    above = _ray_hits(sim, body, xy, hi[2] + 0.01, lo[2] - 0.01)
    if not len(above):
        return float(hi[2] - lo[2]), 1.0
    if bottom_z is None:
        below = _ray_hits(sim, body, xy, lo[2] - 0.01, hi[2] + 0.01)
        bottom_z = float(below[:, 2].min()) if len(below) else float(lo[2])
    top = float(above[:, 2].max() - bottom_z)
    return top, largest_plane_share(scale * above[scale * (above[:, 2] - bottom_z) > TOP_SURFACE_ABOVE_M])


def _ray_hits(sim: BulletClient, body: int, xy: np.ndarray, from_z: float, to_z: float) -> np.ndarray:
    """Where vertical rays at ``xy`` (N, 2), cast from ``from_z`` to ``to_z``, first hit ``body``: (M, 3) [m]."""
    points = []
    for k in range(0, len(xy), RAYS_PER_BATCH):
        chunk = xy[k:k + RAYS_PER_BATCH]
        starts = np.column_stack([chunk, np.full(len(chunk), from_z)])
        ends = np.column_stack([chunk, np.full(len(chunk), to_z)])
        hits = sim.p.rayTestBatch(starts.tolist(), ends.tolist(), physicsClientId=sim.id)
        points += [h[3] for h in hits if h[0] == body]
    return np.asarray(points, dtype=float).reshape(-1, 3)


REST_DROP_M = 0.005  # the rest height's drop onto the floor
REST_SETTLE_STEPS = 480  # 2 s at the client's 240 Hz
REST_RAY_PITCH_M = 0.002  # the rest height's ray grid, at the model's middle scale
TOP_SURFACE_ABOVE_M = 0.005  # the top plane share leaves out what lies this low
RAYS_PER_BATCH = 16384  # PyBullet's limit for one rayTestBatch


def model_cache_dir() -> Path:
    """Where decompositions are kept: $XDG_CACHE_HOME/graspdemo, else ~/.cache/graspdemo."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "graspdemo"


def collision_file(sim: BulletClient, model: ObjectModel, cache_dir: str | Path | None = None) -> Path:
    """The mesh file the model collides as: the file itself (convex: PyBullet takes its hull), or
    its V-HACD decomposition (concave), computed on first use and cached in ``cache_dir``/vhacd
    (None: :func:`model_cache_dir`). A URDF's own collision shapes are used as they are."""
    if model.kind != "mesh" or not model.concave:
        return Path(model.path)
    folder = Path(cache_dir if cache_dir is not None else model_cache_dir()) / "vhacd"
    target = folder / f"{model.sha256}-r{VHACD_RESOLUTION}.obj"
    if target.is_file():
        return target
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"vhacd cache: cannot create {folder} ({exc.strerror or exc}); set XDG_CACHE_HOME "
                         "to a writable folder") from None
    stem = folder / f".{model.sha256}-{os.getpid()}"
    source = Path(model.path)
    try:
        if source.suffix.lower() != ".obj":  # V-HACD reads OBJ only
            write_obj(read_mesh(source), stem.with_suffix(".in.obj"))
            source = stem.with_suffix(".in.obj")
        with native_output_silenced():
            sim.p.vhacd(str(source), str(stem.with_suffix(".obj")), str(stem.with_suffix(".log")),
                        resolution=VHACD_RESOLUTION)
        out = stem.with_suffix(".obj")
        if not out.is_file() or "\nv " not in "\n" + out.read_text():
            raise ValueError(f"vhacd: no convex decomposition of {model.path}")
        os.replace(out, target)  # atomic: two processes decomposing the same mesh both end well
    finally:
        for suffix in (".in.obj", ".obj", ".log"):
            stem.with_suffix(suffix).unlink(missing_ok=True)
    return target


def create_model_body(sim: BulletClient, model: ObjectModel, collision: Path, scale: float, mass_kg: float,
                      rgb, xy, bottom_z: float, yaw_rad: float) -> int:
    """Build one object of ``model`` at ``scale`` above ``xy`` (2,) [m], yawed about +z, its lowest
    point at ``bottom_z`` [m]; ``collision``: :func:`collision_file`; ``rgb``: its colour, or None
    for the file's own."""
    p = sim.p
    quat = p.getQuaternionFromEuler([0.0, 0.0, yaw_rad])
    start = [float(xy[0]), float(xy[1]), bottom_z + 1.0]
    if model.kind == "urdf":
        body = sim.load_urdf(model.path, start, quat, global_scaling=scale, maximal_coordinates=True)
        if rgb is not None:
            p.changeVisualShape(body, -1, rgbaColor=[*rgb, 1.0], physicsClientId=sim.id)
    else:
        offset = (-np.asarray(model.centre_m) * scale).tolist()  # the body's frame at the centre of mass
        colour = rgb if rgb is not None else (model.rgb or (1.0, 1.0, 1.0))  # white lets a texture show
        with native_output_silenced():
            col = p.createCollisionShape(p.GEOM_MESH, fileName=str(collision), meshScale=[scale] * 3,
                                         collisionFramePosition=offset, physicsClientId=sim.id)
            vis = p.createVisualShape(p.GEOM_MESH, fileName=model.path, meshScale=[scale] * 3,
                                      visualFramePosition=offset, rgbaColor=[*colour, 1.0], physicsClientId=sim.id)
        if col < 0 or vis < 0:
            raise ValueError(f"model {model.name}: PyBullet could not build {model.path}")
        body = p.createMultiBody(mass_kg, col, vis, start, quat, useMaximalCoordinates=True, physicsClientId=sim.id)
    return finish_body(sim, body, mass_kg, model.friction, bottom_z, box_inertia=True)
