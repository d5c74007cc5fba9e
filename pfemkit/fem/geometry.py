"""Domain geometry: a closed ground-profile polygon, checked and normalized."""

from __future__ import annotations

import numpy as np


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
    if len(p) > 1 and np.allclose(p[0], p[-1]):
        p = p[:-1]
    if len(p) < 3:
        raise ValueError(f"needs at least 3 distinct vertices, got {len(p)}")
    step = np.linalg.norm(np.diff(np.vstack([p, p[:1]]), axis=0), axis=1)
    if np.any(step == 0):
        i = int(np.flatnonzero(step == 0)[0])
        raise ValueError(f"has a repeated vertex at index {i} ({p[i, 0]:g}, {p[i, 1]:g})")
    poly = Polygon(p)
    if not poly.is_valid:
        raise ValueError(f"is not simple: {explain_validity(poly)}")
    extent = max(np.ptp(p[:, 0]), np.ptp(p[:, 1]))
    if poly.area <= 1e-12 * extent**2:
        raise ValueError("has zero area")
    signed = 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
    return p if signed > 0 else p[::-1].copy()


def seed_slope(La: float, Lb: float, Lc: float, Ld: float, Le: float) -> np.ndarray:
    """The seed's Fig. 2 slope, toe to the right: crest height La, base Lb, foundation Lc,
    toe flat Ld, crest length Le (m)."""
    return np.array([[0, 0], [Lb, 0], [Lb, Lc], [Lb - Ld, Lc], [Le, La], [0, La]], dtype=float)
