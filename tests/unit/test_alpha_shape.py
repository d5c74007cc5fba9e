"""Alpha-shape remesher: domain and particles kept, detachment, re-entrant corners."""

import numpy as np
import pytest
import triangle
from pydantic import ValidationError

from pfemkit.fem.boundary import default_fixed_dofs
from pfemkit.fem.geometry import seed_slope
from pfemkit.fem.mesh import compact, corner_boundary_edges, quadratic_mesh, straight_sided, triangulate_polygon
from pfemkit.fem.point_location import locate
from pfemkit_plugins.mapper.element_mapper import ElementMapper
from pfemkit_plugins.remesher.alpha_shape import AlphaShapeRemesher, circumradius, element_spacing

SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
L_SHAPE = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]])
SLOPE = seed_slope(7, 20, 2, 5, 5)


def remesher(**kw):
    return AlphaShapeRemesher(AlphaShapeRemesher.Settings(**kw))


def particles(mesh):
    return mesh.nodes[: mesh.n_corners].copy()


def check_valid(mesh, x):
    """Particles first and in order, every triangle counter-clockwise and non-degenerate."""
    np.testing.assert_array_equal(mesh.nodes[: len(x)], x)
    assert mesh.n_corners >= len(x)
    assert np.all(mesh.areas() > 0)
    mids = mesh.nodes[mesh.triangles[:, 3:]]
    ends = mesh.nodes[mesh.triangles[:, [0, 1, 2]]]
    np.testing.assert_allclose(mids, 0.5 * (ends + np.roll(ends, -1, axis=1)), atol=1e-12)


def test_circumradius_of_known_triangles():
    tris = np.array([[[0, 0], [1, 0], [0, 1]], [[0, 0], [1, 0], [0.5, np.sqrt(3) / 2]], [[0, 0], [1, 0], [2, 0]]])
    np.testing.assert_allclose(circumradius(tris.astype(float)), [np.sqrt(2) / 2, 1 / np.sqrt(3), np.inf])


@pytest.mark.parametrize("polygon,size", [(SQUARE, 0.01), (SLOPE, 0.5)])
@pytest.mark.parametrize("refine,coarsen", [(True, False), (False, False), (True, True)])
def test_unchanged_mesh_keeps_domain_and_every_particle(polygon, size, refine, coarsen):
    old = triangulate_polygon(polygon, size)
    x = particles(old)
    fixed = default_fixed_dofs(old)
    result = remesher(refine=refine, coarsen=coarsen).remesh(x, old, size, fixed)
    assert result.detached.size == 0
    assert abs(result.mesh.area() - old.area()) <= 1e-9 * old.area()
    check_valid(result.mesh, x)
    used = np.zeros(result.mesh.n_corners, dtype=bool)
    used[result.mesh.corner_triangles] = True
    # the only unused particles are the coarsened ones, all interior and free
    dropped = result.info["dropped"]
    assert np.array_equal(np.flatnonzero(~used[: len(x)]), dropped)
    np.testing.assert_array_equal(result.info["kept"], np.flatnonzero(used[: len(x)]))
    assert not np.isin(dropped, corner_boundary_edges(old.corner_triangles)).any()
    assert not fixed.reshape(-1, 2)[dropped].any()
    if not coarsen:
        assert used.all()
    if not refine:
        assert result.mesh.n_corners == len(x)


def test_far_particle_is_detached_and_compact_drops_it():
    old = triangulate_polygon(SQUARE, 0.01)
    x = particles(old)
    top = np.flatnonzero((np.abs(x[:, 1] - 1) < 1e-12) & (x[:, 0] > 0.3) & (x[:, 0] < 0.7))[0]
    x[top] += [0.0, 5.0]
    result = remesher().remesh(x, old, 0.01, default_fixed_dofs(old))
    assert result.detached.tolist() == [top]
    check_valid(result.mesh, x)
    # its neighbours on the straight top edge close the gap it leaves
    assert abs(result.mesh.area() - 1.0) <= 1e-9
    slim, index = compact(result.mesh)
    # compact also drops the coarsened particles (unused, but not detached)
    assert slim.n_corners == result.mesh.n_corners - 1 - result.info["coarsened"]
    assert top not in index
    np.testing.assert_array_equal(slim.nodes, result.mesh.nodes[index])
    assert abs(slim.area() - result.mesh.area()) < 1e-12


