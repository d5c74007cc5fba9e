"""Fans of element edges at the points where a surface load starts or ends.

A traction that jumps at a point of the surface (the edge of a footing, of a strip load) makes the
stress there a fan: along every ray from the point it is constant, around it it turns by up to
90° and, with friction, grows by e^(2θ tan φ) (Prandtl). The T6/3 stress is linear in each element,
so at the point each element has one stress, and the fan is carried by the jumps between the elements
that meet there; a quality mesh puts a bounded number of them at a boundary point at any element
size (its angles are at least `min_angle`), so refining it does not resolve the fan. Measured on a
weightless cohesionless strip footing (q/q0 = 10, φ = 30°, exact F = 1.2734): 1.2314, 1.2533,
1.2542 on uniform meshes of 0.4, 0.2 and 0.1 m², 1.2740, 1.2740, 1.2753 with 17 rays. On cohesive
footings a fan overshoots instead, whatever the rays and the element size but growing with the rays'
length (Prandtl on clay +0.66 % with rays of B/2, +0.03 % of 0.15 B, −0.73 % of 0.05 B; weightless
Mohr–Coulomb +0.46 %; docs/verification.md): an option for cohesionless soil, where mesh adaptivity has
no mechanism to refine on, not a default.

`fan_lines` gives the rays: `rays` straight lines from the point, spread evenly over the angle the
domain has there (none along the boundary itself), each `radius` long or stopped short of the
boundary it would meet; they become segments of the mesh's planar straight-line graph, so Triangle
keeps them as element edges however thin the sectors between them.
"""

from __future__ import annotations

import numpy as np

from pfemkit.fem.geometry import normalize_polygon

STOP_SHORT = 0.9  # a ray that would reach the boundary ends at this fraction of the way there


def interior_angle(polygon: np.ndarray, i: int) -> tuple[float, float]:
    """(start, sweep) in radians of the domain's angle at vertex i of a counter-clockwise polygon: from
    the direction of the next vertex, counter-clockwise, to that of the previous one."""
    p = np.asarray(polygon, dtype=float)
    here, nxt, prev = p[i], p[(i + 1) % len(p)], p[i - 1]
    start = float(np.arctan2(*(nxt - here)[::-1]))
    end = float(np.arctan2(*(prev - here)[::-1]))
    sweep = (end - start) % (2 * np.pi)
    return start, sweep


def fan_lines(polygon: np.ndarray, point, rays: int, radius: float) -> list[np.ndarray]:
    """The rays (each a (2, 2) array: from the point, to its end) of a fan at `point`, a vertex of
    `polygon` (m; none elsewhere): `rays` ≥ 1 of them, `radius` m long at most."""
    from shapely.geometry import LineString, Point, Polygon

    p = normalize_polygon(np.asarray(polygon, dtype=float))
    q = np.asarray(point, dtype=float)
    d = np.linalg.norm(p - q, axis=1)
    i = int(np.argmin(d))
    if d[i] > 1e-9 * float(np.ptp(p, axis=0).max()):
        return []
    domain = Polygon(p)
    start, sweep = interior_angle(p, i)
    out: list[np.ndarray] = []
    for k in range(1, rays + 1):
        theta = start + sweep * k / (rays + 1)
        u = np.array([np.cos(theta), np.sin(theta)])
        end = q + radius * u
        hit = LineString([q + 1e-6 * radius * u, end]).intersection(domain.exterior)
        if not hit.is_empty:
            # the first crossing of the boundary along the ray
            first = min(
                (np.asarray(g.coords)[0] for g in getattr(hit, "geoms", [hit])),
                key=lambda x: float(np.linalg.norm(x - q)),
            )
            end = q + STOP_SHORT * (first - q)
        if domain.contains(Point(*(0.5 * (q + end)))):
            out.append(np.array([q, end]))
    return out
