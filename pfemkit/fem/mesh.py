"""Quadratic triangle meshes: corners from Triangle, mid-side nodes rebuilt here.

A `Mesh` is plain arrays (structure of arrays): `nodes (n, 2)`, `triangles (m, 6)` in the
local order of `pfemkit.fem.element`. Corner nodes come first (`n_corners` of them), the
mid-side nodes after them, so the particles of a PFEM run are `nodes[:n_corners]`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pfemkit.fem.element import EDGES


@dataclass(frozen=True)
class Mesh:
    nodes: np.ndarray  # (n, 2) m
    triangles: np.ndarray  # (m, 6) int
    n_corners: int
    # the corners where Triangle made them, in the canonical frame of `pfemkit.fem.frame` (None for
    # meshes made otherwise): a refinement starts from these, not from the nodes mapped back and
    # forth, whose rounding would let Triangle flip edges of the mesh it was given
    canonical: np.ndarray | None = field(default=None, compare=False, repr=False)

    @property
    def n_nodes(self) -> int:
        return self.nodes.shape[0]

    @property
    def n_triangles(self) -> int:
        return self.triangles.shape[0]

    @property
    def corner_triangles(self) -> np.ndarray:
        return self.triangles[:, :3]

    def areas(self) -> np.ndarray:
        return signed_areas(self.nodes[self.corner_triangles])

    def area(self) -> float:
        return float(self.areas().sum())

    def stress_node_coordinates(self) -> np.ndarray:
        """Coordinates of the stress nodes (m*3, 2): the corners of each element."""
        return self.nodes[self.corner_triangles].reshape(-1, 2)

    def min_angle_deg(self) -> float:
        p = self.nodes[self.corner_triangles]
        angles = []
        for k in range(3):
            a = p[:, (k + 1) % 3] - p[:, k]
            b = p[:, (k + 2) % 3] - p[:, k]
            cosang = np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
            angles.append(np.degrees(np.arccos(np.clip(cosang, -1, 1))))
        return float(np.min(angles))


def signed_areas(p: np.ndarray) -> np.ndarray:
    """Areas (m,) of triangles given by their corners (m, 3, 2), positive counter-clockwise, m²."""
    return 0.5 * (
        (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 2, 0] - p[:, 0, 0]) * (p[:, 1, 1] - p[:, 0, 1])
    )


def quadratic_mesh(points: np.ndarray, corner_triangles: np.ndarray) -> Mesh:
    """Add one mid-side node per unique edge to a linear triangulation.

    Triangles are reoriented counter-clockwise; unused points are kept (they are
    particles without an element and are reported by the remesher, not dropped here).
    """
    points = np.asarray(points, dtype=float)
    tri = np.asarray(corner_triangles, dtype=np.int64).copy()
    cw = signed_areas(points[tri]) < 0
    tri[cw] = tri[cw][:, [0, 2, 1]]
    edges = np.sort(tri[:, EDGES].reshape(-1, 2), axis=1)
    # one integer key per edge: a 1-D unique, same order as np.unique(axis=0) and many times faster
    base = max(points.shape[0], 1)
    keys, inverse = np.unique(edges[:, 0] * base + edges[:, 1], return_inverse=True)
    unique = np.column_stack([keys // base, keys % base])
    n = points.shape[0]
    mid = 0.5 * (points[unique[:, 0]] + points[unique[:, 1]])
    triangles = np.hstack([tri, n + inverse.reshape(-1, 3)])
    return Mesh(nodes=np.vstack([points, mid]), triangles=triangles, n_corners=n)


# Triangle's area switch bounds the area of every triangle; its quality meshes average about 0.6 of
# it, so area / max_area is a lower bound of the count and a safe estimate to refuse a mesh on.
AREA_TOLERANCE = 1e-9  # relative: the mesh must cover the polygon exactly, up to rounding


class MeshError(ValueError):
    """A mesh that cannot be built as asked (too many triangles, or not covering its polygon)."""


def polygon_area(polygon: np.ndarray) -> float:
    """Signed area of a polygon (counter-clockwise positive), m²."""
    p = np.asarray(polygon, dtype=float)
    return 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))


def estimated_triangles(polygon: np.ndarray, max_area: float) -> float:
    """A lower bound of the triangles Triangle makes for `polygon` under `max_area` (area / max_area),
    in the canonical frame Triangle meshes it in (`pfemkit.fem.frame`)."""
    from pfemkit.fem.frame import MeshingFrame

    frame = MeshingFrame.of(polygon)
    return abs(polygon_area(frame.canonical(polygon))) / frame.canonical_area(max_area)


def triangulate_polygon(polygon: np.ndarray, max_area: float, min_angle: float = 30.0) -> Mesh:
    """Quality-constrained Delaunay mesh of a simple polygon (counter-clockwise, not closed).

    Meshed in the canonical frame (`pfemkit.fem.frame`: translated and scaled scenes mesh alike),
    returned in the user's coordinates with the polygon's vertices as the first corner nodes.
    Raises MeshError when the mesh does not cover the polygon to `AREA_TOLERANCE`.
    """
    from pfemkit.fem.frame import triangulate_pslg

    polygon = np.asarray(polygon, dtype=float)
    n = polygon.shape[0]
    segments = np.column_stack([np.arange(n), (np.arange(n) + 1) % n])
    return triangulate_pslg(polygon, segments, polygon, max_area, min_angle)


def straight_sided(mesh: Mesh, corners: np.ndarray) -> Mesh:
    """The mesh with its corners at `corners` (n_corners, 2) and mid-side nodes halfway between them."""
    nodes = mesh.nodes.copy()
    nodes[: mesh.n_corners] = corners
    t = mesh.triangles
    for k, (i, j) in enumerate(EDGES):
        nodes[t[:, 3 + k]] = 0.5 * (corners[t[:, i]] + corners[t[:, j]])
    return Mesh(nodes=nodes, triangles=t, n_corners=mesh.n_corners)


def compact(mesh: Mesh) -> tuple[Mesh, np.ndarray]:
    """Drop nodes that no triangle uses (detached particles); returns the mesh and the kept old indices."""
    used = np.zeros(mesh.n_nodes, dtype=bool)
    used[mesh.triangles.ravel()] = True
    if used.all():
        return mesh, np.arange(mesh.n_nodes)
    keep = np.flatnonzero(used)  # ascending: corners stay first
    new_index = np.full(mesh.n_nodes, -1, dtype=np.int64)
    new_index[keep] = np.arange(keep.size)
    n_corners = int(np.count_nonzero(used[: mesh.n_corners]))
    return Mesh(nodes=mesh.nodes[keep], triangles=new_index[mesh.triangles], n_corners=n_corners), keep


def corner_boundary_edges(corner_triangles: np.ndarray) -> np.ndarray:
    """(k, 2) sorted corner pairs of the edges used by exactly one triangle (any orientation)."""
    t = np.asarray(corner_triangles)[:, :3]
    if len(t) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    e = np.sort(np.vstack([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    return uniq[counts == 1]
