"""Area-preserving straightening of a moved quadratic mesh, against the exact area of its curved edges."""

import numpy as np
import pytest

from pfemkit.fem.element import EDGES
from pfemkit.fem.loads import boundary_edges
from pfemkit.fem.mesh import Mesh, straight_sided, triangulate_polygon
from pfemkit.fem.straightening import area_preserving_corners, boundary_bulges


def curved_area(mesh: Mesh, nodes: np.ndarray) -> float:
    """Area of the T6 mesh with quadratic edges at `nodes`: ½∮ x × dx per element, Simpson's rule
    (exact: the integrand is cubic in the edge parameter)."""
    t = mesh.triangles
    total = 0.0
    for k, (i, j) in enumerate(EDGES):
        a, b, m = nodes[t[:, i]], nodes[t[:, j]], nodes[t[:, 3 + k]]

        def f(s, a=a, b=b, m=m):
            x = a * (1 - s) * (1 - 2 * s) + 4 * m * s * (1 - s) + b * s * (2 * s - 1)
            dx = a * (4 * s - 3) + 4 * m * (1 - 2 * s) + b * (4 * s - 1)
            return x[:, 0] * dx[:, 1] - x[:, 1] * dx[:, 0]

        total += 0.5 * float((f(0.0) + 4 * f(0.5) + f(1.0)).sum()) / 6
    return total


SQUARE = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]])


def bulged(mesh: Mesh, amplitude: float) -> np.ndarray:
    """The nodes moved by a smooth field that bends the top (y = 3) up in the middle and the
    right side out, and leaves the base and the left side in place."""
    x, y = mesh.nodes[:, 0], mesh.nodes[:, 1]
    du = np.column_stack(
        [amplitude * (y / 3) ** 2 * np.sin(np.pi * x / 4) * x / 4, amplitude * np.sin(np.pi * x / 4) * (y / 3) ** 3]
    )
    return mesh.nodes + du


def test_bulge_of_a_parabolic_edge_is_two_thirds_of_chord_times_height():
    edges = np.array([[0, 1, 2]])
    nodes = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, -0.3]])  # mid node to the right of a → b: outward
    assert boundary_bulges(edges, nodes)[0] == pytest.approx(2 / 3 * 2.0 * 0.3)


def test_boundary_edges_run_counter_clockwise_and_enclose_the_mesh():
    mesh = triangulate_polygon(SQUARE, 0.5)
    e = boundary_edges(mesh)
    p = mesh.nodes
    assert 0.5 * np.sum(p[e[:, 0], 0] * p[e[:, 1], 1] - p[e[:, 1], 0] * p[e[:, 0], 1]) == pytest.approx(12.0)
    # every mid node is the middle of its straight edge: no bulge
    assert np.allclose(boundary_bulges(e, p), 0.0, atol=1e-15)


@pytest.mark.parametrize("offset", [0.0, 1e7])
def test_corrected_straight_mesh_keeps_the_curved_area_to_second_order(offset):
    mesh = triangulate_polygon(SQUARE + offset, 0.1)
    base = triangulate_polygon(SQUARE, 0.1)
    held = (np.abs(base.nodes[: mesh.n_corners, 1]) < 1e-12) | (np.abs(base.nodes[: mesh.n_corners, 0]) < 1e-12)
    errors = []
    for amplitude in (0.02, 0.01):
        moved = bulged(base, amplitude) + offset
        exact = curved_area(base, bulged(base, amplitude))
        plain = straight_sided(mesh, moved[: mesh.n_corners]).area()
        corrected = area_preserving_corners(mesh, moved, ~held)
        kept = straight_sided(mesh, corrected).area()
        assert abs(plain - exact) > 1e-5  # the straightening loses area here
        errors.append(abs(kept - exact) / abs(plain - exact))
        # held corners stay exactly where the field put them
        assert np.array_equal(corrected[held], moved[: mesh.n_corners][held])
    assert max(errors) < 1e-4  # measured 3e-6 (offset 0) and 3e-6 (1e7 m)
    if offset == 0:  # what is left is of second order: halving the bulge quarters it at least
        assert errors[1] < 0.6 * errors[0]


def test_unbent_motion_is_left_alone():
    mesh = triangulate_polygon(SQUARE, 0.5)
    moved = mesh.nodes @ np.array([[1.0, 0.1], [0.0, 1.0]]).T + [0.3, -0.2]  # affine: edges stay straight
    corrected = area_preserving_corners(mesh, moved, np.ones(mesh.n_corners, dtype=bool))
    np.testing.assert_allclose(corrected, moved[: mesh.n_corners], atol=1e-12)
