"""The canonical meshing frame: Triangle gets the same numbers wherever the domain is and whatever its unit.

Triangle's output depends on every bit of its input, so a domain moved far from the origin or
given in feet instead of metres would mesh differently, and its FOS would move by the
discretization error instead of staying put. Triangle is therefore never given the user's
coordinates. It is given the canonical polygon:

    u = snap((p - origin) / length),   origin = the lowest coordinate per axis,
                                       length = the extent (the larger side of the bounding box),

whose coordinates lie in [0, 1] on a fixed binary grid of step h = 2^-GRID_BITS, and the canonical
area constraint max_area / length², rounded to AREA_BITS significant bits. Scenes related by
x' = k·x + t (k > 0) have the same exact canonical polygon; snapping removes the rounding by which
their computed ones differ, so Triangle sees bit-identical input and makes the same mesh. Its
points are mapped back by `u·length + origin`; the input vertices are put back exactly and the
points Triangle adds on a segment are put on the user's segment, so the mesh covers exactly the
user's polygon.

Error analysis (GRID_BITS = 24, AREA_BITS = 20). A coordinate stored near R (R ≥ length) is within
ε = 2^-53·R of the exact k·x + t, and so is each of origin and the two ends of the extent. Then
p - origin is off by at most 2ε (the subtraction itself is exact far from the origin, by Sterbenz,
and otherwise rounds by 2^-53 of the length), the length by 2ε, and u by

    |δu| ≤ 4ε / length + 2^-52 = 2^-51·R / length + 2^-52,

that is |δu| / h ≤ 2^-27·R / length. At offsets of 1e7 m: a 20 m slope (Case 2) is at most 1/270
of a step off, a 45 m one (Case 1) 1/600, Case 2 scaled by k = 0.3048 (ft to m: 6.1 m long)
1/80. A coordinate changes its grid point only if it lies that close to a middle between two grid
points. A simple fraction of the extent, u = m/q, does not: u·2^24 has a fractional part j/q_odd
(q_odd the odd part of q) at least 1/(2·q_odd) of a step from a middle, or none (a dyadic u is
on the grid), so the decimal vertices of the examples (u = 7/20: 1/10 of a step) stay put. A
generic coordinate moves with probability 2|δu|/h (0.7 % for the 20 m slope at 1e7 m), and the
mesh then changes a little, as for any perturbed input, within the discretization error.
Invariance therefore needs R / length well below 2^27 ≈ 1.3e8. The canonical area's relative
error is at most twice the length's plus a few 2^-53, 2^-50·R / length, far below the 2^-20 ≈ 1e-6
relative rounding of its mantissa (a change of element size that no mesh notices).

On the geometric side the step is 6e-8 of the extent (1.2 µm on 20 m, 60 µm on 1 km): snapping
moves a vertex by at most h/2 per axis, and only Triangle's own points and the connectivity feel
it, since the input vertices are put back. An element of the largest mesh allowed by default
(mesh.max_triangles = 1e6, an edge about 1e-3 of the extent) is 1.7e4 steps across. Distinct
vertices closer than the step may snap to one point: they are refused (`distinct_after_snap`),
not given to Triangle, which would drop one of them and mesh something else. A finer grid would
leave less margin against the rounding above, a coarser one would distort features and elements
more when the vertices are put back.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from pfemkit.fem.mesh import AREA_TOLERANCE, Mesh, MeshError, polygon_area, quadratic_mesh, signed_areas

GRID_BITS = 24  # canonical coordinates are multiples of 2^-24 (see the error analysis above)
AREA_BITS = 20  # significant bits of the canonical area constraint


def snap(u: np.ndarray) -> np.ndarray:
    """`u` rounded to the grid of step 2^-GRID_BITS (exact arithmetic: scaling by a power of two)."""
    scale = 2.0**GRID_BITS
    return np.round(np.asarray(u, dtype=float) * scale) / scale


def snap_mantissa(value: float, bits: int = AREA_BITS) -> float:
    """`value` (> 0) rounded to `bits` significant bits."""
    mantissa, exponent = np.frexp(value)
    return float(np.ldexp(np.round(np.ldexp(mantissa, bits)), int(exponent) - bits))


@dataclass(frozen=True)
class MeshingFrame:
    """Where Triangle meshes a point set: `canonical(p) = snap((p - origin) / length)`."""

    origin: np.ndarray  # (2,) m, the lowest coordinate per axis
    length: float  # m, the extent: the larger side of the bounding box

    @classmethod
    def of(cls, points: np.ndarray) -> MeshingFrame:
        p = np.asarray(points, dtype=float)
        lo = p.min(axis=0)
        length = float(np.max(p.max(axis=0) - lo))
        if not (np.isfinite(length) and length > 0):
            raise MeshError(f"cannot mesh points without extent (bounding box {length!r} m)")
        return cls(origin=lo, length=length)

    @property
    def step(self) -> float:
        """The grid step, m."""
        return self.length * 2.0**-GRID_BITS

    def canonical(self, points: np.ndarray) -> np.ndarray:
        return snap((np.asarray(points, dtype=float) - self.origin) / self.length)

    def canonical_area(self, area: float) -> float:
        return snap_mantissa(area / self.length**2)


def _xy(point: np.ndarray) -> str:
    """A point with every digit that tells it from its neighbours (shortest round-trip form)."""
    return f"({float(point[0])!r}, {float(point[1])!r})"


def distinct_after_snap(points: np.ndarray, frame: MeshingFrame | None = None) -> None:
    """Raise MeshError naming the first vertices of `points` that share a grid point of the frame."""
    p = np.asarray(points, dtype=float)
    frame = MeshingFrame.of(p) if frame is None else frame
    canon = frame.canonical(p)
    _, first, inverse = np.unique(canon, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    clash = np.flatnonzero(first[inverse] != np.arange(len(p)))
    if clash.size:
        j = int(clash[0])
        i = int(first[inverse[j]])
        raise MeshError(
            f"vertices {i} {_xy(p[i])} and {j} {_xy(p[j])} are "
            f"{float(np.hypot(*(p[j] - p[i]))):.3g} m apart, closer than the meshing grid "
            f"(2^-{GRID_BITS} of the extent, {frame.step:.3g} m): they would be one vertex; merge or move them"
        )


def points_on_segments(
    out: dict, segments: np.ndarray, canon: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where Triangle's output `out` (triangulated with `segment_markers` 1..s for `segments` (s, 2))
    put points on an input segment: their indices k, the segment's ends a, b (indices of the n input
    vertices, canonical coordinates `canon`) and the parameter t along it, so that a point goes back
    onto the user's segment as x_a + t (x_b − x_a) instead of off it by the snapping."""
    v = np.asarray(out["vertices"], dtype=float)
    sub = np.asarray(out["segments"], dtype=np.int64).reshape(-1, 2)
    sub_marker = np.asarray(out["segment_markers"]).ravel()
    on_segment = np.full(v.shape[0], -1, dtype=np.int64)
    for end in (0, 1):
        on_segment[sub[:, end]] = sub_marker - 1
    on_segment[:n] = -1
    k = np.flatnonzero(on_segment >= 0)
    a, b = segments[on_segment[k], 0], segments[on_segment[k], 1]
    d = canon[b] - canon[a]
    t = np.einsum("ij,ij->i", v[k] - canon[a], d) / np.einsum("ij,ij->i", d, d)
    return k, a, b, t


