"""The T6/3 element: P2 shape functions, their gradients, the strain operator."""

import numpy as np
import pytest

from pfemkit.fem.element import (
    QUAD2_POINTS,
    QUAD2_WEIGHTS,
    QUAD4_POINTS,
    QUAD4_WEIGHTS,
    geometry,
    p2_gradients,
    p2_shape,
    p2_shape_dL,
    strain_operator,
)

# local node positions in barycentric coordinates: corners 0, 1, 2, then mid(0,1), mid(1,2), mid(2,0)
NODES_L = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.5, 0.5, 0], [0, 0.5, 0.5], [0.5, 0, 0.5]])
TRIANGLE = np.array([[[0.3, -0.2], [2.1, 0.4], [0.9, 1.7]]])  # one CCW triangle, (1, 3, 2)


def random_barycentric(rng, n):
    L = rng.random((n, 3))
    return L / L.sum(axis=1, keepdims=True)


def to_barycentric(corners, x):
    """Barycentric coordinates of points x (q, 2) in the triangle corners (3, 2)."""
    T = np.column_stack([corners[0] - corners[2], corners[1] - corners[2]])
    l01 = np.linalg.solve(T, (x - corners[2]).T).T
    return np.column_stack([l01, 1 - l01.sum(axis=1)])


def test_partition_of_unity_and_kronecker_property():
    rng = np.random.default_rng(0)
    L = random_barycentric(rng, 50)
    np.testing.assert_allclose(p2_shape(L).sum(axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(p2_shape(NODES_L), np.eye(6), atol=1e-14)


def test_barycentric_gradients_and_area():
    area, grad = geometry(TRIANGLE)
    p = TRIANGLE[0]
    (ax, ay), (bx, by) = p[1] - p[0], p[2] - p[0]
    expected_area = 0.5 * (ax * by - ay * bx)
    np.testing.assert_allclose(area, [expected_area])
    np.testing.assert_allclose(grad[0].sum(axis=0), 0.0, atol=1e-14)  # Σ L_k = 1
    # L_k is 1 at corner k and 0 at the others: grad L_k · (x_j − x_k) = −1 for j ≠ k
    for k in range(3):
        for j in range(3):
            if j != k:
                assert grad[0, k] @ (p[j] - p[k]) == pytest.approx(-1.0)


def test_shape_derivatives_match_finite_differences():
    rng = np.random.default_rng(1)
    area, grad = geometry(TRIANGLE)
    L = random_barycentric(rng, 8)
    corners = TRIANGLE[0]
    x = L @ corners
    dN = p2_gradients(grad, L)[0]  # (q, 6, 2)
    h = 1e-6
    for d in range(2):
        step = np.zeros(2)
        step[d] = h
        fd = (p2_shape(to_barycentric(corners, x + step)) - p2_shape(to_barycentric(corners, x - step))) / (2 * h)
        np.testing.assert_allclose(dN[:, :, d], fd, atol=1e-7)
    # and dN/dL itself against differences in L (treating the L_k as independent)
    for k in range(3):
        step = np.zeros(3)
        step[k] = h
        fd = (p2_shape(L + step) - p2_shape(L - step)) / (2 * h)
        np.testing.assert_allclose(p2_shape_dL(L)[:, :, k], fd, atol=1e-7)


def test_strain_operator_of_a_quadratic_field():
    """B_u applied to the nodal values of u(x) = quadratic gives the exact strain at any point."""
    rng = np.random.default_rng(2)
    a = rng.normal(size=(2, 6))  # u_d = a_d · (1, x, y, x², xy, y²)

    def u(x):
        basis = np.column_stack([np.ones(len(x)), x[:, 0], x[:, 1], x[:, 0] ** 2, x[:, 0] * x[:, 1], x[:, 1] ** 2])
        return basis @ a.T

    def grad_u(x):  # (q, 2 components, 2 directions)
        gx = np.column_stack(
            [np.zeros(len(x)), np.ones(len(x)), np.zeros(len(x)), 2 * x[:, 0], x[:, 1], np.zeros(len(x))]
        )
        gy = np.column_stack(
            [np.zeros(len(x)), np.zeros(len(x)), np.ones(len(x)), np.zeros(len(x)), x[:, 0], 2 * x[:, 1]]
        )
        return np.stack([gx @ a.T, gy @ a.T], axis=2)

    corners = TRIANGLE[0]
    nodes = NODES_L @ corners
    ue = u(nodes).ravel()  # (ux0, uy0, ux1, ...)
    _, grad = geometry(TRIANGLE)
    L = random_barycentric(rng, 7)
    eps = strain_operator(p2_gradients(grad, L))[0] @ ue  # (q, 3)
    g = grad_u(L @ corners)
    expected = np.column_stack([g[:, 0, 0], g[:, 1, 1], g[:, 0, 1] + g[:, 1, 0]])
    np.testing.assert_allclose(eps, expected, atol=1e-12)


@pytest.mark.parametrize(
    "points, weights, degree", [(QUAD2_POINTS, QUAD2_WEIGHTS, 2), (QUAD4_POINTS, QUAD4_WEIGHTS, 4)]
)
def test_quadrature_rules_are_exact_to_their_degree(points, weights, degree):
    """∫ L0^a L1^b L2^c dA / A = 2 a! b! c! / (a+b+c+2)! for a + b + c ≤ degree."""
    from math import factorial

    for a in range(degree + 1):
        for b in range(degree + 1 - a):
            for c in range(degree + 1 - a - b):
                exact = 2 * factorial(a) * factorial(b) * factorial(c) / factorial(a + b + c + 2)
                got = weights @ (points[:, 0] ** a * points[:, 1] ** b * points[:, 2] ** c)
                assert got == pytest.approx(exact, rel=1e-10, abs=1e-14)
