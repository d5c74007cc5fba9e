"""Groundwater from a phreatic line (hydrostatic pore pressure, saturated density, free water) or
from a pore pressure ratio r_u.

The phreatic line y_w(x) is a polyline fixed in space (m, x strictly increasing, spanning the
domain's x-range). Below it the pore pressure is hydrostatic, p = ρw g (y_w(x) − y), above it
zero (no suction). Pressure is positive in compression, so with tension-positive stresses the
effective stress is σ' = σ + p·m, m = (1, 1, 0[, 1]) (`pfemkit.engine.effective_stress`).

Weight: an element's density is the mean of ρ (above the line) and ρ_sat (below it) over the
element, its submerged area fraction sampled at the centroids of `SUBDIVISION`² equal
sub-triangles. That is the element's weight to a fraction of a percent of the straddling
elements' weight without making the line a mesh edge (a dynamic run moves the mesh through a
line fixed in space, so the line could not stay an edge); `assembly.assemble` takes one
density per element. The same density gives the mass: the pore water moves with the soil.

Free water: where the line lies above the ground surface, the water standing on it pushes
on the submerged surface with p = ρw g (y_w(x) − y), normal to it (`free_water_load`).

Pore pressure ratio (Bishop & Morgenstern 1960): p = r_u σ_v, σ_v = ∫ ρ g dy the weight of the
column of soil above the point (`overburden`), the element densities as they are; no free water
and no saturated density (r_u is defined on the bulk unit weight of the column).
"""

from __future__ import annotations

import numpy as np

from pfemkit.fem.loads import boundary_edges, edge_forces, surface_edge_mask
from pfemkit.fem.mesh import Mesh

SUBDIVISION = 10  # sub-triangles per element edge for the submerged fraction (100 samples)


