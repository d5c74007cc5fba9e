"""External loads besides gravity: surface loads on P2 boundary edges and the pseudo-static body force.

Surface loads (`[[loads]]`): a normal pressure q (Pa, positive pushing into the ground) or a
traction (tx, ty) (Pa, global axes) on the stretch of the boundary between two points on it,
the shorter of the two ways round. The two points become vertices of the domain polygon
(`polygon_with_points`), so the mesh has nodes there and the stretch is a union of whole
element edges: the consistent nodal forces ∫ N_a t ds (P2 shape functions along the edge,
Gauss–Legendre, exact for a polynomial traction of degree ≤ 2·n_gauss − 3) integrate to the
load's resultant and moment exactly.

In a dynamic run a load stays with the surface particles it was put on: a particle is loaded
when its position at t = 0 (its current position less its displacement, which the run state
carries exactly for the particles) lies on the stretch, and the load acts on the current
boundary edges between two loaded particles, normal to the current edge for q (a follower
pressure) and per current length for a traction.

Seismic (`[seismic]`): body force kh·ρ·g along +x and kv·ρ·g downward with the element's own
density, taken from the assembled gravity load (f_x = −kh f_y, f_y += kv f_y), so the resultant
of gravity and the seismic force leans from the vertical by atan(kh / (1 + kv)).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from pfemkit.fem.mesh import Mesh

Point = Sequence[float] | np.ndarray  # (x, y) m

# ----------------------------------------------------------------------------- boundary edges


def boundary_edges(mesh: Mesh) -> np.ndarray:
    """Boundary edges (k, 3) as (start corner, end corner, mid-side node), with the domain on the
    left (counter-clockwise), so the outward normal of the edge a → b is (dy, −dx)/|ab|."""
    t = mesh.triangles
    mids = t[:, 3:].ravel()
    count = np.bincount(mids, minlength=mesh.n_nodes)
    # local edge k runs from corner EDGES[k][0] to EDGES[k][1]; triangles are counter-clockwise
    starts = t[:, [0, 1, 2]].ravel()
    ends = t[:, [1, 2, 0]].ravel()
    once = count[mids] == 1
    return np.column_stack([starts[once], ends[once], mids[once]])


def surface_edge_mask(mesh: Mesh, edges: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Edges (k,) that are not on a side wall (x_min, x_max) or the base (y_min): the ground surface."""
    xmin, xmax, ymin = (float(b) for b in bounds)
    tol = 1e-7 * max(xmax - xmin, 1.0)
    a, b = mesh.nodes[edges[:, 0]], mesh.nodes[edges[:, 1]]
    on_left = (np.abs(a[:, 0] - xmin) <= tol) & (np.abs(b[:, 0] - xmin) <= tol)
    on_right = (np.abs(a[:, 0] - xmax) <= tol) & (np.abs(b[:, 0] - xmax) <= tol)
    on_base = (np.abs(a[:, 1] - ymin) <= tol) & (np.abs(b[:, 1] - ymin) <= tol)
    return ~(on_left | on_right | on_base)


def surface_facing(mesh: Mesh, bounds: np.ndarray) -> float:
    """Which way the ground surface looks, in [−1, 1]: Σ n_x·L / Σ |n_x|·L over its edges (n the outward
    normal, L the length): +1 where every inclined edge looks towards +x (a slope whose toe lies at
    larger x), −1 towards −x, near 0 for a surface that faces both ways as much (a valley) or none."""
    edges = boundary_edges(mesh)
    edges = edges[surface_edge_mask(mesh, edges, bounds)]
    a, b = mesh.nodes[edges[:, 0]], mesh.nodes[edges[:, 1]]
    nx_length = b[:, 1] - a[:, 1]  # n_x · L of the edge a → b (domain on its left)
    total = float(np.sum(np.abs(nx_length)))
    return float(np.sum(nx_length) / total) if total > 0 else 0.0


