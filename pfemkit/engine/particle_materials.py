"""Material ids carried through remeshing: per element, and per particle as a fallback.

After a remesh an element takes the material of the old element that contains its centroid
(the old mesh is the moved one, so this follows the material exactly wherever the new element
lies inside one old material). Corner votes alone lose thin layers: an element spanning a layer
two elements thick can have every corner on one of its edges (docs/scenes.md, [regions]).

Where a new element's centroid lies in no old element (the remesher closed a gap at the surface)
its corners vote: a particle carries a bitmask of materials (bit i: material i), at the start
those of the elements around it (a particle on a region edge carries both sides), and the
element takes the material most of its corners carry (ties: the lower index). A particle the
remesher adds takes the mask of its nearest old particle.
"""

from __future__ import annotations

import numpy as np

MAX_MATERIALS = 62  # bits of an int64 mask


def initial_masks(corner_triangles: np.ndarray, element_material: np.ndarray, n_corners: int) -> np.ndarray:
    """(n_corners,) int64: the bits of the materials of the elements around each corner."""
    mask = np.zeros(n_corners, dtype=np.int64)
    bits = np.left_shift(np.int64(1), np.asarray(element_material, dtype=np.int64))
    np.bitwise_or.at(mask, corner_triangles.ravel(), np.repeat(bits, 3))
    return mask


def element_vote(corner_triangles: np.ndarray, masks: np.ndarray, n_materials: int) -> np.ndarray:
    """(m,) the material most corners of each element carry; ties to the lower index."""
    bits = (masks[corner_triangles][..., None] >> np.arange(n_materials, dtype=np.int64)) & 1  # (m, 3, k)
    return np.argmax(bits.sum(axis=1), axis=1).astype(np.int64)


def carried(old_particles: np.ndarray, masks: np.ndarray, new_particles: np.ndarray) -> np.ndarray:
    """Masks of new particles: that of the nearest old particle (itself, for a particle that stayed)."""
    from scipy.spatial import cKDTree

    if new_particles.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    _, nearest = cKDTree(old_particles).query(new_particles)
    return masks[nearest]


def material_areas(areas: np.ndarray, element_material: np.ndarray, n_materials: int) -> np.ndarray:
    """(k,) m²: the area of each material."""
    return np.bincount(np.asarray(element_material, dtype=np.int64), weights=areas, minlength=n_materials)


def locate(nodes: np.ndarray, triangles: np.ndarray, points: np.ndarray, candidates: int = 12) -> np.ndarray:
    """(p,) the index of a triangle (corner indices (m, 3) into nodes) containing each point, or −1:
    the nearest `candidates` triangles by centroid are tested with barycentric coordinates."""
    from scipy.spatial import cKDTree

    m = triangles.shape[0]
    if points.shape[0] == 0 or m == 0:
        return np.full(points.shape[0], -1, dtype=np.int64)
    k = min(candidates, m)
    _, cand = cKDTree(nodes[triangles].mean(axis=1)).query(points, k=k)
    cand = cand.reshape(points.shape[0], k)
    P = nodes[triangles[cand]]  # (p, k, 3, 2)
    a, b = P[..., 1, :] - P[..., 0, :], P[..., 2, :] - P[..., 0, :]
    c = points[:, None, :] - P[..., 0, :]
    det = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    l1 = (c[..., 0] * b[..., 1] - c[..., 1] * b[..., 0]) / det
    l2 = (a[..., 0] * c[..., 1] - a[..., 1] * c[..., 0]) / det
    eps = 1e-10
    inside = (l1 >= -eps) & (l2 >= -eps) & (l1 + l2 <= 1 + eps)
    found = inside.any(axis=1)
    first = np.argmax(inside, axis=1)
    return np.where(found, cand[np.arange(points.shape[0]), first], -1).astype(np.int64)


def remeshed_materials(
    old_nodes: np.ndarray,
    old_triangles: np.ndarray,
    old_element_material: np.ndarray,
    new_nodes: np.ndarray,
    new_triangles: np.ndarray,
    masks: np.ndarray,
    n_materials: int,
) -> np.ndarray:
    """(m_new,) element materials after a remesh: the old element at each centroid, else the corner vote."""
    where = locate(old_nodes, old_triangles, new_nodes[new_triangles].mean(axis=1))
    out = element_vote(new_triangles, masks, n_materials)
    hit = where >= 0
    out[hit] = old_element_material[where[hit]]
    return out
