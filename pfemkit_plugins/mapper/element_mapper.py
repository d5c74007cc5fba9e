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

Point location: `pfemkit.fem.point_location`.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from pfemkit.fem.element import EDGES, p2_shape
from pfemkit.fem.mesh import Mesh
from pfemkit.fem.point_location import barycentric, locate
from pfemkit.plugin.contracts import Mapper, PluginSettings
from pfemkit.plugin.hookspecs import hookimpl

# Stress nodes sit on element corners shared by several old elements; searching from a
# point this fraction of the way towards the new element's centroid picks the old element
# that overlaps the new one at that corner, so an unchanged mesh maps the discontinuous
# stress field onto itself.
CORNER_NUDGE = 1e-6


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