def test_fixed_particle_is_never_detached():
    old = triangulate_polygon(SQUARE, 0.01)
    x = particles(old)
    base = np.flatnonzero((np.abs(x[:, 1]) < 1e-12) & (x[:, 0] > 0.3) & (x[:, 0] < 0.7))[0]
    x[base] -= [0.0, 1.0]  # far below: every Delaunay triangle at it fails the alpha test
    assert base in remesher().remesh(x, old, 0.01, None).detached
    result = remesher().remesh(x, old, 0.01, default_fixed_dofs(old))
    assert base not in result.detached
    assert result.info["restored_fixed"] == 1
    check_valid(result.mesh, x)


@pytest.mark.parametrize("refine", [True, False])
def test_re_entrant_corner_is_not_filled(refine):
    old = triangulate_polygon(L_SHAPE, 0.02)
    x = particles(old)
    result = remesher(refine=refine).remesh(x, old, 0.02, None)
    assert abs(result.mesh.area() - 3.0) <= 1e-9 * 3.0
    _, _, inside = locate(result.mesh, np.array([[1.0 + 1e-3, 1.0 + 1e-3]]))
    assert not inside[0]
    # the plain alpha shape (merge) does fill it: the guard is what keeps the corner
    merged = remesher(refine=refine, merge=True).remesh(x, old, 0.02, None)
    assert merged.mesh.area() > 3.0 + 1e-3


def graded_mesh():
    """Fine along the base (spacing 0.05 m), coarse at the top (about 1.5 m): 4 m x 4 m."""
    bottom = np.column_stack([np.linspace(0, 4, 81)[:-1], np.zeros(80)])
    polygon = np.vstack([bottom, [[4, 0], [4, 4], [0, 4]]])
    n = len(polygon)
    out = triangle.triangulate(
        {"vertices": polygon, "segments": np.column_stack([np.arange(n), (np.arange(n) + 1) % n])}, "pq30Q"
    )
    return quadratic_mesh(out["vertices"], out["triangles"])


@pytest.mark.parametrize("spacing", ["mean", "local"])
def test_graded_mesh_is_kept(spacing):
    # the area weighting keeps the many tiny base triangles from shrinking the mean h
    old = graded_mesh()
    result = remesher(spacing=spacing, refine=False).remesh(particles(old), old, 1.0, None)
    assert result.detached.size == 0
    assert abs(result.mesh.area() - 16.0) <= 1e-9 * 16.0


def test_local_spacing_opens_a_gap_in_the_fine_part():
    old = graded_mesh()
    x = particles(old)
    x[x[:, 0] > 2.01, 0] += 0.3  # 6 fine spacings, a fifth of a coarse one
    stretched = straight_sided(old, x).area()
    probe = np.array([[2.17, 0.01]])  # in the gap, among the fine base triangles
    bridged = remesher(spacing="mean", refine=False).remesh(x, old, 1.0, None).mesh
    assert abs(bridged.area() - stretched) <= 1e-9 * stretched
    assert locate(bridged, probe)[2][0]
    opened = remesher(spacing="local", refine=False).remesh(x, old, 1.0, None).mesh
    assert opened.area() < stretched - 0.02
    assert not locate(opened, probe)[2][0]


def perturbed(mesh, rng, scale):
    """Corner positions moved at random, except along fixed directions."""
    x = particles(mesh)
    fixed = default_fixed_dofs(mesh)[: 2 * mesh.n_corners].reshape(-1, 2)
    return x + np.where(fixed, 0.0, rng.uniform(-scale, scale, size=x.shape))


