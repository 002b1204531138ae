"""Triangle meshes from OBJ and STL files, and the measures an object needs before it is built.

Pure numpy, no simulator: read a mesh (:func:`read_mesh`), its extents, enclosed volume, centroid,
convex-hull volume and whether it is closed, and an OBJ's own look (the first material's diffuse
colour or texture in its .mtl). Coordinates are the file's own, in metres before any scale.
Errors are ValueError with a short reason (the caller adds the key it came from).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MESH_SUFFIXES = (".obj", ".stl")


@dataclass(frozen=True)
class Mesh:
    """vertices (N, 3) [m, file frame]; faces (M, 3) vertex indices, triangles."""

    vertices: np.ndarray
    faces: np.ndarray

    @property
    def lower(self) -> np.ndarray:
        return self.used_vertices.min(axis=0)

    @property
    def upper(self) -> np.ndarray:
        return self.used_vertices.max(axis=0)

    @property
    def extent(self) -> np.ndarray:
        """Axis-aligned size (3,) [m] of the vertices the faces use."""
        return self.upper - self.lower

    @property
    def used_vertices(self) -> np.ndarray:
        return self.vertices[np.unique(self.faces)]

    def signed_volume(self) -> float:
        """Enclosed volume [m^3] by the divergence theorem (meaningful for a closed mesh; negative
        when the faces wind inwards)."""
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)

    def centroid(self) -> np.ndarray:
        """The solid's centre of mass (3,) [m] at uniform density for a closed mesh; the vertices'
        bounding-box centre otherwise (or when the volume vanishes)."""
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        v = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
        total = v.sum()
        if not self.is_closed() or abs(total) < 1e-15:
            return (self.lower + self.upper) / 2.0
        return ((a + b + c) / 4.0 * v[:, None]).sum(axis=0) / total

    def is_closed(self) -> bool:
        """Every edge shared by exactly two faces (a watertight surface)."""
        edges = np.sort(np.concatenate([self.faces[:, [0, 1]], self.faces[:, [1, 2]], self.faces[:, [2, 0]]]), axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        return bool(np.all(counts == 2))

    def hull_volume(self) -> float:
        """Volume [m^3] of the vertices' convex hull; 0 for flat or degenerate meshes."""
        from scipy.spatial import ConvexHull, QhullError

        points = self.used_vertices
        if len(points) < 4:
            return 0.0
        try:
            return float(ConvexHull(points).volume)
        except QhullError:  # coplanar or collinear points
            return 0.0


