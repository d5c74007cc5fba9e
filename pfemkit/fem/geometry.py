"""Domain geometry: a closed ground-profile polygon, checked and normalized."""

from __future__ import annotations

import numpy as np

from pfemkit.fem.frame import distinct_after_snap
from pfemkit.fem.mesh import polygon_area

COINCIDENT = 1e-12  # two vertices closer than this fraction of the polygon's extent are the same vertex
# |x|, |y| beyond this are no slope in metres (1e9 km), and squares of coordinates, lengths and areas
# beyond about 1e154 m overflow double precision
MAX_COORDINATE = 1e12


def normalize_polygon(points) -> np.ndarray:
    """A simple, non-degenerate polygon as an (n, 2) array, counter-clockwise, not closed.

    Raises ValueError with a sentence saying what is wrong.
    """
    from shapely.geometry import Polygon
    from shapely.validation import explain_validity

    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError("must be a list of [x, y] pairs")
    if not np.all(np.isfinite(p)):
        raise ValueError("has a non-finite coordinate")
    if p.size and np.max(np.abs(p)) > MAX_COORDINATE:
        i = int(np.argmax(np.max(np.abs(p), axis=1)))
        raise ValueError(
            f"has a coordinate beyond ±{MAX_COORDINATE:g} m at index {i} ({p[i, 0]:g}, {p[i, 1]:g}): lengths are in metres"
        )
    # coincidence is judged relative to the polygon's size, never to its distance from the origin
    # (np.allclose's relative tolerance merges vertices 10 m apart at y = 1e6 m)
    same = COINCIDENT * max(float(np.max(np.ptp(p, axis=0))), np.finfo(float).tiny) if len(p) else 0.0
    if len(p) > 1 and np.all(np.abs(p[0] - p[-1]) <= same):
        p = p[:-1]
    if len(p) < 3:
        raise ValueError(f"needs at least 3 distinct vertices, got {len(p)}")
    step = np.linalg.norm(np.diff(np.vstack([p, p[:1]]), axis=0), axis=1)
    if np.any(step <= same):
        i = int(np.flatnonzero(step <= same)[0])
        raise ValueError(f"has a repeated vertex at index {i} ({p[i, 0]:g}, {p[i, 1]:g})")
    local = p - p.min(axis=0)  # areas of a polygon far from the origin cancel in its own coordinates
    poly = Polygon(local)
    if not poly.is_valid:
        raise ValueError(f"is not simple: {explain_validity(poly)}")
    extent = max(np.ptp(p[:, 0]), np.ptp(p[:, 1]))
    if poly.area <= 1e-12 * extent**2:
        raise ValueError("has zero area")
    signed = polygon_area(local)
    # refused here, with the scene's key, rather than when Triangle is called
    distinct_after_snap(p)
    return p if signed > 0 else p[::-1].copy()


def seed_slope(La: float, Lb: float, Lc: float, Ld: float, Le: float) -> np.ndarray:
    """The seed's Fig. 2 slope, toe to the right: crest height La, base Lb, foundation Lc,
    toe flat Ld, crest length Le (m)."""
    p = np.array([[0, 0], [Lb, 0], [Lb, Lc], [Lb - Ld, Lc], [Le, La], [0, La]], dtype=float)
    # Ld = 0 (no toe flat) or Le = 0 (no crest) puts two vertices on one point: keep one
    return p[np.r_[True, np.any(p[1:] != p[:-1], axis=1)]]