def test_case2_area_is_conserved_over_ten_cycles_and_uniform_fields_survive():
    size = 0.16
    mesh = triangulate_polygon(SLOPE, size)
    area0 = mesh.area()
    rng = np.random.default_rng(7)
    rem, mapper = remesher(), ElementMapper(ElementMapper.Settings())
    h = np.sqrt(size)
    for _ in range(10):
        x = perturbed(mesh, rng, 0.05 * h)
        result = rem.remesh(x, mesh, size, default_fixed_dofs(mesh))
        assert result.detached.size == 0
        check_valid(result.mesh, x)
        # the remesh itself neither adds nor loses area: the alpha shape is the moved old domain
        old = straight_sided(mesh, x)
        moved_area = old.area()
        assert abs(result.mesh.area() - moved_area) <= 1e-9 * moved_area
        # a uniform state is carried over unchanged
        v = np.tile([0.3, -1.2], (mesh.n_nodes, 1))
        s = np.tile([-1e4, -2e4, 5e2], (3 * mesh.n_triangles, 1))
        new = result.mesh
        np.testing.assert_allclose(mapper.map_nodal(old, new, v), np.broadcast_to(v[:1], (new.n_nodes, 2)), rtol=1e-13)
        np.testing.assert_allclose(
            mapper.map_stress_nodes(old, new, s), np.broadcast_to(s[:1], (3 * new.n_triangles, 3)), rtol=1e-13
        )
        mesh = result.mesh
    assert abs(mesh.area() - area0) < 0.005 * area0


def test_settings_ranges():
    with pytest.raises(ValidationError):
        AlphaShapeRemesher.Settings(alpha=0.5)
    with pytest.raises(ValidationError):
        AlphaShapeRemesher.Settings(spacing="median")
    with pytest.raises(ValidationError):
        AlphaShapeRemesher.Settings(every=2)
    for bad in ({"coarsen_distance": 0.0}, {"coarsen_distance": 1.5}, {"split_length": 1.0}, {"body_edge": -1.0}):
        with pytest.raises(ValidationError):
            AlphaShapeRemesher.Settings(**bad)


def test_particles_must_be_the_old_corners():
    old = triangulate_polygon(SQUARE, 0.05)
    with pytest.raises(ValueError, match="corner nodes"):
        remesher().remesh(particles(old)[:-1], old, 0.05, None)


def test_body_pulled_apart_separates_into_two_pieces():
    old = triangulate_polygon(SQUARE, 0.01)
    x = particles(old)
    right = x[:, 0] > 0.5
    x[right, 0] += 1.0  # a gap of many element sizes
    result = remesher().remesh(x, old, 0.01, None)
    assert result.detached.size == 0
    corners = result.mesh.nodes[result.mesh.corner_triangles]
    on_right = corners[:, :, 0] > 1.0
    assert np.all(on_right.all(axis=1) | (~on_right).all(axis=1)), "a triangle bridges the gap"
    assert 0.5 < result.mesh.area() <= 1.0 + 1e-9


@pytest.mark.parametrize("offset", [0.0, 1e-9])
def test_coincident_particle_is_merged(offset):
    old = triangulate_polygon(SQUARE, 0.02)
    x = particles(old)
    inner = np.flatnonzero(np.all((x > 0.2) & (x < 0.8), axis=1))[:2]
    x[inner[1]] = x[inner[0]] + offset
    for refine in (True, False):
        result = remesher(refine=refine).remesh(x, old, 0.02, None)
        assert result.detached.tolist() == [inner.max()]
        assert result.info["merged"] == 1
        check_valid(result.mesh, x)


def test_fixed_mask_must_match_the_old_mesh():
    old = triangulate_polygon(SQUARE, 0.05)
    with pytest.raises(ValueError, match="fixed"):
        remesher().remesh(particles(old), old, 0.05, np.zeros(7, dtype=bool))