def read_mesh(path: str | Path) -> Mesh:
    """The triangles of an OBJ (polygons fanned into triangles) or STL (binary or ASCII) file.
    ValueError: unreadable, malformed, or without a single triangle."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise ValueError(f"not a mesh file (expected {', '.join(MESH_SUFFIXES)})")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"cannot read the file ({exc.strerror or exc})") from None
    mesh = _read_obj(data) if suffix == ".obj" else _read_stl(data)
    if len(mesh.faces) == 0:
        raise ValueError("an empty mesh (no triangles)")
    if not np.all(np.isfinite(mesh.vertices)):
        raise ValueError("vertices that are not finite numbers")
    return mesh


def _read_obj(data: bytes) -> Mesh:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError("not an OBJ text file (not UTF-8)") from None
    vertices, faces = [], []
    for number, line in enumerate(text.splitlines(), start=1):
        parts = line.split()
        if not parts:
            continue
        try:
            if parts[0] == "v":
                vertices.append([float(x) for x in parts[1:4]])
                if len(vertices[-1]) != 3:
                    raise ValueError
            elif parts[0] == "f":
                # "f 1 2 3", "f 1/1/1 2/2/2 ...": the vertex index comes first; negative counts back.
                ids = [int(p.split("/")[0]) for p in parts[1:]]
                ids = [i - 1 if i > 0 else len(vertices) + i for i in ids]
                if len(ids) < 3 or any(not 0 <= i < len(vertices) for i in ids):
                    raise ValueError
                faces.extend([ids[0], ids[k], ids[k + 1]] for k in range(1, len(ids) - 1))
        except ValueError:
            raise ValueError(f"malformed OBJ line {number}: {line.strip()[:60]!r}") from None
    return Mesh(np.asarray(vertices, dtype=float).reshape(-1, 3), np.asarray(faces, dtype=int).reshape(-1, 3))


def _read_stl(data: bytes) -> Mesh:
    if len(data) >= 84:
        (count,) = struct.unpack_from("<I", data, 80)
        if len(data) == 84 + 50 * count:  # binary: 80-byte header, count, 50 bytes per triangle
            records = np.frombuffer(data, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]),
                                    count=count, offset=84)
            return _indexed(records["v"].reshape(-1, 3).astype(float))
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        raise ValueError("not an STL file (neither binary nor ASCII)") from None
    corners = []
    for number, line in enumerate(text.splitlines(), start=1):
        parts = line.split()
        if parts[:1] == ["vertex"]:
            try:
                corners.append([float(x) for x in parts[1:4]])
            except ValueError:
                raise ValueError(f"malformed STL line {number}: {line.strip()[:60]!r}") from None
    if not text.lstrip().startswith("solid") or len(corners) % 3:
        raise ValueError("not an STL file (neither binary nor ASCII)")
    return _indexed(np.asarray(corners, dtype=float).reshape(-1, 3))


def _indexed(corners: np.ndarray) -> Mesh:
    """Triangle corners (3k, 3) as shared vertices and faces (STL repeats each vertex)."""
    if len(corners) == 0:
        return Mesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=int))
    vertices, inverse = np.unique(corners, axis=0, return_inverse=True)
    return Mesh(vertices, inverse.reshape(-1, 3))


@dataclass(frozen=True)
class MeshLook:
    """An OBJ's own appearance: rgb (its first material's diffuse colour Kd in [0, 1]) and
    whether that material has a texture image (map_Kd)."""

    rgb: tuple[float, float, float] | None = None
    textured: bool = False

    @property
    def own(self) -> bool:
        return self.rgb is not None or self.textured


def obj_look(path: str | Path) -> MeshLook:
    """The look an OBJ file's .mtl gives it (STL files and OBJs without a material: none)."""
    path = Path(path)
    if path.suffix.lower() != ".obj":
        return MeshLook()
    text = path.read_text(errors="replace")
    libraries = [line.split(maxsplit=1)[1].strip() for line in text.splitlines()
                 if line.startswith("mtllib") and len(line.split()) > 1]
    used = [line.split(maxsplit=1)[1].strip() for line in text.splitlines()
            if line.startswith("usemtl") and len(line.split()) > 1]
    for library in libraries:
        mtl = path.parent / library
        if not mtl.is_file():
            continue
        materials: dict[str, MeshLook] = {}
        current = None
        for line in mtl.read_text(errors="replace").splitlines():
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "newmtl" and len(parts) > 1:
                current = parts[1]
                materials[current] = MeshLook()
            elif current is not None and parts[0] == "Kd" and len(parts) >= 4:
                try:
                    rgb = tuple(float(np.clip(float(x), 0.0, 1.0)) for x in parts[1:4])
                except ValueError:
                    continue
                materials[current] = MeshLook(rgb, materials[current].textured)
            elif current is not None and parts[0] == "map_Kd" and len(parts) > 1:
                textured = (mtl.parent / parts[-1]).is_file()
                materials[current] = MeshLook(materials[current].rgb, textured)
        name = next((u for u in used if u in materials), next(iter(materials), None))
        if name is not None and materials[name].own:
            return materials[name]
    return MeshLook()


def write_obj(mesh: Mesh, path: str | Path) -> None:
    """The mesh as a plain OBJ (what V-HACD reads)."""
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in mesh.vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces]
    Path(path).write_text("\n".join(lines) + "\n")
