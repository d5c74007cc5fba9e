"""Assembled operators: strains from B, the patch test, compliance, mass and gravity."""

import numpy as np
import pytest

from pfemkit.fem.assembly import assemble
from pfemkit.fem.elasticity import compliance
from pfemkit.fem.fields import strain_at_stress_nodes
from pfemkit.fem.loads import boundary_edges
from pfemkit.fem.mesh import triangulate_polygon

POLYGON = np.array([[0, 0], [6, 0], [6, 2], [4, 2], [1.5, 4], [0, 4]], dtype=float)
RHO, G = 1800.0, 9.81


@pytest.fixture(scope="module")
def mesh():
    return triangulate_polygon(POLYGON, max_area=0.4)


def ops_for(mesh, ns=3):
    return assemble(mesh, compliance(2e7, 0.25, ns), RHO, G)


def test_mesh_mid_nodes_and_orientation(mesh):
    t, x = mesh.triangles, mesh.nodes
    assert np.all(mesh.areas() > 0)
    for m, (i, j) in enumerate([(0, 1), (1, 2), (2, 0)]):
        np.testing.assert_allclose(x[t[:, 3 + m]], 0.5 * (x[t[:, i]] + x[t[:, j]]), atol=1e-12)
    assert t[:, :3].max() < mesh.n_corners <= t[:, 3:].min()
    assert mesh.area() == pytest.approx(
        0.5 * abs(np.sum(POLYGON[:, 0] * np.roll(POLYGON[:, 1], -1) - np.roll(POLYGON[:, 0], -1) * POLYGON[:, 1]))
    )


@pytest.mark.parametrize("ns", [3, 4])
def test_strain_of_linear_and_quadratic_displacements(mesh, ns):
    """B Δu projected on the stress space gives the exact strain at every stress node."""
    ops = ops_for(mesh, ns)
    x, y = mesh.nodes[:, 0], mesh.nodes[:, 1]
    a, b, c, d = 1e-3, -2e-3, 0.5e-3, 3e-3
    u = np.zeros(2 * mesh.n_nodes)
    u[0::2] = a * x + b * y + 0.1
    u[1::2] = c * x + d * y - 0.2
    eps = strain_at_stress_nodes(ops, u)
    expected = np.array([a, d, b + c] + [0.0] * (ns - 3))
    np.testing.assert_allclose(eps, np.broadcast_to(expected, eps.shape), atol=1e-15)

    u[0::2] = x * y  # ux = xy, uy = x²: εx = y, εy = 0, γxy = x + 2x
    u[1::2] = x**2
    xs, ys = mesh.stress_node_coordinates().T
    eps = strain_at_stress_nodes(ops, u)
    np.testing.assert_allclose(eps[:, :3], np.column_stack([ys, 0 * ys, 3 * xs]), atol=1e-12)


def test_rigid_motions_have_no_strain(mesh):
    ops = ops_for(mesh)
    x, y = mesh.nodes[:, 0], mesh.nodes[:, 1]
    for ux, uy in [(np.ones_like(x), 0 * x), (0 * x, np.ones_like(x)), (-y, x)]:
        u = np.column_stack([ux, uy]).ravel()
        assert np.abs(ops.B @ u).max() < 1e-12


@pytest.mark.parametrize("ns", [3, 4])
def test_patch_test_constant_stress(mesh, ns):
    """Bᵀσ for a constant σ is the boundary traction σ·n integrated with the P2 edge functions
    (L/6 at the ends, 2L/3 at the mid node): zero at every interior node; σz does no work."""
    ops = ops_for(mesh, ns)
    sx, sy, txy = 3.0e4, -5.0e4, 1.2e4
    sigma = np.tile([sx, sy, txy, 7.0e4][:ns], ops.n_stress_nodes)
    internal = (ops.B.T @ sigma).reshape(-1, 2)

    expected = np.zeros((mesh.n_nodes, 2))
    S = np.array([[sx, txy], [txy, sy]])
    for i, j, mid in boundary_edges(mesh):
        dx, dy = mesh.nodes[j] - mesh.nodes[i]
        traction = S @ np.array([dy, -dx])  # outward normal times L for a CCW element
        expected[i] += traction / 6
        expected[j] += traction / 6
        expected[mid] += 2 * traction / 3
    np.testing.assert_allclose(internal, expected, atol=1e-9 * np.abs(S).max())
    interior = np.ones(mesh.n_nodes, bool)
    interior[boundary_edges(mesh).ravel()] = False
    assert interior.sum() > 10
    assert np.abs(internal[interior]).max() < 1e-9 * np.abs(S).max()


