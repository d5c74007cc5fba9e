"""Return mapping onto the MC and DP cones: on the surface, normal flow, consistent tangent, apex,
and the element-coupled return of the T6/3 element."""

import numpy as np
import pytest

from pfemkit.fem.assembly import LINEAR_MASS
from pfemkit.fem.elasticity import compliance
from pfemkit.plugin.derived_cones import return_cones
from pfemkit_plugins.material.drucker_prager import DruckerPrager, DruckerPragerSettings
from pfemkit_plugins.material.mohr_coulomb import MohrCoulomb, MohrCoulombSettings
from pfemkit_plugins.newton.return_mapping import node_return, return_map

C, PHI, E, NU = 1.0e4, 30.0, 3.0e7, 0.3


def make(law, psi):
    if law == "mohr-coulomb":
        return MohrCoulomb(MohrCoulombSettings(c=C, phi=PHI, psi=psi))
    return DruckerPrager(DruckerPragerSettings(c=C, phi=PHI, psi=psi))


def trial_stresses(ns, n=400, seed=0):
    return np.random.default_rng(seed).normal(size=(n, ns)) * 3 * C


def random_trials(name, psi, seed=0):
    """The law, its compliance D⁻¹, random trial stresses and unit reduction factors."""
    law = make(name, psi)
    trial = trial_stresses(law.n_components, seed=seed)
    return law, compliance(E, NU, law.n_components), trial, np.ones(trial.shape[0])


def grad_yield(law, sigma, h=1e-3):
    ones = np.ones(sigma.shape[0])
    g = np.zeros_like(sigma)
    for a in range(sigma.shape[1]):
        d = np.zeros(sigma.shape[1])
        d[a] = h
        g[:, a] = (law.yield_function(sigma + d, ones, ones) - law.yield_function(sigma - d, ones, ones)) / (2 * h)
    return g


def potential_gradient(law, sigma):
    """∇ of the plastic potential (the cone with ψ, resp. β, through σ)."""
    Gy, h, Gf = return_cones(law, np.ones(sigma.shape[0]), np.ones(sigma.shape[0]))
    s = h - np.einsum("nkj,nj->nk", Gf, sigma)
    dev = s[:, 1:] / np.linalg.norm(s[:, 1:], axis=1)[:, None]
    return np.einsum("nkj,nk->nj", Gf[:, 1:], -dev) + Gf[:, 0]


@pytest.mark.parametrize("name", ["mohr-coulomb", "drucker-prager"])
@pytest.mark.parametrize("psi", [PHI, 0.0])
def test_on_surface_with_normal_flow(name, psi):
    law, Dinv, trial, ones = random_trials(name, psi)
    sigma, _, lam = node_return(law, trial, Dinv, ones, ones)
    f_trial = law.yield_function(trial, ones, ones)
    f = law.yield_function(sigma, ones, ones)
    assert np.all(f <= 1e-9 * C)
    inside = f_trial <= 0
    np.testing.assert_allclose(sigma[inside], trial[inside], rtol=1e-14, atol=1e-12 * C)
    assert np.all(lam[inside] == 0) and np.all(lam[~inside] > 0)
    np.testing.assert_allclose(f[~inside], 0.0, atol=1e-9 * C)
    # plastic strain D⁻¹(σ_trial − σ) along the potential's gradient, off the apex
    Gy, h, _ = return_cones(law, ones, ones)
    s = h - np.einsum("nkj,nj->nk", Gy, sigma)
    smooth = ~inside & (s[:, 0] > 1e-3 * C)
    assert smooth.sum() > 50
    ep = (trial - sigma)[smooth] @ Dinv.T
    n = potential_gradient(law, sigma[smooth])
    if psi == PHI:  # associated: the potential is the yield function
        np.testing.assert_allclose(n, grad_yield(law, sigma[smooth]), atol=1e-6)
    n /= np.linalg.norm(n, axis=1)[:, None]
    along = np.einsum("ni,ni->n", ep, n)
    assert np.all(along > 0)
    np.testing.assert_allclose(ep - along[:, None] * n, 0.0, atol=1e-9 * np.abs(ep).max())