@pytest.mark.parametrize("refine", [True, False])
def test_interior_void_stays_open(refine):
    outer = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 3.0], [0.0, 3.0]])
    inner = np.array([[1.0, 1.0], [1.0, 2.0], [2.0, 2.0], [2.0, 1.0]])  # clockwise: a hole
    vertices = np.vstack([outer, inner])
    segments = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4]])
    out = triangle.triangulate({"vertices": vertices, "segments": segments, "holes": [[1.5, 1.5]]}, "pq30a0.02Q")
    old = quadratic_mesh(out["vertices"], out["triangles"])
    result = remesher(refine=refine).remesh(particles(old), old, 0.02, None)
    assert abs(result.mesh.area() - 8.0) <= 1e-9 * 8.0
    assert result.detached.size == 0
    check_valid(result.mesh, particles(old))
    # no Steiner point on any boundary, the void's included
    assert corner_boundary_edges(result.mesh.corner_triangles).max() < old.n_corners


def test_straight_sided_puts_mid_nodes_halfway():
    old = triangulate_polygon(SQUARE, 0.05)
    x = particles(old) * [2.0, 1.0] + [0.0, 0.1] * particles(old)[:, :1]
    current = straight_sided(old, x)
    np.testing.assert_array_equal(current.nodes[: old.n_corners], x)
    check_valid(current, x)
    np.testing.assert_allclose(current.area(), 2.0, rtol=1e-12)  # a shear does not change the area


def test_sheared_boundary_elements_are_kept():
    # a smooth shear concentrated at the top flattens the top row of elements: their
    # circumradius fails the alpha test, but they are body, not a gap (no edge is long)
    old = triangulate_polygon(SQUARE, 0.01)
    x = particles(old)
    x[:, 0] += 0.6 * x[:, 1] ** 4
    current = straight_sided(old, x)
    assert np.all(current.areas() > 0)
    result = remesher().remesh(x, current, 0.01, default_fixed_dofs(old))
    assert result.detached.size == 0 and result.info["body_kept"] > 0
    assert abs(result.mesh.area() - current.area()) <= 1e-9 * current.area()
    check_valid(result.mesh, x)
    # without the guard the plain alpha shape deletes them: mass lost
    plain = remesher(body_edge=0.0).remesh(x, current, 0.01, default_fixed_dofs(old))
    assert plain.mesh.area() < current.area() * (1 - 1e-3)


def test_stretched_boundary_segments_are_split():
    # stretched to twice its width in one step: the top and bottom segments get longer than
    # split_length spacings; new points on them keep the domain (area exact) and the quality
    old = triangulate_polygon(SQUARE, 0.01)
    x = particles(old) * [2.0, 1.0]
    current = straight_sided(old, x)
    result = remesher().remesh(x, current, 0.01, default_fixed_dofs(old))
    assert result.detached.size == 0
    assert abs(result.mesh.area() - 2.0) <= 1e-9 * 2.0
    check_valid(result.mesh, x)
    b = corner_boundary_edges(result.mesh.corner_triangles)
    length = np.linalg.norm(result.mesh.nodes[b[:, 0]] - result.mesh.nodes[b[:, 1]], axis=1)
    spacing = element_spacing(0.01)
    assert length.max() <= 1.6 * spacing
    assert b.max() >= len(x)  # some boundary points are new
    assert result.mesh.min_angle_deg() >= 20.0
    # Triangle may not split them itself (YY): without the split the long segments stay
    unsplit = remesher(split_length=100.0).remesh(x, current, 0.01, default_fixed_dofs(old)).mesh
    b = corner_boundary_edges(unsplit.corner_triangles)
    assert np.linalg.norm(unsplit.nodes[b[:, 0]] - unsplit.nodes[b[:, 1]], axis=1).max() > 1.6 * spacing


