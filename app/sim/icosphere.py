"""A finely tessellated sphere mesh (subdivided icosahedron), pure numpy.

PyBullet's built-in sphere visual is a coarse mesh: its flat facets lie up to several percent of
the radius inside the sphere, which moves a known-radius fit of the rendered depth away from the
camera by millimetres. A level-4 icosphere (5,120 faces, ~4 deg between neighbouring vertices)
sags at most 0.08 % of the radius, and :func:`sphere_mesh` scales it so that the mean distance
of its surface from the centre equals the radius asked for.
"""

from __future__ import annotations

import numpy as np


def _middle(vertices: list, midpoint: dict, a: int, b: int) -> int:
    """Index of the unit vertex halfway between a and b, created once per edge."""
    key = (min(a, b), max(a, b))
    if key not in midpoint:
        m = vertices[a] + vertices[b]
        vertices.append(m / np.linalg.norm(m))
        midpoint[key] = len(vertices) - 1
    return midpoint[key]


def icosphere(level: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Unit-sphere vertices (V, 3) and triangle indices (F, 3), counter-clockwise seen from outside."""
    if not 0 <= level <= 6:
        raise ValueError(f"icosphere: level {level}; expected 0..6")
    t = (1.0 + 5.0 ** 0.5) / 2.0
    verts = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
             (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2),
             (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5),
             (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    vertices = [np.array(v, dtype=float) / np.linalg.norm(v) for v in verts]
    for _ in range(level):
        midpoint: dict[tuple[int, int], int] = {}
        refined = []
        for a, b, c in faces:
            ab, bc, ca = (_middle(vertices, midpoint, i, j) for i, j in ((a, b), (b, c), (c, a)))
            refined += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = refined
    return np.array(vertices), np.array(faces, dtype=np.int64)


def mean_surface_radius(vertices: np.ndarray, faces: np.ndarray, samples_per_side: int = 6) -> float:
    """Area-weighted mean distance from the origin of the mesh's surface (its faces, not vertices)."""
    n = samples_per_side
    bary = np.array([(i, j, n - i - j) for i in range(n + 1) for j in range(n + 1 - i)], dtype=float) / n
    A, B, C = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    points = bary[:, 0, None, None] * A + bary[:, 1, None, None] * B + bary[:, 2, None, None] * C
    area = 0.5 * np.linalg.norm(np.cross(B - A, C - A), axis=1)
    return float(np.sum(np.linalg.norm(points, axis=2).mean(axis=0) * area) / area.sum())


def sphere_mesh(radius_m: float, level: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) [m] and faces of an icosphere whose mean surface radius is ``radius_m``."""
    vertices, faces = icosphere(level)
    return vertices * (radius_m / mean_surface_radius(vertices, faces)), faces


def write_obj(path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Wavefront OBJ with per-vertex normals pointing outwards (the mesh is centred on the origin)."""
    normals = vertices / np.linalg.norm(vertices, axis=1, keepdims=True)
    lines = [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in vertices]
    lines += [f"vn {x:.9f} {y:.9f} {z:.9f}" for x, y, z in normals]
    lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in faces + 1]
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")