def seismic_direction(kh: float, facing: float) -> str | None:
    """Where a horizontal pseudo-static force kh·ρ·g along +x pushes a surface of `facing`
    (`surface_facing`): "out of the slope", "into the slope" or "across a surface facing both ways"."""
    if kh == 0.0:
        return None
    if abs(facing) < 0.5:
        return "across a surface facing both ways"
    return "out of the slope" if kh * facing > 0 else "into the slope"


def edge_forces(
    mesh: Mesh,
    edges: np.ndarray,
    traction: Callable[[np.ndarray, np.ndarray], np.ndarray],
    n_gauss: int = 3,
    n_sub: int = 1,
) -> np.ndarray:
    """Consistent nodal forces (2n,) N of a traction on straight P2 edges (k, 3).

    `traction(points (k, q, 2), outward_normal (k, 2)) -> (k, q, 2)` in Pa at the Gauss points:
    `n_gauss` Gauss–Legendre points on each of `n_sub` equal parts of every edge (parts for a
    traction with a kink inside an edge, where one polynomial rule converges slowly).
    """
    f = np.zeros(2 * mesh.n_nodes)
    if edges.shape[0] == 0:
        return f
    xg, wg = np.polynomial.legendre.leggauss(n_gauss)
    xi = ((np.arange(n_sub)[:, None] + 0.5 * (xg[None, :] + 1.0)) / n_sub).ravel()
    w = np.tile(0.5 * wg / n_sub, n_sub)
    N = np.column_stack([(1 - xi) * (1 - 2 * xi), xi * (2 * xi - 1), 4 * xi * (1 - xi)])  # (q, 3): a, b, mid
    a, b = mesh.nodes[edges[:, 0]], mesh.nodes[edges[:, 1]]
    d = b - a
    length = np.linalg.norm(d, axis=1)
    normal = np.column_stack([d[:, 1], -d[:, 0]]) / length[:, None]
    points = a[:, None, :] + xi[None, :, None] * d[:, None, :]
    t = np.asarray(traction(points, normal), dtype=float)
    fe = np.einsum("q,qa,kqd->kad", w, N, t) * length[:, None, None]  # (k, 3, 2)
    dofs = 2 * edges[:, :, None] + np.arange(2)[None, None, :]
    np.add.at(f, dofs.ravel(), fe.ravel())
    return f


# ----------------------------------------------------------------------------- stretches