def test_interior_particle_at_a_boundary_segment_is_dropped():
    # an interior particle moved next to the middle of a base segment would be a sliver's
    # apex that Triangle cannot repair without splitting the segment (YY)
    old = triangulate_polygon(SQUARE, 0.01)
    x = particles(old)
    fixed = default_fixed_dofs(old)
    b = corner_boundary_edges(old.corner_triangles)
    base = b[np.all(np.abs(x[b, 1]) < 1e-12, axis=1)][3]
    mid = x[base].mean(axis=0)
    interior = np.setdiff1d(np.arange(len(x)), b.ravel())
    p = interior[np.argmin(np.linalg.norm(x[interior] - mid, axis=1))]
    x[p] = mid + [0.0, 0.02 * np.linalg.norm(x[base[1]] - x[base[0]])]
    result = remesher().remesh(x, old, 0.01, fixed)
    assert p in result.info["dropped"] and p not in result.detached
    assert abs(result.mesh.area() - 1.0) <= 1e-9
    assert result.mesh.min_angle_deg() >= 20.0
    kept = remesher(coarsen=False).remesh(x, old, 0.01, fixed).mesh
    assert kept.min_angle_deg() < 5.0


def smoothstep(a, b, t):
    s = np.clip((t - a) / (b - a), 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def slide_motion(x, rng, kind):
    """Per-cycle particle motion on the Case 2 slope: random (±0.02 m), or a slide that moves
    the slope down along its face by up to 0.15 m and stops at the toe (compression there)
    plus ±0.008 m noise."""
    if kind == "random":
        return rng.uniform(-0.02, 0.02, size=x.shape)
    s = 0.15 * (1 - smoothstep(10, 15, x[:, 0])) * smoothstep(0, 3, x[:, 0]) * smoothstep(0.3, 2.5, x[:, 1])
    return np.column_stack([s, -0.5 * s]) + rng.uniform(-0.008, 0.008, size=x.shape)


def fresh_triangles(mesh, size, min_angle):
    """Triangles of a fresh mesh of the same domain: Triangle on its boundary alone, with the
    remesher's flags."""
    seg = corner_boundary_edges(mesh.corner_triangles)
    points = np.unique(seg)
    local = np.full(mesh.n_nodes, -1)
    local[points] = np.arange(points.size)
    out = triangle.triangulate({"vertices": mesh.nodes[points], "segments": local[seg]}, f"pq{min_angle:g}a{size}YYQ")
    return len(out["triangles"])


@pytest.mark.parametrize("kind", ["random", "compress"])
def test_coarsening_keeps_count_and_quality_over_30_cycles(kind):
    size = 0.16
    mesh = triangulate_polygon(SLOPE, size)
    rem = remesher()
    rng = np.random.default_rng(3)
    for _ in range(30):
        fixed = default_fixed_dofs(mesh, x_bounds=(0.0, 20.0), y_min=0.0)
        pinned = fixed.reshape(-1, 2)[: mesh.n_corners]
        x = particles(mesh) + np.where(pinned, 0.0, slide_motion(particles(mesh), rng, kind))
        old = straight_sided(mesh, x)
        result = rem.remesh(x, old, size, fixed)
        assert result.detached.size == 0
        check_valid(result.mesh, x)
        # no mass lost or made: the new domain is the moved old one
        assert abs(result.mesh.area() - old.area()) <= 1e-9 * old.area()
        # dropped: interior and free particles only; old and new boundaries are intact
        dropped = result.info["dropped"]
        assert not pinned[dropped].any()
        assert not np.isin(dropped, corner_boundary_edges(old.corner_triangles)).any()
        assert not np.isin(dropped, result.mesh.corner_triangles).any()
        mesh, _ = compact(result.mesh)
        n_fresh = fresh_triangles(mesh, size, rem.settings.min_angle)
        assert abs(mesh.n_triangles / n_fresh - 1) <= 0.10
        assert mesh.min_angle_deg() >= 20.0
