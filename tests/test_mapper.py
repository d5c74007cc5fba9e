"""Element mapper: exactness on polynomial fields, inside and outside the old domain."""

import numpy as np
import pytest
from pydantic import ValidationError

from pfemkit.geometry import seed_slope
from pfemkit.mesh import triangulate_polygon
from pfemkit_plugins.mapper.element_mapper import ElementMapper, barycentric, locate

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


def test_discontinuous_stress_field_maps_onto_itself():
    # each element's own corner values, not a neighbour's at the shared vertex
    old = triangulate_polygon(seed_slope(7, 20, 2, 5, 5), 0.5)
    values = np.random.default_rng(1).normal(size=(3 * old.n_triangles, 4))
    np.testing.assert_array_equal(mapper().map_stress_nodes(old, old, values), values)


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
