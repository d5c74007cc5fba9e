"""Mesh adaptivity for limit analysis: where a collapse mechanism needs smaller elements, and a
refinement of the mesh there that keeps its boundary and region edges.

The indicator of an element is its share of the mechanism's plastic dissipation,
∫ σ:ε̇ dA (or of its strain rate, ∫ ε̇_eq dA): the error of a
discretized collapse load sits where the velocity field has to bend, on the slip surfaces
(Borges, Zouain, Costa & Feijóo 2001; Lyamin, Sloan, Krabbenhøft & Hjiaj 2005; Ciria, Peraire
& Bonet 2008; OptumG2's adaptivity on shear dissipation). Elements are marked by
Dörfler's rule and refined by Triangle (`r`: a refinement of the given mesh, so every
vertex and edge constraint stays), with a per-triangle area bound and the mesh's quality.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pfemkit.fem.assembly import Operators
from pfemkit.fem.fields import equivalent_strain, strain_at_stress_nodes
from pfemkit.fem.frame import MeshingFrame, points_on_segments
from pfemkit.fem.mesh import AREA_TOLERANCE, Mesh, MeshError, corner_boundary_edges, quadratic_mesh, signed_areas
from pfemkit.fem.point_location import locate
from pfemkit.fem.triangle_switches import fixed_point


def element_dissipation(ops: Operators, sigma: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """∫ σ:ε̇(u̇) dA of every element (m,), from the stress-node stresses `sigma` (3m, ns), effective
    where strength acts on effective stress, and a displacement rate `rate` (2n,) of any scale.

    Exact for the T6/3 element: σ is linear and (B u̇) at a stress node is ∫ L_j ε̇ dA, so the sum
    over an element's three nodes of σ_j·(B u̇)_j is the integral. The sign of `rate` is chosen so
    that the total is not negative (a mechanism's dual may come either way round); what is left
    below zero is solver noise (or, given total stress, the pore water's work) and is clipped to zero.
    """
    ns = ops.n_components
    work = (ops.B @ rate).reshape(-1, 3 * ns)
    d = np.einsum("mi,mi->m", np.asarray(sigma, float).reshape(-1, 3 * ns), work)
    if d.sum() < 0:
        d = -d
    return np.maximum(d, 0.0)


def element_strain_rate(ops: Operators, rate: np.ndarray) -> np.ndarray:
    """∫ ε̇_eq dA of every element (m,): the equivalent strain rate √(2/3 ε̇:ε̇) of `rate` (2n,)
    at the stress nodes, integrated with the linear weights (A/3 a node)."""
    eq = equivalent_strain(strain_at_stress_nodes(ops, rate)).reshape(-1, 3)
    return eq.sum(axis=1) * ops.areas / 3.0


def dorfler_marking(indicator: np.ndarray, fraction: float) -> np.ndarray:
    """(m,) bool: the fewest elements, largest indicator first, whose indicators add up to at least
    `fraction` (0, 1] of the total (Dörfler 1996). Nothing is marked where the total is not positive."""
    eta = np.asarray(indicator, dtype=float)
    total = float(eta.sum())
    marked = np.zeros(eta.shape[0], dtype=bool)
    if not total > 0:
        return marked
    order = np.argsort(-eta, kind="stable")
    cumulative = np.cumsum(eta[order])
    # the rounding of the cumulative sum must not leave the last needed element out
    k = int(np.searchsorted(cumulative, fraction * total * (1 - 1e-12), side="left")) + 1
    marked[order[: min(k, eta.shape[0])]] = True
    return marked


def constraint_edges(mesh: Mesh, element_material: np.ndarray | None = None) -> np.ndarray:
    """(k, 2) corner pairs that a refinement must keep as edges: the mesh boundary and, with
    `element_material` (m,), every edge between elements of different materials (region edges)."""
    edges = [corner_boundary_edges(mesh.corner_triangles)]
    if element_material is not None:
        t = mesh.corner_triangles
        e = np.sort(np.vstack([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
        owner = np.tile(np.asarray(element_material), 3)
        order = np.lexsort((e[:, 1], e[:, 0]))
        e, owner = e[order], owner[order]
        # an interior edge appears twice, consecutively after the sort
        pair = np.flatnonzero(np.all(e[1:] == e[:-1], axis=1))
        edges.append(e[pair[owner[pair] != owner[pair + 1]]])
    return np.unique(np.vstack(edges), axis=0)


def refined_areas(areas: np.ndarray, marked: np.ndarray, ratio: float, min_area: float | None = None) -> np.ndarray:
    """Triangle's per-triangle area bounds (m,), m²: `ratio` × area for the marked elements (not
    below `min_area`), none (-1) for the others; a marked element already at `min_area` or
    below is left as it is."""
    bound = np.full(areas.shape[0], -1.0)
    target = np.asarray(areas, float)[marked] * ratio
    if min_area is not None:
        target = np.maximum(target, min_area)
    target[target >= np.asarray(areas, float)[marked]] = -1.0
    bound[marked] = target
    return bound


# Triangle's refinement honours a triangle's area bound when it splits that very triangle, but its
# edge flips hand bounds between neighbours, so a new triangle over a marked element can carry an
# unmarked neighbour's "none" (up to 4.7 times its bound with scattered marks): passes that bound
# exactly those triangles end it (3-4 passes in all on Case 1's cycles).
REFINE_PASSES = 8


def refine(
    mesh: Mesh,
    max_areas: np.ndarray,
    edges: np.ndarray,
    min_angle: float = 30.0,
    frame: MeshingFrame | None = None,
) -> Mesh:
    """The mesh refined by Triangle so that every new triangle whose centroid lies in triangle e has
    an area of at most `max_areas[e]` m² (≤ 0: no bound), keeping the corner edges `edges` (k, 2) as
    mesh edges (split where needed) and every vertex at its coordinates, with angles of at least
    `min_angle` (where the input's own angles allow it).

    Meshed in `frame` (default: the corners'), from the coordinates Triangle made the mesh in
    (`Mesh.canonical`, as `triangulate_polygon` and this function leave them), so a translated or
    scaled scene refines alike. Raises MeshError when the result does not cover the same area.
    """
    corners = mesh.nodes[: mesh.n_corners]
    frame = MeshingFrame.of(corners) if frame is None else frame
    target = np.asarray(max_areas, dtype=float)
    bounds = target
    current, segments = mesh, np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    for _ in range(REFINE_PASSES):
        current, segments = _triangle_refine(current, bounds, segments, min_angle, frame)
        owner, _, _ = locate(mesh, current.nodes[current.corner_triangles].mean(axis=1))
        wanted = target[owner]
        over = (wanted > 0) & (current.areas() > wanted * (1 + 1e-9))
        if not over.any():
            break
        bounds = np.where(over, wanted, -1.0)
    expected, got = mesh.area(), current.area()
    if not abs(got - expected) <= AREA_TOLERANCE * expected:
        raise MeshError(f"the refined mesh covers {got:.12g} m² of the mesh's {expected:.12g} m²")
    return current


def _area_ratio(mesh: Mesh, local: np.ndarray, frame: MeshingFrame) -> np.ndarray:
    """(m,) canonical area per user m² of each triangle: 1 / length², up to the snapping of the
    vertices (relative 1e-6 next to a vertex off the grid), which a bound in m² must carry so that
    Triangle's areas meet it in the user's coordinates."""
    canonical = signed_areas(local[mesh.corner_triangles])
    user = mesh.areas()
    return np.where(user > 0, canonical / np.where(user > 0, user, 1.0), frame.length**-2)


def _triangle_refine(
    mesh: Mesh, bounds: np.ndarray, segments: np.ndarray, min_angle: float, frame: MeshingFrame
) -> tuple[Mesh, np.ndarray]:
    """One pass of Triangle's refinement (`rpq<angle>a`, per-triangle bounds) in the canonical frame,
    and the segments as Triangle split them (corner pairs of the new mesh)."""
    import triangle

    corners = mesh.nodes[: mesh.n_corners]
    # where Triangle made the mesh when it did; otherwise shifted and scaled but not snapped, since
    # snapping would move the mesh's own small elements (toe wedges) by up to half a grid step
    made = mesh.canonical
    local = made if made is not None and made.shape == corners.shape else (corners - frame.origin) / frame.length
    data = {
        "vertices": local,
        "triangles": mesh.corner_triangles.astype(np.int32),
        "segments": segments.astype(np.int32),
        "segment_markers": np.arange(1, len(segments) + 1, dtype=np.int32),
        "triangle_max_area": np.where(bounds > 0, bounds * _area_ratio(mesh, local, frame), -1.0)[:, None],
    }
    switches = f"rpq{fixed_point(min_angle)}aQ"
    out = triangle.triangulate(data, switches)
    vertices = np.asarray(out["vertices"], dtype=float)
    n = mesh.n_corners
    if vertices.shape[0] < n or not np.array_equal(vertices[:n], local):
        raise MeshError(f"Triangle did not keep the {n} vertices of the mesh it refined (switches {switches!r})")
    xy = vertices * frame.length + frame.origin
    xy[:n] = corners  # the old vertices exactly where they were, not rounded through the frame
    k, a, b, t = points_on_segments(out, segments, local, n)
    xy[k] = corners[a] + t[:, None] * (corners[b] - corners[a])  # on the edges they split, not off by the snapping
    refined = replace(quadratic_mesh(xy, out["triangles"]), canonical=vertices)
    return refined, np.asarray(out["segments"], dtype=np.int64).reshape(-1, 2)