def check_phreatic(phreatic: np.ndarray, x_range: tuple[float, float] | None = None) -> None:
    """ValueError with a sentence unless the line has x strictly increasing (and spans x_range, if given)."""
    p = np.asarray(phreatic, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 2:
        raise ValueError("must be a list of at least two [x, y] points")
    if not np.all(np.isfinite(p)):
        raise ValueError("has a non-finite coordinate")
    dx = np.diff(p[:, 0])
    if np.any(dx <= 0):
        i = int(np.flatnonzero(dx <= 0)[0])
        raise ValueError(f"x must increase strictly (point {i + 1} at x = {p[i + 1, 0]:g} follows x = {p[i, 0]:g})")
    if x_range is None:
        return
    lo, hi = x_range
    tol = 1e-9 * max(hi - lo, 1.0)
    if p[0, 0] > lo + tol or p[-1, 0] < hi - tol:
        raise ValueError(f"spans x = {p[0, 0]:g} to {p[-1, 0]:g} but the domain spans x = {lo:g} to {hi:g}")


def water_level(phreatic: np.ndarray, x: np.ndarray) -> np.ndarray:
    """y_w(x) (m), linear between the points of the phreatic line."""
    p = np.asarray(phreatic, dtype=float)
    return np.interp(x, p[:, 0], p[:, 1])


def pore_pressure(points: np.ndarray, phreatic: np.ndarray, rho_w: float, g: float) -> np.ndarray:
    """p (Pa) at points (..., 2): ρw g (y_w(x) − y) below the line, 0 above."""
    pts = np.asarray(points, dtype=float)
    head = water_level(phreatic, pts[..., 0]) - pts[..., 1]
    return rho_w * g * np.maximum(head, 0.0)


def overburden(mesh: Mesh, rho: float | np.ndarray, g: float) -> np.ndarray:
    """σ_v (Pa) at every corner node (n_corners,): ∫ ρ g dy along the vertical from the node up through
    the body, element by element (`rho`: kg/m³, one or one per element), exact for straight-sided
    elements. The vertical through a node runs along element edges, so it is taken just to the right
    of the node (elements with x_min ≤ x < x_max) and just to its left (x_min < x ≤ x_max), and the
    larger column kept: the two are equal inside the body, and on a wall or a vertical face only the
    side with soil has one."""
    corners = mesh.nodes[mesh.corner_triangles]  # (m, 3, 2)
    density = np.broadcast_to(np.asarray(rho, dtype=float), (mesh.n_triangles,))
    points = mesh.nodes[: mesh.n_corners]
    order = np.argsort(points[:, 0], kind="stable")
    xs = points[order, 0]
    x_lo, x_hi = corners[..., 0].min(axis=1), corners[..., 0].max(axis=1)
    columns = []
    for side in ("right", "left"):
        first = np.searchsorted(xs, x_lo, side="left" if side == "right" else "right")
        last = np.searchsorted(xs, x_hi, side="left" if side == "right" else "right")
        counts = np.maximum(last - first, 0)
        tri = np.repeat(np.arange(mesh.n_triangles), counts)
        offset = np.arange(tri.size) - np.repeat(np.cumsum(counts) - counts, counts)
        node = order[np.repeat(first, counts) + offset]
        below = points[node, 1] < corners[tri, :, 1].max(axis=1)  # a triangle loads only the nodes below it
        tri, node = tri[below], node[below]
        columns.append(_column_weight(corners[tri], points[node], density[tri] * g, node, mesh.n_corners))
    return np.maximum(columns[0], columns[1])


def _column_weight(tri: np.ndarray, points: np.ndarray, weight: np.ndarray, node: np.ndarray, n: int) -> np.ndarray:
    """Σ over (triangle, point) pairs of ρg times the length of the vertical through the point inside
    the triangle and above the point, summed per point (n,)."""
    a, b = tri, np.roll(tri, -1, axis=1)  # the three edges (pairs, 3, 2)
    dx = b[..., 0] - a[..., 0]
    x = points[:, None, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (x - a[..., 0]) / dx
    crosses = (dx != 0) & (t >= 0) & (t <= 1)
    y = a[..., 1] + np.where(crosses, t, 0.0) * (b[..., 1] - a[..., 1])
    top = np.where(crosses, y, -np.inf).max(axis=1)
    bottom = np.where(crosses, y, np.inf).min(axis=1)
    length = np.where(crosses.any(axis=1), np.clip(top - np.maximum(bottom, points[:, 1]), 0.0, None), 0.0)
    return np.bincount(node, weights=weight * length, minlength=n)


def ratio_pore_pressure(mesh: Mesh, ru: float, rho: float | np.ndarray, g: float) -> np.ndarray:
    """p = r_u σ_v (Pa) at every corner node (n_corners,)."""
    return ru * overburden(mesh, rho, g)


def _subtriangle_centroids(n: int) -> np.ndarray:
    """Barycentric centroids (n², 3) of the n² equal sub-triangles of a regular subdivision."""
    a, b = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    up = a + b <= n - 1
    down = a + b <= n - 2
    l1 = np.concatenate([(a[up] + 1 / 3), (a[down] + 2 / 3)]) / n
    l2 = np.concatenate([(b[up] + 1 / 3), (b[down] + 2 / 3)]) / n
    return np.column_stack([1 - l1 - l2, l1, l2])


_SAMPLES = _subtriangle_centroids(SUBDIVISION)


def submerged_fraction(mesh: Mesh, phreatic: np.ndarray) -> np.ndarray:
    """Fraction (m,) of each element's area below the phreatic line (sampled, see the module)."""
    corners = mesh.nodes[mesh.corner_triangles]  # (m, 3, 2)
    pts = np.einsum("qk,mkd->mqd", _SAMPLES, corners)
    below = pts[..., 1] < water_level(phreatic, pts[..., 0])
    return below.mean(axis=1)


def element_density(
    mesh: Mesh, rho: float | np.ndarray, rho_sat: float | np.ndarray | None, phreatic: np.ndarray | None
) -> np.ndarray:
    """Density per element (m,), kg/m³: ρ, or the area mean of ρ and ρ_sat about the phreatic line
    (`rho`, `rho_sat`: scalars, or one per element for several materials; `rho_sat` None: ρ)."""
    out = np.broadcast_to(np.asarray(rho, dtype=float), (mesh.n_triangles,)).copy()
    if phreatic is None or rho_sat is None:
        return out
    sat = np.broadcast_to(np.asarray(rho_sat, dtype=float), (mesh.n_triangles,))
    if np.array_equal(sat, out):
        return out
    return out + (sat - out) * submerged_fraction(mesh, phreatic)


def free_water_load(mesh: Mesh, phreatic: np.ndarray, rho_w: float, g: float, bounds: np.ndarray) -> np.ndarray:
    """Consistent nodal forces (2n,) of the water standing above the ground surface: pressure
    ρw g (y_w(x) − y)⁺ normal to every boundary edge that is not on a side wall or the base
    (`bounds` = x_min, x_max, y_min of those). Three Gauss points on each of 16 parts of an
    edge: exact where the line is straight over the edge, and the kink where the surface leaves
    the water costs an error of order (edge length / 16)² of that edge's force."""
    edges = boundary_edges(mesh)
    edges = edges[surface_edge_mask(mesh, edges, bounds)]

    def traction(points, normal):
        p = pore_pressure(points, phreatic, rho_w, g)
        return -p[..., None] * normal[:, None, :]

    return edge_forces(mesh, edges, traction, n_gauss=3, n_sub=16)
