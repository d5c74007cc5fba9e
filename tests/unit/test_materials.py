"""Yield cones of the built-in materials: MC surface, DP plane-strain matching, projection."""

import numpy as np
import pytest
from scipy.optimize import brentq

from pfemkit_plugins.material.drucker_prager import DruckerPrager, DruckerPragerSettings, dp_parameters
from pfemkit_plugins.material.mohr_coulomb import MohrCoulomb, MohrCoulombSettings

C = 1.0e4


def in_plane_mc_states(c, phi, p, theta, scale=1.0):
    """(σx, σy, τxy) with mean p and radius `scale` × the MC radius c cosφ − p sinφ, at angles 2θ."""
    p, theta = np.meshgrid(p, theta, indexing="ij")
    p, theta = p.ravel(), theta.ravel()
    R = scale * (c * np.cos(phi) - p * np.sin(phi))
    return np.column_stack([p + R * np.cos(2 * theta), p - R * np.cos(2 * theta), R * np.sin(2 * theta)])


def sqrt_j2(s):
    sx, sy, t, sz = s[..., 0], s[..., 1], s[..., 2], s[..., 3]
    return np.sqrt(((sx - sy) ** 2 + (sy - sz) ** 2 + (sz - sx) ** 2) / 6 + t**2)


# ------------------------------------------------------------------ Drucker–Prager matching


@pytest.mark.parametrize("phi_deg", [5.0, 20.0, 30.0, 45.0])
def test_dp_plane_strain_match_closed_forms(phi_deg):
    phi = np.radians(phi_deg)
    t = np.tan(phi)
    alpha, k, beta = dp_parameters(C, phi, phi)  # associated
    assert alpha == pytest.approx(t / np.sqrt(9 + 12 * t**2), rel=1e-13)
    assert k == pytest.approx(3 * C / np.sqrt(9 + 12 * t**2), rel=1e-13)
    assert beta == pytest.approx(alpha, rel=1e-13)
    alpha, k, beta = dp_parameters(C, phi, 0.0)  # ψ = 0
    assert alpha == pytest.approx(np.sin(phi) / 3, rel=1e-13)
    assert k == pytest.approx(C * np.cos(phi), rel=1e-13)
    assert beta == 0.0


@pytest.mark.parametrize("phi_deg, psi_deg", [(30.0, 30.0), (30.0, 0.0), (30.0, 12.0), (40.0, 25.0), (0.0, 0.0)])
def test_dp_collapses_like_mc_in_plane_strain(phi_deg, psi_deg):
    """Independent of the formulas: take in-plane stresses on the MC surface, choose σz so that the
    plastic flow of the DP potential √J2 + βI1 has no εz (s_z = −2β√J2), and the DP yield function
    √J2 + αI1 − k must vanish there (and be negative inside the MC surface)."""
    phi, psi = np.radians(phi_deg), np.radians(psi_deg)
    alpha, k, beta = dp_parameters(C, phi, psi)
    for scale, sign in ((1.0, 0), (0.9, -1)):
        planar = in_plane_mc_states(C, phi, np.array([-5e4, -1e4, 0.0, 0.5 * C]), np.linspace(0, np.pi, 7), scale)
        for sx, sy, txy in planar:

            def flow_z(sz):
                s = np.array([sx, sy, txy, sz])  # noqa: B023 - brentq calls it in this iteration
                return (2 * sz - sx - sy) / 3 + 2 * beta * sqrt_j2(s)  # noqa: B023 - likewise

            span = 20 * (abs(sx) + abs(sy) + abs(txy) + C)
            sz = brentq(flow_z, -span, span, xtol=1e-12 * span)
            s = np.array([sx, sy, txy, sz])
            f = sqrt_j2(s) + alpha * (sx + sy + sz) - k
            if sign == 0:
                assert abs(f) < 1e-9 * C
            else:
                assert f < -1e-3 * C


def test_dp_cone_yield_function_is_the_dp_surface():
    law = DruckerPrager(DruckerPragerSettings(c=C, phi=25.0, psi=25.0))
    rng = np.random.default_rng(3)
    sigma = rng.normal(scale=3 * C, size=(40, 4))
    one = np.ones(len(sigma))
    alpha, k, _ = dp_parameters(C, np.radians(25.0), np.radians(25.0))
    expected = sqrt_j2(sigma) + alpha * sigma[:, [0, 1, 3]].sum(axis=1) - k
    np.testing.assert_allclose(law.yield_function(sigma, one, one), expected, atol=1e-9 * C)


# ------------------------------------------------------------------ Mohr–Coulomb cone