def _polygon_segments(polygon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(polygon, dtype=float)
    return p, np.roll(p, -1, axis=0)


def distance_to_polyline(points: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Distance (n,) of points (n, 2) to the nearest of the segments starts[i] → ends[i]."""
    d = ends - starts  # (s, 2)
    rel = points[:, None, :] - starts[None, :, :]  # (n, s, 2)
    len2 = np.maximum(np.einsum("sd,sd->s", d, d), 1e-300)
    tpar = np.clip(np.einsum("nsd,sd->ns", rel, d) / len2, 0.0, 1.0)
    gap = rel - tpar[..., None] * d[None]
    return np.sqrt(np.min(np.einsum("nsd,nsd->ns", gap, gap), axis=1))


def boundary_tolerance(polygon: np.ndarray) -> float:
    """How far (m) a point may lie from the boundary and count as on it: 1e-6 of the domain's extent."""
    p = np.asarray(polygon, dtype=float)
    return 1e-6 * max(float(np.ptp(p[:, 0])), float(np.ptp(p[:, 1])), 1.0)


def _arc_position(polygon: np.ndarray, point: np.ndarray) -> float:
    """Arc length (m) from vertex 0 counter-clockwise to the point's projection on the boundary."""
    a, b = _polygon_segments(polygon)
    d = b - a
    len_ = np.linalg.norm(d, axis=1)
    tpar = np.clip(np.einsum("sd,sd->s", point - a, d) / np.maximum(len_**2, 1e-300), 0.0, 1.0)
    gap = np.linalg.norm(point - (a + tpar[:, None] * d), axis=1)
    i = int(np.argmin(gap))
    return float(np.concatenate([[0.0], np.cumsum(len_)])[i] + tpar[i] * len_[i])


def check_on_boundary(polygon: np.ndarray, point: Point) -> None:
    """ValueError with a sentence unless the point lies on the polygon's boundary."""
    a, b = _polygon_segments(polygon)
    gap = float(distance_to_polyline(np.asarray(point, dtype=float)[None], a, b)[0])
    if gap > boundary_tolerance(polygon):
        raise ValueError(
            f"point ({point[0]:g}, {point[1]:g}) is {gap:.3g} m from the domain boundary (it must lie on it)"
        )


def stretch(polygon: np.ndarray, start: Point, end: Point) -> np.ndarray:
    """The boundary between two points on it as a polyline (k, 2): the shorter way round."""
    p = np.asarray(polygon, dtype=float)
    perimeter = float(np.sum(np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)))
    s0, s1 = _arc_position(p, np.asarray(start, float)), _arc_position(p, np.asarray(end, float))
    if (s1 - s0) % perimeter > perimeter / 2:
        s0, s1 = s1, s0
        start, end = end, start
    lengths = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    arc = np.concatenate([[0.0], np.cumsum(lengths)])[:-1]  # arc position of each vertex
    ahead = (arc - s0) % perimeter
    span = (s1 - s0) % perimeter
    inside = (ahead > 0) & (ahead < span)
    order = np.argsort(ahead[inside])
    return np.vstack([np.asarray(start, float), p[inside][order], np.asarray(end, float)])


def polygon_with_points(polygon: np.ndarray, points: list) -> np.ndarray:
    """The polygon with each point on its boundary inserted as a vertex (unless one is there already)."""
    p = np.asarray(polygon, dtype=float)
    tol = boundary_tolerance(p)
    for point in points:
        q = np.asarray(point, dtype=float)
        if np.min(np.linalg.norm(p - q, axis=1)) <= tol:
            continue
        a, b = _polygon_segments(p)
        gaps = np.array([distance_to_polyline(q[None], a[i : i + 1], b[i : i + 1])[0] for i in range(len(p))])
        i = int(np.argmin(gaps))
        p = np.insert(p, i + 1, q, axis=0)
    return p


# ----------------------------------------------------------------------------- loads


def loaded_edges(
    mesh: Mesh, edges: np.ndarray, initial_corners: np.ndarray, polyline: np.ndarray, tol: float
) -> np.ndarray:
    """Mask (k,) of boundary edges whose two corners started on the stretch `polyline`, and whose
    midpoint did too (an edge that closes a gap across the stretch's corner is not on it)."""
    a, b = polyline[:-1], polyline[1:]
    X0, X1 = initial_corners[edges[:, 0]], initial_corners[edges[:, 1]]
    near = lambda X: distance_to_polyline(X, a, b) <= tol  # noqa: E731
    return near(X0) & near(X1) & near(0.5 * (X0 + X1))


def surface_load(mesh: Mesh, load, polygon: np.ndarray, initial_corners: np.ndarray | None = None) -> np.ndarray:
    """Consistent nodal forces (2n,) of one `[[loads]]` entry (`scene.LoadSection`) on the mesh.
    `initial_corners` (n_corners, 2): where the particles were at t = 0 (default: where they are)."""
    X = mesh.nodes[: mesh.n_corners] if initial_corners is None else initial_corners
    line = stretch(polygon, load.from_, load.to)
    edges = boundary_edges(mesh)
    edges = edges[loaded_edges(mesh, edges, X, line, 10 * boundary_tolerance(polygon))]
    if load.q is not None:
        q = float(load.q)

        def traction(points, normal):
            return np.broadcast_to(-q * normal[:, None, :], points.shape)
    else:
        t = np.asarray(load.traction, dtype=float)

        def traction(points, normal):
            return np.broadcast_to(t, points.shape)

    return edge_forces(mesh, edges, traction)


def seismic_load(gravity_load: np.ndarray, kh: float, kv: float) -> np.ndarray:
    """Pseudo-static body force (2n,) from the assembled gravity load ∫ ρ Nᵀ(0, −g): kh·ρ·g along +x,
    kv·ρ·g downward."""
    f = np.zeros_like(gravity_load)
    f[0::2] = -kh * gravity_load[1::2]
    f[1::2] = kv * gravity_load[1::2]
    return f