def test_compliance_energy_of_a_constant_stress(mesh):
    D_inv = compliance(2e7, 0.25, 3)
    ops = ops_for(mesh)
    s = np.array([1e4, -3e4, 5e3])
    sigma = np.tile(s, ops.n_stress_nodes)
    assert sigma @ (ops.C @ sigma) == pytest.approx(mesh.area() * s @ D_inv @ s, rel=1e-12)
    assert ops.stress_node_weights.sum() == pytest.approx(mesh.area())


def test_mass_and_gravity_totals(mesh):
    ops = ops_for(mesh)
    area = mesh.area()
    ex = np.tile([1.0, 0.0], mesh.n_nodes)
    ey = np.tile([0.0, 1.0], mesh.n_nodes)
    assert ex @ (ops.M @ ex) == pytest.approx(RHO * area, rel=1e-12)
    assert ey @ (ops.M @ ey) == pytest.approx(RHO * area, rel=1e-12)
    assert abs(ex @ (ops.M @ ey)) < 1e-9
    assert np.abs(ops.M - ops.M.T).max() < 1e-9
    assert ops.f[1::2].sum() == pytest.approx(-RHO * G * area, rel=1e-12)
    np.testing.assert_array_equal(ops.f[0::2], 0.0)
    # ∫ N dA of P2 is 0 at the corners and A/3 at the mid nodes: gravity acts on mid nodes only
    np.testing.assert_allclose(ops.f[1::2][: mesh.n_corners], 0.0, atol=1e-9)


def test_consistent_mass_of_one_element():
    """The P2 consistent mass of a triangle: (A/180) [[6, -1, -1, 0, -4, 0], ...] (standard table)."""
    from pfemkit.fem.mesh import quadratic_mesh

    m = quadratic_mesh(np.array([[0.0, 0.0], [2.0, 0.0], [0.5, 1.5]]), np.array([[0, 1, 2]]))
    ops = assemble(m, compliance(1e7, 0.3, 3), 1.0, 0.0)
    t = m.triangles[0]  # global numbers of the local nodes 0..5
    Ms = ops.M.toarray()[0::2, 0::2][np.ix_(t, t)]
    ref = (
        np.array(
            [
                [6, -1, -1, 0, -4, 0],
                [-1, 6, -1, 0, 0, -4],
                [-1, -1, 6, -4, 0, 0],
                [0, 0, -4, 32, 16, 16],
                [-4, 0, 0, 16, 32, 16],
                [0, -4, 0, 16, 16, 32],
            ]
        )
        * m.area()
        / 180
    )
    np.testing.assert_allclose(Ms, ref, atol=1e-12)


def test_mass_root_squares_to_the_mass(mesh):
    """RᵀR = M to rounding, with per-element density too: the conic programs' inertia rests on it."""
    ops = ops_for(mesh)
    R = ops.mass_root
    assert R.shape == (12 * mesh.n_triangles, 2 * mesh.n_nodes)
    assert abs(R.T @ R - ops.M).max() <= 1e-12 * abs(ops.M).max()
    rho = np.linspace(1000.0, 3000.0, mesh.n_triangles)
    heavy = assemble(mesh, compliance(2e7, 0.25, 3), rho, G)
    assert abs(heavy.mass_root.T @ heavy.mass_root - heavy.M).max() <= 1e-12 * abs(heavy.M).max()
