"""Soil regions: `[[regions]]` polygons clipped to the domain, and a mesh that follows their edges.

The domain boundary and every clipped region boundary are noded against each other (shapely)
and given to Triangle as the segments of one planar straight-line graph, so no element crosses
a region edge. Each element then takes the material of the last region that contains its
centroid (a later region wins where two overlap), 0 (the `[material]` section) outside all.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from pfemkit.errors import SceneError
from pfemkit.fem.frame import MeshingFrame, triangulate_pslg
from pfemkit.fem.geometry import normalize_polygon
from pfemkit.fem.mesh import Mesh


def clipped_regions(domain: np.ndarray, regions: Sequence[Any], file: str | None = None) -> list:
    """Each region's polygon intersected with the domain (shapely geometries); a region that does
    not overlap the domain with a positive area is a scene error naming its key."""
    from shapely.geometry import Polygon

    dom = Polygon(domain)
    out = []
    for i, region in enumerate(regions):
        clip = Polygon(normalize_polygon(region.polygon)).intersection(dom)
        if clip.area <= 1e-9 * dom.area:
            raise SceneError(
                f"regions.{i}.polygon: region {region.name!r} lies outside the domain (no area in "
                "common with the geometry)",
                key=f"regions.{i}.polygon",
                file=file,
            )
        out.append(clip)
    return out


def _pslg(domain: np.ndarray, clipped: list, extra: Sequence[np.ndarray] = ()) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and segments of the domain boundary, the region boundaries and the `extra` polylines
    (e.g. `fans.fan_lines`), noded together."""
    from shapely.geometry import LineString, Polygon
    from shapely.geometry.base import BaseMultipartGeometry
    from shapely.ops import unary_union

    lines = [Polygon(domain).exterior] + [g.boundary for g in clipped] + [LineString(e) for e in extra]
    noded = unary_union(lines)  # splits every line where another crosses or touches it
    parts = list(noded.geoms) if isinstance(noded, BaseMultipartGeometry) else [noded]
    coords, segments, k = [], [], 0
    for part in parts:
        if not isinstance(part, LineString):
            continue
        xy = np.asarray(part.coords)
        coords.append(xy)
        idx = k + np.arange(len(xy))
        k += len(xy)
        segments.append(np.column_stack([idx[:-1], idx[1:]]))
    xy = np.vstack(coords)
    # one vertex per position (noding leaves the same point at the ends of several lines), judged in
    # the domain's frame: the order of the vertices, sorted by key, is then that of a translated or
    # scaled scene, and the keys fit an int64 at any offset
    frame = MeshingFrame.of(domain)
    key = np.round((xy - frame.origin) / (1e-9 * frame.length)).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    seg = inverse.ravel()[np.vstack(segments)]
    seg = np.unique(np.sort(seg[seg[:, 0] != seg[:, 1]], axis=1), axis=0)
    return xy[first], seg


def element_materials(mesh: Mesh, clipped: list) -> np.ndarray:
    """(m,) material index per element: 1 + the last region containing its centroid, else 0."""
    import shapely

    centroid = mesh.nodes[mesh.corner_triangles].mean(axis=1)
    out = np.zeros(mesh.n_triangles, dtype=np.int64)
    for i, geom in enumerate(clipped):
        out[shapely.contains_xy(geom, centroid[:, 0], centroid[:, 1])] = i + 1
    return out


def triangulate_regions(
    domain: np.ndarray, clipped: list, max_area: float, min_angle: float = 30.0, extra: Sequence[np.ndarray] = ()
) -> tuple[Mesh, np.ndarray]:
    """Quality mesh of the domain whose edges follow every region boundary (and the `extra` polylines),
    and its element materials.

    Meshed in the canonical frame, as a polygon without regions (`pfemkit.fem.frame`)."""
    vertices, segments = _pslg(domain, clipped, extra)
    mesh = triangulate_pslg(vertices, segments, domain, max_area, min_angle)
    return mesh, element_materials(mesh, clipped)