@pytest.mark.parametrize("name", ["mohr-coulomb", "drucker-prager"])
@pytest.mark.parametrize("psi", [PHI, 0.0])
def test_consistent_tangent_matches_finite_differences(name, psi):
    law, Dinv, trial, ones = random_trials(name, psi, seed=1)
    ns = law.n_components
    _, T, _ = node_return(law, trial, Dinv, ones, ones)
    fd = {}
    for step in (1e-2, 1e-3):  # Pa; two steps tell kinks (FD disagrees with itself) from smooth points
        J = np.zeros_like(T)
        for a in range(ns):
            d = np.zeros(ns)
            d[a] = step
            sp = node_return(law, trial + d, Dinv, ones, ones)[0]
            sm = node_return(law, trial - d, Dinv, ones, ones)[0]
            J[:, :, a] = (sp - sm) / (2 * step)
        fd[step] = J
    smooth = np.abs(fd[1e-2] - fd[1e-3]).max(axis=(1, 2)) < 1e-6
    assert smooth.sum() > 0.9 * trial.shape[0]
    np.testing.assert_allclose(T[smooth], fd[1e-3][smooth], atol=1e-6)


@pytest.mark.parametrize("name", ["mohr-coulomb", "drucker-prager"])
@pytest.mark.parametrize("psi", [PHI, 0.0])
def test_apex_return(name, psi):
    law = make(name, psi)
    ns = law.n_components
    ones = np.ones(2)
    if name == "mohr-coulomb":
        apex = C / np.tan(np.radians(PHI)) * np.array([1.0, 1.0, 0.0])
        trial = np.array([apex + [3 * C, 3 * C, 0.0], apex + [5 * C, 4 * C, 0.1 * C]])
    else:
        alpha, k, _ = law.parameters(1.0, 1.0)
        apex = k / (3 * alpha) * np.array([1.0, 1.0, 0.0, 1.0])
        trial = np.array([apex + [3 * C, 3 * C, 0.0, 3 * C], apex + [5 * C, 4 * C, 0.1 * C, 4 * C]])
    sigma, T, lam = node_return(law, trial, compliance(E, NU, ns), ones, ones)
    np.testing.assert_allclose(sigma, np.broadcast_to(apex, sigma.shape), atol=1e-9 * C)
    np.testing.assert_allclose(T, 0.0, atol=1e-9)  # the apex does not move with the trial stress


def _element_problem(name, psi, seed):
    law = make(name, psi)
    ns = law.n_components
    D = np.linalg.inv(compliance(E, NU, ns))
    m = 200
    trial = trial_stresses(ns, n=3 * m, seed=seed)
    ones = np.ones(3 * m)
    Gy, h, Gf = return_cones(law, ones, ones)
    k = h.shape[1]
    args = (D, np.linalg.inv(LINEAR_MASS), Gy.reshape(m, 3, k, ns), h.reshape(m, 3, k), Gf.reshape(m, 3, k, ns))
    return law, trial.reshape(m, 3, ns), args


@pytest.mark.parametrize("name", ["mohr-coulomb", "drucker-prager"])
def test_element_return_minimizes_the_element_energy(name):
    """Associated: σ minimizes ½(σ−σ_tr)ᵀ(LINEAR_MASS ⊗ D⁻¹)(σ−σ_tr) over K³ (convex, so the
    directional derivative towards any admissible σ' is ≥ 0), which node-wise returns do not."""
    law, trial, args = _element_problem(name, PHI, seed=2)
    D = args[0]
    sigma, _, _, _ = return_map(trial, *args, S=C)
    m, _, ns = trial.shape
    ones = np.ones(3 * m)
    assert np.all(law.yield_function(sigma.reshape(-1, ns), ones, ones) <= 1e-9 * C)
    metric = np.kron(LINEAR_MASS, np.linalg.inv(D))
    grad = np.einsum("ij,mj->mi", metric, (sigma - trial).reshape(m, -1))
    rng = np.random.default_rng(3)
    for _ in range(5):  # admissible σ': returns of random stresses
        other = node_return(law, rng.normal(size=(3 * m, ns)) * 3 * C, np.linalg.inv(D), ones, ones)[0]
        slope = np.einsum("mi,mi->m", grad, other.reshape(m, -1) - sigma.reshape(m, -1))
        assert np.all(slope >= -1e-9 * np.abs(grad).max() * C)
    node = node_return(law, trial.reshape(-1, ns), np.linalg.inv(D), ones, ones)[0].reshape(m, 3, ns)
    assert np.abs(node - sigma).max() > 1e-2 * C  # the coupling matters


