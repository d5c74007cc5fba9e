"""Graded meshes: an element area bound that grows with depth below the free surface.

A landslide moves a shallow layer over ground that barely deforms, so a mesh fine enough for the
slide everywhere spends most of its triangles where nothing happens (the Cà Mengoni section of the
seed: 242 m of ground under a slide a few tens of metres deep). `Grading` keeps the scene's
`max_area` within `depth` of the free surface and lets the element size √area grow linearly with
depth over `transition` to that of `deep_area`. Depth is the distance to the free surface, the
boundary edges not held by a support, so it follows the surface as it moves in a PFEM run: the
remesher evaluates the bound on the current surface at every remesh (`pfemkit_plugins.remesher`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pfemkit.fem.adapt import refine
from pfemkit.fem.mesh import Mesh, MeshError, corner_boundary_edges

# refinements of `graded_mesh` at most: each meets the bound at the centroids of the mesh before it,
# so that a bound falling towards the surface needs a few (3-4 on the examples)
GRADING_PASSES = 12

# points × segments handled at once by `distance_to_segments` (memory: ~40 bytes each)
_CHUNK = 4_000_000


@dataclass(frozen=True)
class Grading:
    """The area bound of a graded mesh (m²) as a function of depth below the free surface (m)."""

    surface_area: float  # m², the bound within `depth` of the surface (the scene's max_area)
    depth: float  # m
    transition: float  # m, over which √area grows linearly to √deep_area
    deep_area: float  # m², the bound from depth + transition down

    def area_at(self, depth: np.ndarray) -> np.ndarray:
        """The bound (m²) at each depth (m)."""
        d = np.asarray(depth, dtype=float)
        if self.transition > 0:
            s = np.clip((d - self.depth) / self.transition, 0.0, 1.0)
        else:
            s = (d > self.depth).astype(float)
        h0, h1 = np.sqrt(self.surface_area), np.sqrt(self.deep_area)
        return (h0 + s * (h1 - h0)) ** 2

    def areas(self, points: np.ndarray, surface: np.ndarray) -> np.ndarray:
        """The bound (m²) at `points` (k, 2) below the free surface `surface` (s, 2, 2): its segments'
        end points, m. Without a free surface every point is at the surface."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if len(surface) == 0:
            return np.full(points.shape[0], float(self.surface_area))
        return self.area_at(distance_to_segments(points, surface))


def distance_to_segments(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distance (k,) from each of `points` (k, 2) to the nearest of `segments` (s, 2, 2), m."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    seg = np.asarray(segments, dtype=float).reshape(-1, 2, 2)
    a, d = seg[:, 0], seg[:, 1] - seg[:, 0]
    dd = np.einsum("ij,ij->i", d, d)
    dd = np.where(dd > 0, dd, 1.0)  # a zero-length segment is its end point (t = 0 below)
    out = np.empty(points.shape[0])
    step = max(1, _CHUNK // max(len(seg), 1))
    for i in range(0, points.shape[0], step):
        p = points[i : i + step, None, :] - a[None]  # (c, s, 2)
        t = np.clip(np.einsum("csj,sj->cs", p, d) / dd, 0.0, 1.0)
        gap = p - t[..., None] * d[None]
        out[i : i + step] = np.sqrt(np.min(np.einsum("csj,csj->cs", gap, gap), axis=1))
    return out


def free_surface(nodes: np.ndarray, boundary_edges: np.ndarray, pinned: np.ndarray) -> np.ndarray:
    """The free surface (s, 2, 2), m: the boundary edges (corner pairs) of which at least one end is not
    `pinned` (a node with a fixed dof: base and walls). A wall's top corner is pinned and its free
    neighbour is not, so the surface runs to the walls."""
    edges = np.asarray(boundary_edges, dtype=np.int64).reshape(-1, 2)
    free = ~(pinned[edges[:, 0]] & pinned[edges[:, 1]])
    return np.asarray(nodes, dtype=float)[edges[free]]


def mesh_free_surface(mesh: Mesh, fixed_dofs: np.ndarray) -> np.ndarray:
    """`free_surface` of a mesh under its fixed dofs (2 n_nodes,) bool."""
    fixed = np.asarray(fixed_dofs, dtype=bool).reshape(-1, 2)
    pinned = np.asarray(fixed.any(axis=1), dtype=bool)
    return free_surface(mesh.nodes, corner_boundary_edges(mesh.corner_triangles), pinned)


def graded_mesh(
    mesh: Mesh,
    grading: Grading,
    surface: np.ndarray,
    kept_edges: Callable[[Mesh], np.ndarray],
    min_angle: float = 30.0,
) -> Mesh:
    """`mesh` (meshed at `grading.deep_area`) refined by Triangle until every triangle's area is at most
    the bound at its centroid under the free surface `surface` (s, 2, 2), keeping `kept_edges(mesh)`
    (k, 2) corner pairs (the boundary, region edges) as edges. Raises MeshError if that takes more than
    GRADING_PASSES refinements."""
    current = mesh
    for _ in range(GRADING_PASSES):
        centroids = current.nodes[current.corner_triangles].mean(axis=1)
        bound = grading.areas(centroids, surface)
        over = current.areas() > bound * (1 + 1e-9)
        if not over.any():
            return current
        current = refine(current, np.where(over, bound, -1.0), kept_edges(current), min_angle)
    raise MeshError(f"the graded mesh still had triangles above their area bound after {GRADING_PASSES} refinements")
