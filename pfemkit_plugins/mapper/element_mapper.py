"""Element mapper: carry a PFEM state from the old mesh to the new one (seed Fig. 1).

Every target point (a new node or a new stress node) is located in the old mesh: the old
element that contains it, or, when it lies in none (the new domain pokes out of the old
one), the old element whose centroid is closest. The value there is that element's own
field, evaluated with its shape functions at the point, i.e. interpolated inside and
extrapolated outside:

- nodal fields (velocity, displacement) with the quadratic P2 field of the element, so a
  quadratic field maps exactly;
- stress-node fields (stress, PEEQ, ...) with the linear field of the element's three
  stress nodes, so a linear field maps exactly.

Mapped stresses can leave the yield set: inside an old element a mapped stress is a convex
combination of its three stress-node stresses, so it stays in a yield set that is the same
at all three, but extrapolated stresses, and stresses whose mapped strength differs (e.g.
reduction factors that depend on the mapped PEEQ), can lie outside. This mapper does not
correct them: the run loop returns them onto the yield set with `MaterialLaw.project` of
the scene's material, at the mapped reduction factors.

Point location is vectorized: a k-d tree over the old centroids gives the `candidates`
nearest elements of every point and a barycentric test picks the nearest one that
contains it; the few points found in none are retried with more candidates before they
fall back to the nearest centroid.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field
from scipy.spatial import cKDTree

from pfemkit.plugin.contracts import Mapper, PluginSettings
from pfemkit.fem.element import EDGES, p2_shape
from pfemkit.plugin.hookspecs import hookimpl
from pfemkit.fem.mesh import Mesh

# Barycentric slack for "inside": points on a shared edge or vertex must count as inside
# one of the elements despite round-off.
INSIDE_TOL = 1e-10
# Stress nodes sit on element corners shared by several old elements; searching from a
# point this fraction of the way towards the new element's centroid picks the old element
# that overlaps the new one at that corner, so an unchanged mesh maps the discontinuous
# stress field onto itself.
CORNER_NUDGE = 1e-6
# A triangle with twice its area below this fraction of its longest edge squared is flat:
# never "containing", and its shape functions are not used to extrapolate.
FLAT_TOL = 1e-12


def barycentric(corners: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (..., 3) of points (..., 2) in triangles (..., 3, 2).

    Valid for either orientation and outside the triangle (then some are negative).
    """
    a, b, c = corners[..., 0, :], corners[..., 1, :], corners[..., 2, :]
    v0, v1, w = b - a, c - a, points - a
    det = v0[..., 0] * v1[..., 1] - v0[..., 1] * v1[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):  # flat triangles: inf/nan, never "inside"
        l1 = (w[..., 0] * v1[..., 1] - w[..., 1] * v1[..., 0]) / det
        l2 = (v0[..., 0] * w[..., 1] - v0[..., 1] * w[..., 0]) / det
    return np.stack([1.0 - l1 - l2, l1, l2], axis=-1)


def _proper(corners: np.ndarray) -> np.ndarray:
    """Triangles (m, 3, 2) that are not (nearly) flat: their shape functions can extrapolate."""
    d1, d2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    twice_area = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    longest = np.max(np.sum((corners - np.roll(corners, 1, axis=1)) ** 2, axis=2), axis=1)
    return twice_area > FLAT_TOL * longest


def locate_in(vertices: np.ndarray, triangles: np.ndarray, points: np.ndarray, candidates: int = 8):
    """`locate` on plain arrays: triangles (m, 3) indexing vertices (v, 2)."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    tri = np.asarray(triangles)[:, :3]
    m, p = tri.shape[0], points.shape[0]
    element = np.zeros(p, dtype=np.int64)
    bary = np.zeros((p, 3))
    inside = np.zeros(p, dtype=bool)
    if p == 0:
        return element, bary, inside
    if m == 0:
        raise ValueError("cannot locate points in a mesh without triangles")
    corners = vertices[tri]  # (m, 3, 2)
    proper = _proper(corners)
    tree = cKDTree(corners.mean(axis=1))
    todo = np.arange(p)
    k = min(max(int(candidates), 1), m)
    while True:
        _, idx = tree.query(points[todo], k=k)
        idx = idx.reshape(len(todo), k)
        L = barycentric(corners[idx], points[todo][:, None, :])  # (q, k, 3)
        ok_shape = proper[idx]
        hit = np.all(L >= -INSIDE_TOL, axis=2) & ok_shape
        found = hit.any(axis=1)
        first = np.argmax(hit, axis=1)  # nearest centroid among the containing ones
        rows = np.arange(len(todo))
        ok = todo[found]
        element[ok] = idx[rows, first][found]
        bary[ok] = L[rows, first][found]
        inside[ok] = True
        # fallback, overwritten if a wider search finds a container: the nearest centroid of
        # a proper triangle; among flat ones only, that triangle's centroid value
        miss = ~found
        near = np.argmax(ok_shape, axis=1)[miss]
        element[todo[miss]] = idx[miss, near]
        fallback = L[miss, near]
        fallback[~ok_shape[miss, near]] = 1.0 / 3.0
        bary[todo[miss]] = fallback
        todo = todo[miss]
        if len(todo) == 0 or k == m or k >= 64:
            break
        k = min(4 * k, m)
    return element, bary, inside


def locate(old: Mesh, points: np.ndarray, candidates: int = 8):
    """Old element of every point (p, 2): (element (p,), barycentric (p, 3), inside (p,)).

    `inside[i]` is False when point i lies in no element (searched among up to 64 nearest
    centroids); then `element[i]` is the element with the nearest centroid and
    `barycentric[i]` extrapolates its fields to the point.
    """
    return locate_in(old.nodes, old.corner_triangles, points, candidates)


class ElementMapperSettings(PluginSettings):
    candidates: int = Field(
        8, ge=1, le=64, description="number of nearest old element centroids tested for containing a point, 1"
    )


def _lookup(keys: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Index of each query in `keys` (any order, unique), or -1."""
    order = np.argsort(keys)
    pos = np.searchsorted(keys, query, sorter=order)
    pos = np.minimum(pos, len(keys) - 1)
    found = order[pos]
    return np.where((len(keys) > 0) & (keys[found] == query), found, -1) if len(keys) else np.full(len(query), -1)


