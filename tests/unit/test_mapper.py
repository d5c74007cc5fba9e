"""Element mapper: exactness on polynomial fields, inside and outside the old domain."""

import numpy as np
import pytest
from pydantic import ValidationError

from pfemkit.fem.boundary import default_fixed_dofs
from pfemkit.fem.geometry import seed_slope
from pfemkit.fem.mesh import Mesh, quadratic_mesh, triangulate_polygon
from pfemkit.fem.point_location import barycentric, locate
from pfemkit_plugins.mapper import element_mapper
from pfemkit_plugins.mapper.element_mapper import ElementMapper
from pfemkit_plugins.remesher.alpha_shape import AlphaShapeRemesher

SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def linear(p):
    return np.column_stack([1.0 + 2.0 * p[:, 0] - 3.0 * p[:, 1], -0.5 * p[:, 0] + 0.25 * p[:, 1] + 4.0])


def quadratic(p):
    x, y = p[:, 0], p[:, 1]
    return np.column_stack([x * x - 2 * x * y + 3 * y * y + x - 1, 0.5 * x * y - y * y + 2 * y])


@pytest.fixture
def meshes():
    old = triangulate_polygon(SQUARE, 0.01)
    # the new domain pokes out of the old one on every side: those nodes are extrapolated
    new = triangulate_polygon(1.3 * SQUARE - 0.15, 0.02, min_angle=25)
    return old, new


def mapper(**kw):
    return ElementMapper(ElementMapper.Settings(**kw))


def test_locate_finds_containing_element_and_falls_back_outside(meshes):
    old, new = meshes
    centroids = old.nodes[old.corner_triangles].mean(axis=1)
    element, L, inside = locate(old, centroids)
    assert np.array_equal(element, np.arange(old.n_triangles))
    assert inside.all()
    np.testing.assert_allclose(L, 1 / 3, atol=1e-12)
    far = np.array([[3.0, 0.5]])
    element, L, inside = locate(old, far)
    assert not inside[0]
    assert element[0] == np.argmin(np.linalg.norm(centroids - far, axis=1))
    # extrapolating barycentric coordinates still reproduce the point
    corners = old.nodes[old.corner_triangles[element]]
    np.testing.assert_allclose(np.einsum("pj,pjd->pd", L, corners), far, atol=1e-12)


def test_locate_inside_flags_match_the_domain(meshes):
    old, new = meshes
    _, L, inside = locate(old, new.nodes)
    in_square = np.all((new.nodes >= -1e-12) & (new.nodes <= 1 + 1e-12), axis=1)
    assert np.array_equal(inside, in_square)
    assert (~inside).sum() > 10  # the test really extrapolates
    assert np.all(L[inside] >= -1e-10)


def test_nodal_linear_and_quadratic_fields_are_exact(meshes):
    old, new = meshes
    m = mapper()
    for field in (linear, quadratic):
        out = m.map_nodal(old, new, field(old.nodes))
        np.testing.assert_allclose(out, field(new.nodes), rtol=0, atol=1e-11)


def test_stress_node_linear_field_is_exact(meshes):
    old, new = meshes
    out = mapper().map_stress_nodes(old, new, linear(old.stress_node_coordinates()))
    np.testing.assert_allclose(out, linear(new.stress_node_coordinates()), rtol=0, atol=1e-11)


def renumbered(mesh, rng):
    """The same mesh with its corner nodes numbered differently."""
    n = mesh.n_corners
    perm = rng.permutation(n)  # new corner k is old corner perm[k]
    inverse = np.argsort(perm)
    nodes = mesh.nodes.copy()
    nodes[:n] = mesh.nodes[perm]
    tri = mesh.triangles.copy()
    tri[:, :3] = inverse[mesh.triangles[:, :3]]
    return Mesh(nodes=nodes, triangles=tri, n_corners=n)