@pytest.mark.parametrize("rf", [1.0, 1.7])
def test_mc_yield_function_zero_on_the_surface(rf):
    law = MohrCoulomb(MohrCoulombSettings(c=C, phi=30.0, psi=30.0))
    c_r, phi_r = C / rf, np.arctan(np.tan(np.radians(30.0)) / rf)
    p = np.array([-8e4, -2e4, 0.0, 0.5 * c_r / np.tan(phi_r)])
    theta = np.linspace(0, np.pi, 9)
    n = p.size * theta.size
    rfs = np.full(n, rf)
    on = in_plane_mc_states(c_r, phi_r, p, theta)
    np.testing.assert_allclose(law.yield_function(on, rfs, rfs), 0.0, atol=1e-9 * C)
    assert np.all(law.yield_function(in_plane_mc_states(c_r, phi_r, p, theta, 0.8), rfs, rfs) < -1e-3 * c_r)
    assert np.all(law.yield_function(in_plane_mc_states(c_r, phi_r, p, theta, 1.2), rfs, rfs) > 1e-3 * c_r)


def test_mc_nonassociated_substitute_is_exact_at_the_frozen_stress():
    """At σ = σ̃ the frozen-stress cone of friction ψ is the true MC yield condition."""
    law = MohrCoulomb(MohrCoulombSettings(c=C, phi=35.0, psi=5.0))
    phi = np.radians(35.0)
    on = in_plane_mc_states(C, phi, np.array([-6e4, -1e4, 0.0]), np.linspace(0, np.pi, 5))
    one = np.ones(len(on))
    cone, apex = law.cones(one, one, sigma_frozen=on)
    s = cone.slack(on)
    np.testing.assert_allclose(np.linalg.norm(s[:, 1:], axis=1) - s[:, 0], 0.0, atol=1e-9 * C)
    assert apex.dim == 1 and np.all(apex.slack(on)[:, 0] >= 0)  # these states are below the apex


@pytest.mark.parametrize(
    "law",
    [
        MohrCoulomb(MohrCoulombSettings(c=C, phi=30.0, psi=0.0)),
        DruckerPrager(DruckerPragerSettings(c=C, phi=30.0, psi=0.0)),
    ],
    ids=lambda l: l.name,
)
def test_nonassociated_substitute_stops_tension_at_the_true_apex(law):
    """The ψ = 0 substitute alone is a cylinder (any tension passes); its apex plane is that of the
    true cone, so a frozen state beyond the apex admits no stress beyond it either."""
    one = np.ones(3)
    ns = law.n_components
    frozen = np.zeros((3, ns))
    frozen[:, [0, 1]] = [[-5 * C], [0.0], [5 * C]]  # compressive, stress-free, far in tension
    if ns == 4:
        frozen[:, 3] = frozen[:, 0]
    cone, apex = law.cones(one, one, sigma_frozen=frozen)
    true = law.cones(one, one)[0]
    np.testing.assert_allclose(apex.G_per_node(3)[:, 0], true.G_per_node(3)[:, 0])
    np.testing.assert_allclose(apex.h[:, 0], true.h[:, 0])
    tension = frozen[2:] * 10 / 5  # 10 C of isotropic tension
    assert cone.slack(tension)[0, 0] >= np.linalg.norm(cone.slack(tension)[0, 1:])  # the cylinder admits it
    assert apex.slack(tension)[0, 0] < 0  # the apex plane does not


# ------------------------------------------------------------------ projection


LAWS = [
    MohrCoulomb(MohrCoulombSettings(c=C, phi=30.0, psi=0.0)),
    MohrCoulomb(MohrCoulombSettings(c=C, phi=0.0)),
    DruckerPrager(DruckerPragerSettings(c=C, phi=30.0, psi=0.0)),
]


@pytest.mark.parametrize("law", LAWS, ids=lambda l: f"{l.name}-phi{l.settings.phi:g}")
def test_project_returns_outside_stresses_and_keeps_inside_ones(law):
    rng = np.random.default_rng(4)
    ns = law.n_components
    sigma = rng.normal(scale=1.5 * C, size=(300, ns))  # deviatoric spread about the yield radius
    mean = rng.uniform(-8 * C, 2 * C, size=300)  # mostly compressive, some beyond the apex
    sigma[:, [0, 1]] += mean[:, None]
    if ns == 4:
        sigma[:, 3] += mean
    one = np.ones(len(sigma))
    f = law.yield_function(sigma, one, one)
    inside, outside = f <= 0, f > 0
    assert inside.sum() > 20 and outside.sum() > 20

    projected = law.project(sigma, one, one)
    np.testing.assert_array_equal(projected[inside], sigma[inside])
    np.testing.assert_allclose(law.yield_function(projected[outside], one[outside], one[outside]), 0.0, atol=1e-8 * C)
    np.testing.assert_allclose(law.project(projected, one, one), projected, atol=1e-8 * C)  # idempotent
    if law.name == "mohr-coulomb":
        # a return along the cone axis keeps the mean in-plane stress where the apex is not reached
        s0 = law.cones(one, one)[0].slack(sigma)[:, 0]
        keep = outside & (s0 > 0)
        np.testing.assert_allclose(projected[keep, :2].sum(axis=1), sigma[keep, :2].sum(axis=1), atol=1e-8 * C)
