"""Quadratic triangle meshes: corners from Triangle, mid-side nodes rebuilt here.

A `Mesh` is plain arrays (structure of arrays): `nodes (n, 2)`, `triangles (m, 6)` in the
local order of `pfemkit.fem.element`. Corner nodes come first (`n_corners` of them), the
mid-side nodes after them, so the particles of a PFEM run are `nodes[:n_corners]`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pfemkit.fem.element import EDGES


@dataclass(frozen=True)
class Mesh:
    nodes: np.ndarray  # (n, 2) m
    triangles: np.ndarray  # (m, 6) int
    n_corners: int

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
        p = self.nodes[self.corner_triangles]
        return 0.5 * (
            (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
            - (p[:, 2, 0] - p[:, 0, 0]) * (p[:, 1, 1] - p[:, 0, 1])
        )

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


def quadratic_mesh(points: np.ndarray, corner_triangles: np.ndarray) -> Mesh:
    """Add one mid-side node per unique edge to a linear triangulation.

    Triangles are reoriented counter-clockwise; unused points are kept (they are
    particles without an element and are reported by the remesher, not dropped here).
    """
    points = np.asarray(points, dtype=float)
    tri = np.asarray(corner_triangles, dtype=np.int64).copy()
    p = points[tri]
    twice_area = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 2, 0] - p[:, 0, 0]) * (
        p[:, 1, 1] - p[:, 0, 1]
    )
    cw = twice_area < 0
    tri[cw] = tri[cw][:, [0, 2, 1]]
    edges = np.sort(tri[:, EDGES].reshape(-1, 2), axis=1)
    # one integer key per edge: same order as np.unique(axis=0), ~50x faster
    base = max(points.shape[0], 1)
    keys, inverse = np.unique(edges[:, 0] * base + edges[:, 1], return_inverse=True)
    unique = np.column_stack([keys // base, keys % base])
    n = points.shape[0]
    mid = 0.5 * (points[unique[:, 0]] + points[unique[:, 1]])
    triangles = np.hstack([tri, n + inverse.reshape(-1, 3)])
    return Mesh(nodes=np.vstack([points, mid]), triangles=triangles, n_corners=n)


def triangulate_polygon(polygon: np.ndarray, max_area: float, min_angle: float = 30.0) -> Mesh:
    """Quality-constrained Delaunay mesh of a simple polygon (counter-clockwise, not closed)."""
    import triangle

    polygon = np.asarray(polygon, dtype=float)
    n = polygon.shape[0]
    segments = np.column_stack([np.arange(n), (np.arange(n) + 1) % n])
    out = triangle.triangulate(
        {"vertices": polygon, "segments": segments}, f"pq{min_angle:g}a{max_area:.12g}Q"
    )
    return quadratic_mesh(out["vertices"], out["triangles"])
