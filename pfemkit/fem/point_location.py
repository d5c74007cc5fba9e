"""Point location in a triangle mesh: which element contains each point, and where.

Vectorized: a k-d tree over the element centroids gives the `candidates` nearest elements of
every point and a barycentric test picks the nearest one that contains it; the few points
found in none are retried with more candidates before they fall back to the nearest centroid.
"""

from __future__ import annotations

import numpy as np

from pfemkit.fem.mesh import Mesh

# Barycentric slack for "inside": points on a shared edge or vertex must count as inside
# one of the elements despite round-off.
INSIDE_TOL = 1e-10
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


def locate_in(
    vertices: np.ndarray, triangles: np.ndarray, points: np.ndarray, candidates: int = 8
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
    # scipy.spatial costs a quarter of a second to import, and a factor of safety without mesh
    # adaptivity never locates a point: imported where it is used
    from scipy.spatial import cKDTree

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


def locate(old: Mesh, points: np.ndarray, candidates: int = 8) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Old element of every point (p, 2): (element (p,), barycentric (p, 3), inside (p,)).

    `inside[i]` is False when point i lies in no element (searched among up to 64 nearest
    centroids); then `element[i]` is the element with the nearest centroid and
    `barycentric[i]` extrapolates its fields to the point.
    """
    return locate_in(old.nodes, old.corner_triangles, points, candidates)