def triangulate_pslg(
    vertices: np.ndarray, segments: np.ndarray, domain: np.ndarray, max_area: float, min_angle: float = 30.0
) -> Mesh:
    """Quality mesh (Triangle `pq<min_angle>a<max_area>`) of the planar straight-line graph
    (`vertices` (n, 2), `segments` (s, 2)) whose outer boundary is the polygon `domain`, meshed in the
    canonical frame of `domain` and returned in the vertices' coordinates.

    The first n corner nodes are the vertices, bit for bit; Triangle's points on a segment lie on it.
    Raises MeshError for vertices that share a grid point, or a mesh that does not cover `domain` to
    `AREA_TOLERANCE` with counter-clockwise triangles.
    """
    import triangle

    from pfemkit.fem.triangle_switches import quality_switches

    vertices = np.asarray(vertices, dtype=float)
    segments = np.asarray(segments, dtype=np.int64)
    n = vertices.shape[0]
    frame = MeshingFrame.of(domain)  # the vertices lie in it: its frame is the problem's
    distinct_after_snap(vertices, frame)
    canon = frame.canonical(vertices)
    switches = "p" + quality_switches(min_angle, frame.canonical_area(max_area)) + "Q"
    markers = np.arange(1, len(segments) + 1)  # 1-based: Triangle's 0 means "no segment"
    out = triangle.triangulate({"vertices": canon, "segments": segments, "segment_markers": markers}, switches)
    v, tri = out["vertices"], out["triangles"]
    if v.shape[0] < n or not np.array_equal(v[:n], canon):
        raise MeshError(f"Triangle reordered or moved the input vertices (switches {switches!r})")

    k, a, b, t = points_on_segments(out, segments, canon, n)

    # shifted but not scaled: where the coverage is checked, free of the offset's rounding
    local = v * frame.length
    shifted = vertices - frame.origin
    local[:n] = shifted
    local[k] = shifted[a] + t[:, None] * (shifted[b] - shifted[a])
    p = local[tri]
    areas = signed_areas(p)
    if np.any(areas <= 0):
        c = p[int(np.argmin(areas))].mean(axis=0) + frame.origin
        raise MeshError(
            f"putting the input vertices back off the meshing grid (step {frame.step:.3g} m) turns a triangle "
            f"near {_xy(c)} inside out: vertices there are too close together"
        )
    expected = abs(polygon_area(np.asarray(domain, dtype=float) - frame.origin))
    got = float(areas.sum())
    if not abs(got - expected) <= AREA_TOLERANCE * expected:
        raise MeshError(
            f"the mesh covers {got:.12g} m² of the domain's {expected:.12g} m² (Triangle switches {switches!r})"
        )

    nodes = local + frame.origin
    nodes[:n] = vertices
    nodes[k] = vertices[a] + t[:, None] * (vertices[b] - vertices[a])  # exact on axis-parallel segments
    return replace(quadratic_mesh(nodes, tri), canonical=np.asarray(v, dtype=float))