def test_discontinuous_stress_field_maps_onto_itself():
    # each element's own corner values, not a neighbour's at the shared vertex; the
    # renumbered copy goes through point location, the mesh itself through the shortcut
    rng = np.random.default_rng(1)
    old = triangulate_polygon(seed_slope(7, 20, 2, 5, 5), 0.5)
    values = rng.normal(size=(3 * old.n_triangles, 4))
    np.testing.assert_array_equal(mapper().map_stress_nodes(old, old, values), values)
    np.testing.assert_allclose(mapper().map_stress_nodes(old, renumbered(old, rng), values), values, atol=1e-12)


def remeshed_slope(rng):
    """A slope mesh, its corners moved at random (the old mesh now) and its alpha-shape remesh."""
    size = 0.3
    mesh = triangulate_polygon(seed_slope(7, 20, 2, 5, 5), size)
    fixed = default_fixed_dofs(mesh)
    x = mesh.nodes[: mesh.n_corners].copy()
    free = ~fixed[: 2 * mesh.n_corners].reshape(-1, 2)
    x += np.where(free, rng.uniform(-0.15, 0.15, size=x.shape), 0.0)
    old = quadratic_mesh(x, mesh.corner_triangles)
    new = AlphaShapeRemesher(AlphaShapeRemesher.Settings()).remesh(x, old, size, None).mesh
    assert new.n_corners > old.n_corners  # Steiner points: some nodes need locating
    return old, new


def test_remeshed_polynomial_fields_are_exact():
    old, new = remeshed_slope(np.random.default_rng(3))
    m = mapper()
    np.testing.assert_allclose(m.map_nodal(old, new, quadratic(old.nodes)), quadratic(new.nodes), atol=1e-9)
    stress = m.map_stress_nodes(old, new, linear(old.stress_node_coordinates()))
    np.testing.assert_allclose(stress, linear(new.stress_node_coordinates()), atol=1e-11)


def test_shortcut_agrees_with_point_location(monkeypatch):
    old, new = remeshed_slope(np.random.default_rng(4))
    rng = np.random.default_rng(5)
    nodal = rng.normal(size=(old.n_nodes, 2))
    stress = rng.normal(size=(3 * old.n_triangles, 3))
    m = mapper()
    fast = m.map_nodal(old, new, nodal), m.map_stress_nodes(old, new, stress)
    monkeypatch.setattr(element_mapper, "_same_particles", lambda old, new: False)
    slow = m.map_nodal(old, new, nodal), m.map_stress_nodes(old, new, stress)
    np.testing.assert_allclose(fast[0], slow[0], atol=1e-10)
    np.testing.assert_allclose(fast[1], slow[1], atol=1e-10)


def test_one_dimensional_values_keep_their_shape(meshes):
    old, new = meshes
    out = mapper(candidates=3).map_nodal(old, new, linear(old.nodes)[:, 0])
    assert out.shape == (new.n_nodes,)
    np.testing.assert_allclose(out, linear(new.nodes)[:, 0], atol=1e-11)


def test_barycentric_of_corners_is_identity():
    corners = np.array([[[0.0, 0.0], [2.0, 0.5], [0.3, 1.7]]])
    L = barycentric(np.repeat(corners, 3, axis=0), corners[0])
    np.testing.assert_allclose(L, np.eye(3), atol=1e-14)


def test_settings_range():
    with pytest.raises(ValidationError):
        ElementMapper.Settings(candidates=0)
    with pytest.raises(ValidationError):
        ElementMapper.Settings(k=3)


def test_flat_old_element_is_never_used():
    # a zero-area sliver in the old mesh must not produce inf/NaN by extrapolation
    nodes = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [2.0, 0.5], [2.0, 0.5 + 1e-15]])
    old = quadratic_mesh(nodes, np.array([[0, 1, 2], [0, 2, 3], [1, 4, 5]]))
    points = np.array([[2.0, 0.5], [1.9, 0.5], [0.5, 0.2]])
    element, L, inside = locate(old, points)
    assert np.all(element != 2) and np.all(np.isfinite(L))
    assert inside.tolist() == [False, False, True]
    out = mapper().map_nodal(old, Mesh(nodes=points, triangles=np.zeros((0, 6), int), n_corners=3), linear(old.nodes))
    np.testing.assert_allclose(out, linear(points), atol=1e-12)
