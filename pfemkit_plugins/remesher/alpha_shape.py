"""Alpha-shape remesher: find the deformed domain from its particles and mesh it again.

PFEM step 2-3 (seed Fig. 1, formulation notes §5):

1. Delaunay triangulation of the particles (the old corner nodes, moved); particles within
   1e-6 h of another are merged into it first (reported detached).
2. Alpha shape: delete every Delaunay triangle whose circumradius exceeds α·h, with h the
   characteristic spacing of the old mesh as given: its area-weighted mean edge length
   (`mean`), or per triangle the mean edge length at its three vertices (`local`). What is
   left is the domain; its boundary is the set of edges of exactly one kept triangle.
3. No mass lost (`body_edge`): a deleted triangle whose centroid lies inside the old
   deformed mesh and whose edges are all shorter than `body_edge`·h is put back. It is an
   element the step flattened or sheared (large circumradius, no long edge), not a gap:
   deleting it would lose body mass (docs/pfem.md, "No mass lost").
4. No new mass (unless `merge`): a kept triangle whose three vertices are all on the old
   boundary is also deleted when its centroid lies outside the old deformed mesh. The plain
   alpha shape fills re-entrant corners sharper than ~100° with one triangle (a right-angle
   notch has circumradius 0.71 h, no larger than a good interior triangle) and would close
   free-surface gaps: mass that was never there.
5. Fixed particles stay: a particle fixed by the boundary conditions (base, sides) that the
   alpha shape left without a triangle gets back its smallest incident Delaunay triangle.
6. Coarsening (`coarsen`, with `refine`): interior, free particles are dropped when they
   lie within `coarsen_distance`·s of another particle (s = sqrt(4 element_size / √3), the
   edge of an equilateral triangle of the element size) or inside the diametral circle of a
   boundary segment at an angle below `min_angle` (a sliver Triangle could not repair).
   Boundary and fixed particles are never dropped. Without it the points Triangle adds for
   quality accumulate from remesh to remesh (docs/pfem.md, "Coarsening").
7. Remesh (`refine`): Triangle meshes the kept domain at the scene's element size, with
   the remaining particles of kept triangles as vertices and the boundary edges as
   segments, and no Steiner point on any segment (`YY`: a single `Y` lets Triangle split
   the segments around voids, which it takes for interior ones, and can crash on clustered
   particles), so the boundary and the area of the alpha shape are kept exactly. Segments
   longer than `split_length`·s are split into equal pieces first (points on the segment:
   same domain), since Triangle may not do it and a stretched boundary (a crest in
   tension) would otherwise keep long, flat elements.
   Without `refine` the kept Delaunay triangles are the mesh (no coarsening, no splitting).

Particles are the nodes and carry their state, so the new mesh's first `len(particles)`
corner nodes are the particles in their given order, dropped and detached ones included
(unused by any triangle: `compact` removes them); the points added on segments and inside
the domain come after them (new particles: map their state), then the mid-side nodes.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Literal

import numpy as np
from pydantic import Field
from scipy.spatial import Delaunay

from pfemkit.errors import NumericalFailure
from pfemkit.fem.element import EDGES
from pfemkit.fem.grading import Grading, free_surface
from pfemkit.fem.mesh import Mesh, corner_boundary_edges, quadratic_mesh
from pfemkit.fem.point_location import locate_in
from pfemkit.plugin.contracts import PluginSettings, Remesher, RemeshResult
from pfemkit.plugin.hookspecs import hookimpl

# Particles closer than this fraction of h are one point: all but one are dropped (detached).
MERGE_DISTANCE = 1e-6


def _area(corners: np.ndarray) -> np.ndarray:
    """Unsigned areas of triangles (m, 3, 2)."""
    d1, d2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    return 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])


def circumradius(corners: np.ndarray) -> np.ndarray:
    """R = abc / 4A of triangles (m, 3, 2); inf for degenerate (flat) ones."""
    a = np.linalg.norm(corners[:, 1] - corners[:, 2], axis=1)
    b = np.linalg.norm(corners[:, 2] - corners[:, 0], axis=1)
    c = np.linalg.norm(corners[:, 0] - corners[:, 1], axis=1)
    area = _area(corners)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = a * b * c / (4.0 * area)
    return np.where(np.isfinite(r), r, np.inf)


def unique_edges(triangles: np.ndarray):
    """Sorted unique corner edges (e, 2) of triangles (m, >=3) and how many triangles share each."""
    edges = np.sort(triangles[:, :3][:, EDGES].reshape(-1, 2), axis=1).astype(np.int64)
    if edges.size == 0:
        return edges, np.zeros(0, dtype=np.int64)
    # one integer per edge: a 1-D unique, same order as np.unique(axis=0) and many times faster
    base = int(edges.max()) + 1
    keys, counts = np.unique(edges[:, 0] * base + edges[:, 1], return_counts=True)
    return np.column_stack([keys // base, keys % base]), counts


def nodal_spacing(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Mean length of the edges at each point (n,); NaN at points in no triangle."""
    edges, _ = unique_edges(triangles)
    length = np.linalg.norm(points[edges[:, 0]] - points[edges[:, 1]], axis=1)
    n = points.shape[0]
    total = np.bincount(edges.ravel(), weights=np.repeat(length, 2), minlength=n)
    count = np.bincount(edges.ravel(), minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        return total / count


def mean_spacing(points: np.ndarray, triangles: np.ndarray) -> float:
    """Mean edge length weighted by element area (m); NaN without triangles.

    Weighting by area keeps a locally refined spot (many tiny triangles, e.g. where the
    body is compressed) from shrinking h for the whole domain; with a plain mean, h falls
    with every refinement and the alpha test then eats the normal-sized elements.
    """
    c = points[triangles[:, :3]]
    if len(c) == 0:
        return float("nan")
    mean_edge = (
        np.linalg.norm(c[:, 1] - c[:, 0], axis=1)
        + np.linalg.norm(c[:, 2] - c[:, 1], axis=1)
        + np.linalg.norm(c[:, 0] - c[:, 2], axis=1)
    ) / 3.0
    area = _area(c)
    total = area.sum()
    return float((area * mean_edge).sum() / total) if total > 0 else float(mean_edge.mean())


def coarsened(x: np.ndarray, candidates: np.ndarray, movable: np.ndarray, distance: float | np.ndarray) -> np.ndarray:
    """Particles to drop (sorted indices) so that no `movable` one of `candidates` is within
    `distance` of another remaining candidate (a graded mesh: `distance` (n,) per particle, a pair
    being close within the smaller of its two).

    Rounds over all close pairs at once: a movable particle goes when it has the highest
    index among the movable particles it is close to (so of two close movable particles one
    stays, and Steiner points of earlier remeshes, numbered after the original particles, go
    first); a movable particle close only to fixed ones (boundary, base) goes as well. Pairs
    of a dropped particle disappear and the next round sees the rest. Deterministic.
    """
    from scipy.spatial import cKDTree

    candidates = np.asarray(candidates, dtype=np.int64)
    reach = np.broadcast_to(np.asarray(distance, dtype=float), (x.shape[0],))
    largest = float(reach[candidates].max()) if candidates.size else 0.0
    if not largest > 0 or candidates.size < 2:
        return np.zeros(0, dtype=np.int64)
    pairs = cKDTree(x[candidates]).query_pairs(largest, output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros(0, dtype=np.int64)
    i, j = candidates[pairs.min(axis=1)], candidates[pairs.max(axis=1)]  # i < j
    if np.ndim(distance):  # graded: close within the smaller reach of the two
        close = np.linalg.norm(x[i] - x[j], axis=1) <= np.minimum(reach[i], reach[j])
        i, j = i[close], j[close]
    gone = np.zeros(x.shape[0], dtype=bool)
    while True:
        live = ~gone[i] & ~gone[j] & (movable[i] | movable[j])
        i, j = i[live], j[live]
        if i.size == 0:
            return np.flatnonzero(gone)
        beaten = np.zeros(x.shape[0], dtype=bool)
        beaten[i[movable[i] & movable[j]]] = True  # a movable partner with a higher index
        drop = np.zeros(x.shape[0], dtype=bool)
        drop[i[movable[i]]] = True
        drop[j[movable[j]]] = True
        gone |= drop & ~beaten


def encroaching(x: np.ndarray, segments: np.ndarray, movable: np.ndarray, min_angle: float) -> np.ndarray:
    """`movable` particles (sorted indices) inside the diametral circle of a boundary segment
    that make a triangle with an angle below `min_angle` (degrees) with it.

    Triangle may not split a boundary segment (`YY`), so it cannot repair such a triangle:
    the particle would stay as a sliver's apex and a sliver fails the alpha test at the next
    remesh (body mass lost). Dropping the particle lets Triangle place a point of its own there.
    """
    from scipy.spatial import cKDTree

    pts = np.flatnonzero(movable)
    if pts.size == 0 or len(segments) == 0:
        return np.zeros(0, dtype=np.int64)
    a, b = x[segments[:, 0]], x[segments[:, 1]]
    length = np.linalg.norm(b - a, axis=1)
    pairs = cKDTree(0.5 * (a + b)).sparse_distance_matrix(
        cKDTree(x[pts]), 0.5 * float(length.max()), output_type="ndarray"
    )
    seg, p = pairs["i"], pts[pairs["j"]]
    inside = pairs["v"] < 0.5 * length[seg]
    seg, p = seg[inside], p[inside]
    d = b[seg] - a[seg]
    w = x[p] - a[seg]
    t = np.einsum("ij,ij->i", w, d) / length[seg] ** 2  # in (0, 1) inside the circle
    height = np.abs(d[:, 0] * w[:, 1] - d[:, 1] * w[:, 0]) / length[seg]
    base = np.minimum(t, 1.0 - t) * length[seg]
    small = height < np.tan(np.radians(min_angle)) * base
    return np.unique(p[small])


def element_spacing(element_size: float) -> float:
    """Edge (m) of the equilateral triangle of area `element_size` (m²): sqrt(4 A / sqrt(3))."""
    return float(np.sqrt(4.0 * element_size / np.sqrt(3.0))) if element_size > 0 else 0.0


def element_spacings(element_sizes: np.ndarray) -> np.ndarray:
    """`element_spacing` of each area (m²)."""
    a = np.asarray(element_sizes, dtype=float)
    return np.sqrt(4.0 * np.maximum(a, 0.0) / np.sqrt(3.0))


def split_segments(v: np.ndarray, segments: np.ndarray, max_length: float | np.ndarray):
    """Split segments longer than `max_length` (one for all, or (s,) per segment) into equal pieces
    no longer than 2/3 of it.

    Returns the new points (k, 2), numbered after the `v` ones, and the segments with the
    long ones replaced by their pieces. With `YY` Triangle cannot split a segment itself:
    a boundary that stretches (the crest of a slide) keeps its few particles, its elements
    grow long and flat, and they fail the alpha test (mass lost) or stay as slivers. A point
    on a straight segment changes neither the domain nor its area.
    """
    a, b = v[segments[:, 0]], v[segments[:, 1]]
    length = np.linalg.norm(b - a, axis=1)
    limit = np.broadcast_to(np.asarray(max_length, dtype=float), length.shape)
    long_ = (limit > 0) & (length > limit)
    if not long_.any():
        return np.zeros((0, 2)), segments
    pieces = np.ceil(length[long_] / (limit[long_] * 2.0 / 3.0)).astype(np.int64)  # >= 2
    m = pieces - 1  # new points per split segment
    seg = np.repeat(np.arange(m.size), m)
    start = np.cumsum(m) - m
    j = np.arange(int(m.sum())) - np.repeat(start, m) + 1  # 1..m within its segment
    a, b = a[long_], b[long_]
    points = a[seg] + (b - a)[seg] * (j / pieces[seg])[:, None]
    ids = v.shape[0] + np.arange(points.shape[0])
    ends = segments[long_]
    prev = np.where(j == 1, ends[seg, 0], ids - 1)
    chain = np.vstack([np.column_stack([prev, ids]), np.column_stack([ids[start + m - 1], ends[:, 1]])])
    return points, np.vstack([segments[~long_], chain])


class AlphaShapeSettings(PluginSettings):
    alpha: float = Field(
        1.3, ge=1.0, le=3.0, description="circumradius threshold as a multiple of the characteristic spacing h, 1"
    )
    spacing: Literal["mean", "local"] = Field(
        "mean",
        description="h: 'mean' (edge length of the old mesh, mean weighted by element area) or 'local' "
        "(per triangle, the mean edge length at its three vertices), m",
    )
    refine: bool = Field(
        True,
        description="remesh the detected domain with Triangle at the scene's element size; false keeps the "
        "alpha-shape Delaunay triangles of the particles as the mesh",
    )
    min_angle: float = Field(25.0, ge=0.0, le=34.0, description="minimum angle of the refined mesh, degrees")
    merge: bool = Field(
        False,
        description="keep alpha-shape triangles outside the previous deformed domain (free surfaces in contact "
        "merge, but re-entrant corners sharper than ~100 degrees fill up)",
    )
    body_edge: float = Field(
        3.0,
        ge=0.0,
        le=10.0,
        description="a Delaunay triangle that fails the alpha test but has its centroid in the previous deformed "
        "domain is kept (a body element distorted by the step, e.g. flattened by shear: deleting it loses mass) "
        "unless an edge is longer than this multiple of h (a separation); 0: no such guard, 1",
    )
    coarsen: bool = Field(
        True,
        description="drop interior particles closer than coarsen_distance to another particle before meshing "
        "(with refine only), so the points Triangle adds for quality do not accumulate over remeshes",
    )
    split_length: float = Field(
        1.6,
        ge=1.5,
        le=100.0,
        description="boundary segments longer than this multiple of the element spacing sqrt(4 element_size / "
        "sqrt(3)) get equally spaced new points (with refine only; Triangle itself may not split them), 1",
    )
    coarsen_distance: float = Field(
        0.6,
        gt=0.0,
        le=1.0,
        description="coarsening distance as a fraction of the element spacing sqrt(4 element_size / sqrt(3)) "
        "(the edge of an equilateral triangle of the scene's element size), 1",
    )


class AlphaShapeRemesher(Remesher):
    name = "alpha-shape"
    Settings = AlphaShapeSettings

    def remesh(self, particles: np.ndarray, mesh: Mesh, element_size: float | Grading, fixed: np.ndarray | None = None):
        """New mesh of the domain the particles (n, 2) occupy; `mesh` is the old mesh.

        `particles` must be the old corner nodes in their current positions (n ==
        mesh.n_corners). `element_size` is the maximum triangle area (m²) for `refine`, or a
        `Grading`: the bound at each point's depth below the free surface of the new domain (its
        boundary segments not between two particles of `fixed` dofs), for the coarsening distances,
        the segment splits and Triangle's area bounds; the alpha test then takes the `local` spacing
        (the area-weighted mean would delete the coarse elements at depth).
        `fixed` (2 n_old_nodes,) bool marks the fixed dofs of the old mesh; particles with a
        fixed dof are never detached nor coarsened. None: no such guard.

        Returns RemeshResult(mesh, detached, info). `detached` are the indices of the
        particles no triangle of the new mesh uses (moved away from the body, or within
        1e-6 h of another particle, which stays). They are
        still corner nodes of the new mesh, in their place, but belong to no element: the
        caller drops them from the domain (e.g. with `compact`) and reports their count;
        they are no longer part of the deforming body. `info["dropped"]` are the
        particles removed by coarsening: unused as well (so `compact` drops them too), but
        not detached; their state lives on in the fields mapped from the old mesh.
        `info["kept"]` are the particles the new mesh uses, in order: after `compact`,
        new corner k < len(kept) is particle kept[k].
        """
        start = time.perf_counter()
        s = self.settings
        x = np.asarray(particles, dtype=float)
        n = x.shape[0]
        if x.ndim != 2 or x.shape[1] != 2:
            raise ValueError(f"particles must be (n, 2), got {x.shape}")
        if n != mesh.n_corners:
            raise ValueError(f"expected the {mesh.n_corners} corner nodes of the old mesh as particles, got {n}")
        if not np.all(np.isfinite(x)):
            raise NumericalFailure("remesh: a particle position is not finite")
        old_tri = mesh.corner_triangles

        # h from the old mesh as given (before this step's motion when the caller passes it so):
        # stretching during the step must not raise the threshold it is measured against
        h_mean = mean_spacing(mesh.nodes, old_tri)
        if not np.isfinite(h_mean):
            raise ValueError("the old mesh has no triangles: no spacing h for the alpha test")
        h_node = nodal_spacing(mesh.nodes[:n], old_tri)

        pinned = np.zeros(n, dtype=bool)
        if fixed is not None:
            fixed = np.asarray(fixed, dtype=bool).ravel()
            if fixed.size not in (2 * mesh.n_nodes, 2 * n):
                raise ValueError(f"fixed must mark the {2 * mesh.n_nodes} dofs of the old mesh, got {fixed.size}")
            pinned = fixed[0 : 2 * n : 2] | fixed[1 : 2 * n : 2]

        alive = self._merge_coincident(x, pinned, MERGE_DISTANCE * h_mean)
        n_merged = int(n - alive.size)
        try:
            simplices = alive[Delaunay(x[alive]).simplices]
        except Exception as exc:  # qhull: too few or all collinear particles
            raise NumericalFailure(f"remesh: Delaunay triangulation of {alive.size} particles failed: {exc}") from exc
        corners = x[simplices]
        radius = circumradius(corners)

        grading = element_size if isinstance(element_size, Grading) else None
        if s.spacing == "local" or grading is not None:
            hv = h_node[simplices]
            known = np.isfinite(hv)
            count = known.sum(axis=1)
            h = np.where(count > 0, np.where(known, hv, 0.0).sum(axis=1) / np.maximum(count, 1), h_mean)
        else:
            h = h_mean
        keep = radius <= s.alpha * h
        n_alpha_removed = int((~keep).sum())

        # body guard: a Delaunay triangle that failed the alpha test but lies in the old deformed
        # domain is (part of) an element the step distorted, not a gap: deleting it loses mass
        # (module docstring, item 3). A flattened or sheared element has a large circumradius but
        # no long edge; a separation has one.
        n_body_kept = 0
        if s.body_edge > 0:
            longest = np.max(np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2), axis=1)
            flat = 2.0 * _area(corners) <= 1e-12 * longest**2  # collinear hull points: no area to keep
            body = np.flatnonzero(~keep & ~flat & (longest <= s.body_edge * h))
            if body.size:
                _, _, inside = locate_in(x, old_tri, corners[body].mean(axis=1))
                keep[body[inside]] = True
                n_body_kept = int(inside.sum())

        n_outside = 0
        if not s.merge:
            # old boundary: corners of old boundary edges, plus particles in no old element
            on_boundary = np.ones(n, dtype=bool)
            on_boundary[old_tri.ravel()] = False
            on_boundary[corner_boundary_edges(old_tri).ravel()] = True
            suspect = np.flatnonzero(keep & on_boundary[simplices].all(axis=1))
            if suspect.size:
                _, _, inside = locate_in(x, old_tri, corners[suspect].mean(axis=1))
                keep[suspect[~inside]] = False
                n_outside = int((~inside).sum())

        n_restored = 0
        used = np.zeros(n, dtype=bool)
        used[simplices[keep]] = True
        orphan = pinned & ~used
        orphan[np.setdiff1d(np.arange(n), alive)] = False
        if orphan.any():
            # smallest-circumradius Delaunay triangle at each orphan, all orphans at once
            vertex = simplices.ravel()
            tri_id = np.repeat(np.arange(len(simplices)), 3)
            sel = orphan[vertex] & np.isfinite(radius[tri_id])
            vertex, tri_id = vertex[sel], tri_id[sel]
            order = np.lexsort((radius[tri_id], vertex))
            vertex, tri_id = vertex[order], tri_id[order]
            first = np.r_[True, vertex[1:] != vertex[:-1]][: vertex.size]
            keep[tri_id[first]] = True
            n_restored = int(first.sum())

        kept = simplices[keep]
        segments = corner_boundary_edges(kept)
        dropped = np.zeros(0, dtype=np.int64)
        if s.refine and len(kept):
            if grading is None:
                sizes = _uniform(float(element_size))
            else:
                surface = free_surface(x, segments, pinned)
                sizes = lambda points: grading.areas(points, surface)  # noqa: E731
            if s.coarsen:
                spacing = element_spacings(sizes(x)) if grading is not None else element_spacing(float(element_size))
                movable = np.zeros(n, dtype=bool)
                movable[kept.ravel()] = True
                movable[segments.ravel()] = False
                movable &= ~pinned
                near_boundary = encroaching(x, segments, movable, s.min_angle)
                movable[near_boundary] = False
                dropped = np.union1d(
                    near_boundary,
                    coarsened(x, np.setdiff1d(np.unique(kept), near_boundary), movable, s.coarsen_distance * spacing),
                )
            points, tris = self._refine(x, kept, segments, sizes, dropped, graded=grading is not None)
        else:
            points, tris = x, kept
        used = np.zeros(points.shape[0], dtype=bool)
        used[tris] = True
        used_particles = used[:n].copy()
        used[dropped] = True  # unused, but not detached
        detached = np.flatnonzero(~used[:n])
        new = quadratic_mesh(points, tris)
        info = {
            "h": h_mean,
            "delaunay_triangles": int(len(simplices)),
            "merged": n_merged,
            "alpha_removed": n_alpha_removed,
            "body_kept": n_body_kept,
            "outside_removed": n_outside,
            "restored_fixed": n_restored,
            "boundary_edges": int(len(segments)),
            "coarsened": int(dropped.size),
            "dropped": dropped,
            "kept": np.flatnonzero(used_particles),
            "new_particles": int(points.shape[0] - n),
            "detached": int(detached.size),
            "area": new.area(),
            "seconds": time.perf_counter() - start,
        }
        return RemeshResult(mesh=new, detached=detached, info=info)

    @staticmethod
    def _merge_coincident(x: np.ndarray, pinned: np.ndarray, tol: float) -> np.ndarray:
        """Indices of the particles that stay when those closer than `tol` to another go.

        Of each close pair the later one goes, or the free one when the other is fixed. Such
        pairs are one point to the mesh (a needle triangle at them still passes the alpha
        test, R ≈ half its long edge) and make Triangle run out of precision or crash.
        """
        from scipy.spatial import cKDTree

        pairs = cKDTree(x).query_pairs(tol, output_type="ndarray")
        if len(pairs) == 0:
            return np.arange(x.shape[0])
        i, j = pairs.min(axis=1), pairs.max(axis=1)
        swap = pinned[j] & ~pinned[i]
        drop = np.where(swap, i, j)
        gone = np.zeros(x.shape[0], dtype=bool)
        gone[drop] = True
        return np.flatnonzero(~gone)

    def _refine(
        self,
        x: np.ndarray,
        kept: np.ndarray,
        segments: np.ndarray,
        sizes: Callable[[np.ndarray], np.ndarray],
        dropped: np.ndarray,
        graded: bool = False,
    ):
        """Triangle on the PSLG (the kept particles, alpha-shape boundary), no boundary Steiner points.

        Triangle sees only the particles of kept triangles that are not `dropped` (interior
        ones, so the domain is the same), renumbered, and the points that split long
        segments (`split_segments`; on the segments, so the domain is the same again); its
        output is mapped back so the particles keep their indices and the new points follow them.
        `sizes(points) -> (k,)` is the area bound (m²) at points: one for all, or (`graded`) a bound
        that Triangle then meets by refining its mesh (`r`) until every triangle is within the bound
        at its centroid.
        """
        import triangle

        from pfemkit.fem.triangle_switches import quality_switches

        n = x.shape[0]
        inputs = np.setdiff1d(np.unique(kept), dropped)
        local = np.full(n, -1, dtype=np.int64)
        local[inputs] = np.arange(inputs.size)
        a, b = x[segments[:, 0]], x[segments[:, 1]]
        extra, pslg = split_segments(
            x[inputs], local[segments], self.settings.split_length * element_spacings(sizes(0.5 * (a + b)))
        )
        largest = float(np.max(sizes(x[inputs])))
        if not largest > 0:
            raise ValueError(f"element_size must be a positive area (m²), got {largest}")
        flags = "p" + quality_switches(self.settings.min_angle, largest) + "YYQ"
        try:
            out = triangle.triangulate({"vertices": np.vstack([x[inputs], extra]), "segments": pslg}, flags)
        except Exception as exc:
            raise NumericalFailure(f"remesh: Triangle failed with flags {flags!r}: {exc}") from exc
        v, t = out["vertices"], out["triangles"]
        if v.shape[0] < inputs.size or not np.array_equal(v[: inputs.size], x[inputs]):
            raise NumericalFailure(f"remesh: Triangle reordered or moved the particles (flags {flags!r})")
        # Triangle eats the outside from the convex hull inwards but fills closed voids of the
        # alpha shape; each output triangle is wholly inside or outside (segments are kept),
        # so its centroid decides. Only needed when the area says a void was filled.
        p = v[t]
        if _area(p).sum() > _area(x[kept]).sum() * (1 + 1e-9):
            _, _, inside = locate_in(x, kept, p.mean(axis=1))
            t = t[inside]
        if graded:
            v, t = self._graded_passes(v, t, out["segments"], sizes)
        # back to particle numbering; Steiner points (of kept triangles only) after the particles
        steiner = np.zeros(v.shape[0], dtype=bool)
        steiner[np.unique(t)] = True
        steiner[: inputs.size] = False
        index = np.full(v.shape[0], -1, dtype=np.int64)
        index[: inputs.size] = inputs
        index[steiner] = n + np.arange(int(steiner.sum()))
        return np.vstack([x, v[steiner]]), index[t]

    def _graded_passes(self, v: np.ndarray, t: np.ndarray, segments: np.ndarray, sizes: Callable):
        """Triangle's refinement (`rpq…aYY`, per-triangle bounds) of its mesh (v, t) until every
        triangle's area is within `sizes` at its centroid; the vertices stay where and as they are."""
        import triangle

        from pfemkit.fem.grading import GRADING_PASSES
        from pfemkit.fem.triangle_switches import fixed_point

        flags = f"rpq{fixed_point(self.settings.min_angle)}aYYQ"
        area = _area(v[t]).sum()
        for _ in range(GRADING_PASSES):
            bound = sizes(v[t].mean(axis=1))
            over = _area(v[t]) > bound * (1 + 1e-9)
            if not over.any():
                break
            data = {
                "vertices": v,
                "triangles": t.astype(np.int32),
                "segments": np.asarray(segments, dtype=np.int32).reshape(-1, 2),
                "triangle_max_area": np.where(over, bound, -1.0)[:, None],
            }
            try:
                out = triangle.triangulate(data, flags)
            except Exception as exc:
                raise NumericalFailure(f"remesh: Triangle failed with flags {flags!r}: {exc}") from exc
            if out["vertices"].shape[0] < v.shape[0] or not np.array_equal(out["vertices"][: v.shape[0]], v):
                raise NumericalFailure(f"remesh: Triangle moved the vertices it refined (flags {flags!r})")
            v, t, segments = out["vertices"], out["triangles"], out.get("segments", segments)
        got = _area(v[t]).sum()
        if not abs(got - area) <= 1e-9 * area:
            raise NumericalFailure(f"remesh: the graded refinement covers {got:.12g} m² of the domain's {area:.12g}")
        return v, t


def _uniform(element_size: float) -> Callable[[np.ndarray], np.ndarray]:
    """The area bound `element_size` (m²) at any points."""
    return lambda points: np.full(len(points), element_size)


@hookimpl
def pfemkit_remesher(name):
    if name == AlphaShapeRemesher.name:
        return AlphaShapeRemesher