@pytest.mark.parametrize("name", ["mohr-coulomb", "drucker-prager"])
@pytest.mark.parametrize("psi", [PHI, 0.0])
def test_element_return_of_a_uniform_state_is_the_node_return(name, psi):
    """Equal trial stresses at the 3 nodes: Σ_k L_jk = 3, so the coupled return is the node return."""
    law, trial, args = _element_problem(name, psi, seed=4)
    trial[:] = trial[:, :1]
    sigma, T, _, _ = return_map(trial, *args, S=C, apex_flow=psi != PHI)
    ns = trial.shape[2]
    ones = np.ones(trial.size // ns)
    node, Tn, _ = node_return(law, trial.reshape(-1, ns), compliance(E, NU, ns), ones, ones)
    np.testing.assert_allclose(sigma.reshape(-1, ns), node, atol=1e-9 * C)


@pytest.mark.parametrize("name", ["mohr-coulomb", "drucker-prager"])
@pytest.mark.parametrize("psi", [PHI, 0.0])
def test_element_tangent_matches_finite_differences(name, psi):
    law, trial, args = _element_problem(name, psi, seed=5)
    m, _, ns = trial.shape
    _, T, _, _ = return_map(trial, *args, S=C, apex_flow=psi != PHI)
    fd = {}
    for step in (1e-2, 1e-3):
        J = np.zeros_like(T)
        for a in range(3 * ns):
            d = np.zeros(3 * ns)
            d[a] = step
            sp = return_map(trial + d.reshape(3, ns), *args, S=C, apex_flow=psi != PHI, tangent=False)[0]
            sm = return_map(trial - d.reshape(3, ns), *args, S=C, apex_flow=psi != PHI, tangent=False)[0]
            J[:, :, a] = (sp - sm).reshape(m, -1) / (2 * step)
        fd[step] = J
    smooth = np.abs(fd[1e-2] - fd[1e-3]).max(axis=(1, 2)) < 1e-6
    assert smooth.sum() > 0.8 * m
    np.testing.assert_allclose(T[smooth], fd[1e-3][smooth], atol=1e-6)


@pytest.mark.parametrize("name", ["mohr-coulomb", "drucker-prager"])
@pytest.mark.parametrize("psi", [PHI, 0.0])
def test_multiplier_sensitivity_matches_finite_differences(name, psi):
    """dz/dσ̂_trial (`sensitivity=True`), the first-order warm start of Newton's line-search returns."""
    law, trial, args = _element_problem(name, psi, seed=7)
    m, _, ns = trial.shape
    apex = psi != PHI
    _, _, z, _, dz = return_map(trial, *args, S=C, apex_flow=apex, sensitivity=True)
    k = z.shape[-1]
    step = 1e-3 * C
    fd = np.zeros_like(dz)
    for a in range(3 * ns):
        d = np.zeros(3 * ns)
        d[a] = step
        zp = return_map(trial + d.reshape(3, ns), *args, S=C, apex_flow=apex, tangent=False)[2]
        zm = return_map(trial - d.reshape(3, ns), *args, S=C, apex_flow=apex, tangent=False)[2]
        fd[:, :, a] = (zp - zm).reshape(m, 3 * k) / (2 * step / C)  # per unit of σ̂ = σ/C
    # exact away from the apex-flow state of ψ = 0 (where the multipliers are not unique: z[0] is
    # free, a null direction of the local Jacobian that the pseudo-inverse leaves out)
    unique = ~(z[..., -1] > 1e-12).any(axis=1) if apex else np.ones(m, bool)
    assert unique.sum() > 0.5 * m
    np.testing.assert_allclose(dz[unique], fd[unique], atol=1e-5)


def test_prepared_return_equals_the_plain_one():
    law, trial, args = _element_problem("mohr-coulomb", 0.0, seed=3)
    from pfemkit_plugins.newton.return_mapping import prepare

    plain = return_map(trial, *args, S=C, apex_flow=True)
    prepared = return_map(trial, *args, S=C, apex_flow=True, prepared=prepare(*args, S=C, apex_flow=True))
    for a, b in zip(plain[:3], prepared[:3]):
        np.testing.assert_array_equal(a, b)


def _substitute_problem(name, seed):
    """ψ = 0 law, its associated substitute at random frozen stresses (element groups), trials."""
    from pfemkit_plugins.newton.backend import substitute_cones

    law, trial, args = _element_problem(name, 0.0, seed=seed)
    m, _, ns = trial.shape
    ones = np.ones(3 * m)
    frozen = trial_stresses(ns, n=3 * m, seed=seed + 100)
    (G, h, _), plane = substitute_cones(*return_cones(law, ones, ones), frozen)
    k = h.shape[1]
    sub = (args[0], args[1], G.reshape(m, 3, k, ns), h.reshape(m, 3, k), G.reshape(m, 3, k, ns))
    half = (plane.G.reshape(m, 3, 1, ns), plane.h.reshape(m, 3, 1))
    return law, trial, sub, half, frozen, (G, h, plane)


def _in_substitute(sigma, G, h, plane, tol):
    s = h - np.einsum("nkj,nj->nk", G, sigma)
    cone = np.linalg.norm(s[:, 1:], axis=1) <= s[:, 0] + tol
    return cone & (plane.h[:, 0] - np.einsum("nj,nj->n", plane.G[:, 0], sigma) >= -tol)


@pytest.mark.parametrize("name", ["mohr-coulomb", "drucker-prager"])
def test_substitute_cones_are_the_laws_own(name):
    """`newton.substitute_cones`, built from the return cones, is the set of `MaterialLaw.cones(...,
    sigma_frozen)` (Krabbenhoft's substitute with the true apex plane) that the conic backends solve."""
    law, _, _, _, frozen, (G, h, plane) = _substitute_problem(name, seed=11)
    n, ns = frozen.shape
    ones = np.ones(n)
    cones = law.cones(ones, ones, frozen)
    assert len(cones) == 2 and cones[1].dim == 1
    rng = np.random.default_rng(12)
    for _ in range(4):
        sigma = rng.normal(size=(n, ns)) * C
        laws = np.all(
            [(cn.slack(sigma)[:, 0] >= np.linalg.norm(cn.slack(sigma)[:, 1:], axis=1)) for cn in cones], axis=0
        )
        np.testing.assert_array_equal(_in_substitute(sigma, G, h, plane, 0.0), laws)
        assert 0.05 < laws.mean() < 0.95  # both inside and outside are sampled


@pytest.mark.parametrize("name", ["mohr-coulomb", "drucker-prager"])
def test_half_space_return_minimizes_the_element_energy_over_the_substitute(name):
    """`half_space`: the coupled return onto a cone ∩ half-space (associated flow on both) minimizes
    ½(σ−σ_tr)ᵀ(LINEAR_MASS ⊗ D⁻¹)(σ−σ_tr) over the set: admissible, and no admissible σ' lowers it to
    first order. Without the half-space the return lands in tension beyond the apex plane."""
    law, trial, sub, half, frozen, (G, h, plane) = _substitute_problem(name, seed=13)
    m, _, ns = trial.shape
    sigma, _, z, _ = return_map(trial, *sub, S=C, half_space=half)
    flat = sigma.reshape(-1, ns)
    assert np.all(_in_substitute(flat, G, h, plane, 1e-9 * C))
    assert np.count_nonzero(z[..., -1] > 1e-9) > 0.05 * 3 * m  # the plane is active at some nodes
    D = sub[0]
    metric = np.kron(LINEAR_MASS, np.linalg.inv(D))
    grad = np.einsum("ij,mj->mi", metric, (sigma - trial).reshape(m, -1))
    n = flat.shape[0]
    node_sets = (D, np.ones((1, 1)), G[:, None], h[:, None], G[:, None])
    node_half = (plane.G[:, None], plane.h[:, None])
    rng = np.random.default_rng(15)
    for _ in range(5):  # admissible σ': node-by-node returns (p = 1) of random stresses, checked admissible
        other = return_map(rng.normal(size=(n, 1, ns)) * 3 * C, *node_sets, S=C, half_space=node_half, tangent=False)[
            0
        ][:, 0]
        assert np.all(_in_substitute(other, G, h, plane, 1e-9 * C))
        slope = np.einsum("mi,mi->m", grad, other.reshape(m, -1) - sigma.reshape(m, -1))
        assert np.all(slope >= -1e-9 * np.abs(grad).max() * C)
    no_plane = return_map(trial, *sub, S=C)[0].reshape(-1, ns)
    assert not np.all(_in_substitute(no_plane, G, h, plane, 1e-6 * C))