def _same_particles(old: Mesh, new: Mesh) -> bool:
    """The new mesh starts with the old corners, unmoved (a remesh of the current configuration)."""
    n = old.n_corners
    return new.n_corners >= n and np.array_equal(new.nodes[:n], old.nodes[:n])


def _shared_mid_nodes(old: Mesh, new: Mesh):
    """(new mid node, old mid node) pairs of edges between the same two particles in both meshes."""
    n = old.n_corners

    def keyed(mesh):
        a = mesh.triangles[:, EDGES[:, 0]].ravel()
        b = mesh.triangles[:, EDGES[:, 1]].ravel()
        lo, hi = np.minimum(a, b).astype(np.int64), np.maximum(a, b).astype(np.int64)
        return lo * n + hi, mesh.triangles[:, 3:].ravel(), hi < n

    old_keys, old_mid, _ = keyed(old)
    old_keys, first = np.unique(old_keys, return_index=True)
    new_keys, new_mid, ok = keyed(new)
    hit = np.full(len(new_keys), -1)
    hit[ok] = _lookup(old_keys, new_keys[ok])
    return new_mid[hit >= 0], old_mid[first[hit[hit >= 0]]]


def _shared_elements(old: Mesh, new: Mesh):
    """(new element, old element, old local corner of each new corner (k, 3)) of identical triangles."""
    n = old.n_corners
    if float(n) ** 3 >= 2.0**62:  # keys would overflow; no fast path
        return np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3), int)

    def keyed(tri):
        t = np.sort(tri, axis=1).astype(np.int64)
        return (t[:, 0] * n + t[:, 1]) * n + t[:, 2]

    new_tri = new.corner_triangles
    ok = np.flatnonzero(np.all(new_tri < n, axis=1))
    hit = _lookup(keyed(old.corner_triangles), keyed(new_tri[ok]))
    e_new, e_old = ok[hit >= 0], hit[hit >= 0]
    local = np.argmax(new_tri[e_new][:, :, None] == old.corner_triangles[e_old][:, None, :], axis=2)
    return e_new, e_old, local


class ElementMapper(Mapper):
    """`old` is the old mesh in the current configuration (corners at the particles).

    Elements are straight-sided: the old corners alone define where a point lies. When
    `new` comes from the remesher (its first corners are the old ones, unmoved), nodes at
    particles, mid nodes of edges both meshes share and stress nodes of triangles both
    meshes share take the old values directly, which is what the shape functions give
    there; only the rest is located. Stresses are not returned onto the yield set here:
    the run loop does that with `MaterialLaw.project`.
    """

    name = "element"
    Settings = ElementMapperSettings

    def map_nodal(self, old: Mesh, new: Mesh, values: np.ndarray) -> np.ndarray:
        """Nodal field (n_old, d) -> (n_new, d) with the P2 field of the containing old element."""
        values = np.asarray(values, dtype=float)
        squeeze = values.ndim == 1
        values = values.reshape(old.n_nodes, -1)
        out = np.empty((new.n_nodes, values.shape[1]))
        todo = np.ones(new.n_nodes, dtype=bool)
        if _same_particles(old, new):
            n = old.n_corners
            out[:n] = values[:n]
            new_mid, old_mid = _shared_mid_nodes(old, new)
            out[new_mid] = values[old_mid]
            todo[:n] = False
            todo[new_mid] = False
        rest = np.flatnonzero(todo)
        element, L, _ = locate(old, new.nodes[rest], self.settings.candidates)
        out[rest] = np.einsum("pi,pid->pd", p2_shape(L), values[old.triangles[element]])
        return out[:, 0] if squeeze else out

    def map_stress_nodes(self, old: Mesh, new: Mesh, values: np.ndarray) -> np.ndarray:
        """Stress-node field (3 m_old, d) -> (3 m_new, d) with the old elements' linear fields."""
        values = np.asarray(values, dtype=float)
        squeeze = values.ndim == 1
        values = values.reshape(old.n_triangles, 3, -1)
        out = np.empty((new.n_triangles, 3, values.shape[2]))
        todo = np.ones(new.n_triangles, dtype=bool)
        if _same_particles(old, new):
            e_new, e_old, local = _shared_elements(old, new)
            out[e_new] = values[e_old[:, None], local]
            todo[e_new] = False
        rest = np.flatnonzero(todo)
        corners = new.nodes[new.corner_triangles[rest]]  # (r, 3, 2)
        target = corners.reshape(-1, 2)
        search = (corners + CORNER_NUDGE * (corners.mean(axis=1, keepdims=True) - corners)).reshape(-1, 2)
        element, _, _ = locate(old, search, self.settings.candidates)
        L = barycentric(old.nodes[old.corner_triangles[element]], target)
        L[~np.all(np.isfinite(L), axis=1)] = 1.0 / 3.0  # only flat old triangles around
        out[rest] = np.einsum("pj,pjd->pd", L, values[element]).reshape(len(rest), 3, values.shape[2])
        out = out.reshape(3 * new.n_triangles, -1)
        return out[:, 0] if squeeze else out


@hookimpl
def pfemkit_mapper(name):
    if name == ElementMapper.name:
        return ElementMapper
