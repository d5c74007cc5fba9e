"""Every available solver backend solves the same discrete problem: same σ and Δu, same FOS.

The reference is clarabel at a tight tolerance (1e-10). The conic backends (clarabel,
cvxpy) are run at the same tight tolerance and Newton at its default (residual 1e-8), so
they must agree to 1e-5 of the stress scale / of max |Δu| (measured: about 2e-6). At the
default 1e-8 gap Clarabel's stresses are only good to about 1e-4 of the stress scale
near the cone apices (stress-free surface), which is why the reference is tightened.

Non-associated (ψ = 0): the conic reference iterates its associated substitutes to a
relative stress change of 1e-6 (default 2e-3, whose error is larger than the change: the
fixed-point iteration contracts slowly); Newton returns along the plastic potential and
must agree to the same 1e-5. Dynamic steps carry σ from step to step, so the allowance is
1e-5 per step, and Δu is measured against the largest |Δu| of the steps. Two ψ = 0 steps past
failure check the apex: without the true apex plane in the substitutes (mohr_coulomb.py) Newton
and clarabel differed there by 4e-3 of the stress scale.

osqp solves a different problem (inscribed 24-gons, ADMM at 1e-4), with the n-gon bound
δ = 1 − r, r = min(cos(π/n), tan φ'/tan φ), sin φ' = cos(π/n) sin φ (the polygon contains that
Mohr–Coulomb disc with c cos(π/n); 1.15 % for n = 24, φ = 30°) on strength and FOS. Its associated static stresses
and displacements lie within 2δ of the reference (the factor 2: a stress that cannot reach
the disc is carried by a neighbour) and its FOS in [FOS·(1 − δ) − tol, FOS + tol]. In the
non-associated and dynamic problems its stresses differ by more than 2δ (measured 2.8 % and
1.5 % of the stress scale at n = 24, 1.1 % and 0.55 % at n = 96 with ADMM at 1e-6: see
docs/backends.md), so there the test checks what is guaranteed — σ inside the true yield
set, equilibrium — and that the difference shrinks as n grows, not a bound it does not have.
Elastic answers do not see the polygon: there every backend meets the closed form of the
gravity column.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO, ngon_bound
from conftest import require_backend as require

from pfemkit.app.build import build_model
from pfemkit.app.scene import loaded_for_backend, scene_data
from pfemkit.engine.strength_reduction import factor_of_safety

BACKENDS = ["clarabel", "cvxpy", "newton", "osqp"]
TIGHT = {
    "clarabel": ["solver.tol_gap_abs=1e-10", "solver.tol_gap_rel=1e-10", "solver.tol_feas=1e-10"],
    "cvxpy": ["solver.solver_options={tol_gap_abs = 1e-10, tol_gap_rel = 1e-10, tol_feas = 1e-10}"],
    "newton": [],
    "osqp": [],
}
TIGHT["clarabel"] += ["solver.nonassociated_tol=1e-6", "solver.nonassociated_max_iter=200"]
TIGHT["cvxpy"] += ["solver.nonassociated_tol=1e-6", "solver.nonassociated_max_iter=200"]
FINER_OSQP = ["solver.n_sides=96", "solver.eps_abs=1e-6", "solver.eps_rel=1e-6"]
CONIC_TOL = 1e-5


def model(backend: str, overrides=(), scene="case2.toml", tight=True, extra=()):
    data, file = scene_data(str(REPO / "examples" / scene), ["mesh.max_area=1.0", *overrides])
    return build_model(loaded_for_backend(data, file, backend, (TIGHT[backend] if tight else []) + list(extra)))


def inside_and_balanced(m, sigma, rf, static=True, allowance=1e-3):
    """σ in the true (disc) yield set to `allowance` of the stress scale (ADMM tolerance; plus the
    non-associated iteration tolerance, by which a frozen-stress substitute cone misses the true
    surface), and Bᵀσ = f on the free dofs."""
    f = m.law.yield_function(sigma, m.uniform(rf), m.uniform(rf))
    assert f.max() <= allowance * m.stress_scale, f"yield violation {f.max() / m.stress_scale:.2e} of the stress scale"
    if static:
        free = ~m.fixed
        r = (m.ops.B.T @ sigma.ravel() - m.ops.f)[free]
        assert np.linalg.norm(r) <= 1e-5 * np.linalg.norm(m.ops.f[free])


def stress_error(m, sigma, ref_sigma) -> float:
    return float(np.max(np.abs(sigma - ref_sigma)) / m.stress_scale)


def allowed(backend: str) -> float:
    return 2 * ngon_bound() if backend == "osqp" else CONIC_TOL


def assert_same(backend, m, sigma, du, ref_sigma, ref_du):
    ds = np.max(np.abs(sigma - ref_sigma)) / m.stress_scale
    dd = np.max(np.abs(du - ref_du)) / np.max(np.abs(ref_du))
    tol = allowed(backend)
    assert ds <= tol and dd <= tol, f"{backend}: max|Δσ|/S = {ds:.2e}, max|Δu|/max|u| = {dd:.2e} (allowed {tol:.1e})"


# --------------------------------------------------------------------------- elastic: closed form


@pytest.mark.parametrize("backend", BACKENDS)
def test_elastic_column_closed_form(backend, column_data):
    require(backend)
    from conftest import model_from

    column_data["solver"] = {"backend": backend}
    m = model_from(column_data)
    res = m.backend.solve(m.increment(1.0, 1.0))
    assert res.status == "solved"
    y = m.mesh.stress_node_coordinates()[:, 1]
    rho, g, h, nu = 2000.0, 9.81, 10.0, 0.3
    sy = -rho * g * (h - y)
    # osqp stops at its ADMM tolerance (1e-4 in scaled units); the others at 1e-8 or better
    tol = 1e-3 if backend == "osqp" else 1e-6
    scale = rho * g * h
    np.testing.assert_allclose(res.sigma[:, 1], sy, atol=tol * scale)
    np.testing.assert_allclose(res.sigma[:, 0], nu / (1 - nu) * sy, atol=tol * scale)


# --------------------------------------------------------------------------- plastic static


@pytest.fixture(scope="module")
def static_reference():
    out = {}
    for psi in (30.0, 0.0):
        for rf in (1.0, 1.5):
            m = model("clarabel", [f"material.psi={psi}"])
            out[psi, rf] = m.backend.solve(m.increment(rf, rf))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("rf", [1.0, 1.5])
def test_plastic_static_associated(backend, rf, static_reference):
    """Case 2 (coarse), ψ = φ: the gravity balance (RF 1: plastic at the toe and the apex-stressed
    surface) and a reduced strength (RF 1.5: a large plastic zone, FOS about 2.0)."""
    require(backend)
    m = model(backend, ["material.psi=30.0"])
    res = m.backend.solve(m.increment(rf, rf))
    ref = static_reference[30.0, rf]
    assert res.status == ref.status == "solved"
    assert_same(backend, m, res.sigma, res.du, ref.sigma, ref.du)


@pytest.mark.slow
@pytest.mark.parametrize("backend", BACKENDS)
def test_plastic_static_nonassociated(backend, static_reference):
    """ψ = 0: the conic backends iterate associated substitutes to a relative stress change of
    2e-3 (`nonassociated_tol`), Newton returns along the plastic potential directly; they agree
    to that iteration tolerance (osqp: plus its n-gon bound)."""
    require(backend)
    m = model(backend, ["material.psi=0.0"])
    res = m.backend.solve(m.increment(1.5, 1.5))
    ref = static_reference[0.0, 1.5]
    assert res.status == ref.status == "solved"
    if backend != "osqp":
        assert_same(backend, m, res.sigma, res.du, ref.sigma, ref.du)
        return
    inside_and_balanced(m, res.sigma, 1.5, allowance=1e-3 + m.backend.settings.nonassociated_tol)
    fine = model("osqp", ["material.psi=0.0"], extra=FINER_OSQP)
    res96 = fine.backend.solve(fine.increment(1.5, 1.5))
    assert stress_error(m, res96.sigma, ref.sigma) < stress_error(m, res.sigma, ref.sigma)


# --------------------------------------------------------------------------- dynamic steps


def steps(m, n=3, rf=1.5, dt=0.5, sigma0=None):
    if sigma0 is None:
        grav = m.backend.solve(m.increment(1.0, 1.0))
        assert grav.status == "solved"
        sigma0 = grav.sigma
    sigma, v, out = sigma0, np.zeros(m.ops.f.size), []
    for _ in range(n):
        r = m.backend.solve(m.increment(rf, rf, sigma0=sigma, dt=dt, v0=v))
        assert r.status == "solved"
        sigma, v = r.sigma, r.du / dt
        out.append((r.sigma, r.du))
    return out


@pytest.fixture(scope="module")
def steps_reference():
    return steps(model("clarabel", ["material.psi=30.0"]))


@pytest.mark.slow
@pytest.mark.parametrize("backend", BACKENDS)
def test_dynamic_steps(backend, steps_reference):
    """Three backward-Euler steps of Δt = 0.5 s at RF 1.5 from the gravity balance (fixed mesh)."""
    require(backend)
    m = model(backend, ["material.psi=30.0"])
    got = steps(m)
    u_scale = max(np.max(np.abs(rdu)) for _, rdu in steps_reference)
    if backend == "osqp":
        fine = steps(model("osqp", ["material.psi=30.0"], extra=FINER_OSQP))
        for (s, _), (s96, _), (rs, _) in zip(got, fine, steps_reference):
            inside_and_balanced(m, s, 1.5, static=False)
            assert stress_error(m, s96, rs) < stress_error(m, s, rs)
        return
    for k, ((s, du), (rs, rdu)) in enumerate(zip(got, steps_reference)):
        ds, dd = stress_error(m, s, rs), float(np.max(np.abs(du - rdu)) / u_scale)
        tol = CONIC_TOL * (k + 1)
        assert ds <= tol and dd <= tol, (
            f"{backend} step {k + 1}: max|Δσ|/S = {ds:.2e}, max|Δu| = {dd:.2e} (allowed {tol:.0e})"
        )


# --------------------------------------------------------------------------- factor of safety


@pytest.fixture(scope="module")
def fos_reference():
    return factor_of_safety(model("clarabel", ["material.psi=30.0"], tight=False))


@pytest.mark.slow
@pytest.mark.parametrize("backend", BACKENDS)
def test_fos_within_bisection_tolerance(backend, fos_reference):
    require(backend)
    m = model(backend, ["material.psi=30.0"], tight=False)
    r = factor_of_safety(m)
    tol = m.config.strength_reduction.tolerance
    ref = fos_reference.fos
    assert r.found and fos_reference.found
    if backend == "osqp":
        assert ref * (1 - ngon_bound()) - tol <= r.fos <= ref + tol, (r.fos, ref)
    else:
        assert abs(r.fos - ref) <= tol, (r.fos, ref)


@pytest.fixture(scope="module")
def nonassociated_steps_reference():
    # one gravity state for all (a static non-associated iteration at 1e-6 need not settle)
    m = model("clarabel", ["material.psi=0.0"], tight=False)
    sigma0 = m.backend.solve(m.increment(1.0, 1.0)).sigma
    return sigma0, steps(model("clarabel", ["material.psi=0.0"]), n=2, rf=2.5, sigma0=sigma0)


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["cvxpy", "newton"])
def test_dynamic_steps_nonassociated(backend, nonassociated_steps_reference):
    """ψ = 0 past failure (RF 2.5): the slope flows and surface stress nodes reach the cone apex,
    where the conic substitutes need the true apex plane to stop tension as Newton's return
    does (without it they differed by 3 % of the stress scale there)."""
    require(backend)
    m = model(backend, ["material.psi=0.0"])
    sigma0, ref = nonassociated_steps_reference
    got = steps(m, n=2, rf=2.5, sigma0=sigma0)
    u_scale = max(np.max(np.abs(rdu)) for _, rdu in ref)
    for k, ((s, du), (rs, rdu)) in enumerate(zip(got, ref)):
        ds, dd = stress_error(m, s, rs), float(np.max(np.abs(du - rdu)) / u_scale)
        tol = CONIC_TOL * (k + 1)
        assert ds <= tol and dd <= tol, (
            f"{backend} step {k + 1}: max|Δσ|/S = {ds:.2e}, max|Δu| = {dd:.2e} (allowed {tol:.0e})"
        )
    f = m.law.yield_function(got[-1][0], m.uniform(2.5), m.uniform(2.5))
    assert f.max() <= 1e-5 * m.stress_scale
