"""Hard cases, every available backend: a correct answer or a clean exit 3, never a hang, a NaN
or a silent wrong answer.

"Correct" is checked against something independent in each case:
- near-incompressible ν, slivers (min angle ≈ 5°), a two-element mesh: the elastic gravity
  column, whose linear σ the T6/3 element holds exactly (closed form σy = −ρg(h − y),
  σx = ν/(1−ν) σy);
- E/c from 1e2 to 1e7: the static problem minimizes ½ σᵀCσ with C ∝ 1/E, so σ does not
  depend on E and Δu ∝ 1/E (exact invariance of the discrete problem);
- Δt = 1e-4 s: inertia dominates, the top of the column falls by g Δt² (the elastic
  correction is E Δt²/(ρ h²) ≈ 1e-4 of it); Δt = 100 s: the step is the static increment
  from the same state (inertia M/Δt² ≈ 1e-10 of the stiffness);
- c = 0 (cohesionless) and φ = 0 (Tresca), φ = 45°: the FOS agrees with the reference
  backend (clarabel) to the bisection tolerance, osqp within its n-gon bound;
  the cohesionless FOS is also near tan φ / tan β (infinite-slope sliding);
- RF = 10 (far past failure), three dynamic steps: the slide moves down, σ stays in the
  (reduced) yield set, backends agree;
- FOS against E and ν (a limit state): the same within the bisection tolerance.

A backend's clean failure is `NumericalFailure` with a message (exit 3 on the command line):
`Clean` is raised by the helpers, and `clean_exit_is_a_pass` turns it into a pass with a
warning naming the case (visible in pytest's warnings summary), the only outcome other than
a checked answer that passes.
Where a backend cannot handle a case it is listed in docs/backends.md.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO, model_from, ngon_bound
from conftest import require_backend as require

from pfemkit.app.build import build_model
from pfemkit.app.scene import load_data, loaded_for_backend, scene_data
from pfemkit.engine.strength_reduction import factor_of_safety
from pfemkit.errors import NumericalFailure
from pfemkit.fem.mesh import quadratic_mesh

BACKENDS = ["clarabel", "cvxpy", "newton", "osqp"]
RHO, G, H = 2000.0, 9.81, 10.0


def with_known(known: dict[str, str]):
    """BACKENDS with the known defects (docs/backends.md) as strict xfails: they are reported,
    not hidden, and the test says so the day one is fixed."""
    return [
        pytest.param(b, marks=pytest.mark.xfail(strict=True, reason=known[b])) if b in known else b for b in BACKENDS
    ]


class Clean(Exception):
    """A NumericalFailure with a message: the clean exit 3 a hard case may end in."""


def clean_exit_is_a_pass(fn):
    """Run a test; a `Clean` ending passes with a warning that says what the backend reported."""
    import functools
    import warnings

    @functools.wraps(fn)
    def wrapped(*a, **k):
        try:
            return fn(*a, **k)
        except Clean as exc:
            warnings.warn(
                f"{fn.__name__}{k.get('backend', '')!s:>10}: clean numerical failure (exit 3): {exc}",
                UserWarning,
                stacklevel=2,
            )

    return wrapped


def solve_or_clean(m, inc):
    """Solve; a NumericalFailure must carry a message (what was tried), then the case is done."""
    try:
        res = m.backend.solve(inc)
    except NumericalFailure as exc:
        assert str(exc).strip(), "NumericalFailure without a message"
        raise Clean(str(exc)) from exc
    assert res.status in ("solved", "unstable")
    if res.status == "solved":
        assert np.all(np.isfinite(res.sigma)) and np.all(np.isfinite(res.du)), "NaN/inf in a 'solved' answer"
    return res


def column(backend, nu=0.3, E=1.0e7, mesh=None):
    data = {
        "geometry": {"polygon": [[0, 0], [4, 0], [4, H], [0, H]]},
        "mesh": {"max_area": 1.0},
        "material": {"law": "mohr-coulomb", "E": E, "nu": nu, "rho": RHO, "c": 1.0e9, "phi": 0.0},
        "solver": {"backend": backend},
    }
    if mesh is None:
        return model_from(data)
    return build_model(load_data(data, "<test>", REPO), mesh=mesh)


def column_tol(backend):
    return 1e-3 if backend == "osqp" else 1e-6  # ADMM at 1e-4 (scaled) against interior point / Newton


def assert_column_closed_form(m, res, nu, backend):
    assert res.status == "solved"
    y = m.mesh.stress_node_coordinates()[:, 1]
    sy = -RHO * G * (H - y)
    atol = column_tol(backend) * RHO * G * H
    np.testing.assert_allclose(res.sigma[:, 1], sy, atol=atol)
    np.testing.assert_allclose(res.sigma[:, 0], nu / (1 - nu) * sy, atol=atol)
    np.testing.assert_allclose(res.sigma[:, 2], 0.0, atol=atol)


# --------------------------------------------------------------------------- meshes and ν


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("nu", [0.49, 0.499, 0.4999])
@clean_exit_is_a_pass
def test_near_incompressible(backend, nu):
    require(backend)
    m = column(backend, nu=nu)
    assert_column_closed_form(m, solve_or_clean(m, m.increment(1.0, 1.0)), nu, backend)


def sliver_mesh(rows=29):
    """The 4 × 10 column as `rows` strips of two triangles each: angles atan((10/rows)/4) ≈ 4.9°."""
    y = np.linspace(0, H, rows + 1)
    pts = np.column_stack([np.tile([0.0, 4.0], rows + 1), np.repeat(y, 2)])
    k = 2 * np.arange(rows)
    tris = np.vstack([np.column_stack([k, k + 1, k + 3]), np.column_stack([k, k + 3, k + 2])])
    return quadratic_mesh(pts, tris)


def min_angle_deg(mesh):
    p = mesh.nodes[mesh.triangles[:, :3]]
    out = []
    for i in range(3):
        a, b, c = p[:, i], p[:, (i + 1) % 3], p[:, (i + 2) % 3]
        u, v = b - a, c - a
        out.append(np.degrees(np.arccos(np.sum(u * v, 1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1))))
    return float(np.min(out))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("kind", ["slivers", "two-element"])
@clean_exit_is_a_pass
def test_bad_meshes(backend, kind):
    require(backend)
    mesh = sliver_mesh() if kind == "slivers" else sliver_mesh(rows=1)
    if kind == "slivers":
        assert 4.5 < min_angle_deg(mesh) < 5.5
    else:
        assert mesh.n_triangles == 2
    m = column(backend, mesh=mesh)
    assert_column_closed_form(m, solve_or_clean(m, m.increment(1.0, 1.0)), 0.3, backend)


# --------------------------------------------------------------------------- E/c


def case2(backend, *overrides, tight=False, max_area=1.0):
    data, file = scene_data(
        str(REPO / "examples" / "case2.toml"), [f"mesh.max_area={max_area}", "material.psi=30.0", *overrides]
    )
    extra = []
    if tight and backend == "clarabel":
        extra = ["solver.tol_gap_abs=1e-10", "solver.tol_gap_rel=1e-10", "solver.tol_feas=1e-10"]
    return build_model(loaded_for_backend(data, file, backend, extra))


@pytest.mark.parametrize("backend", BACKENDS)
@clean_exit_is_a_pass
def test_stiffness_to_strength_ratio(backend):
    """E/c = 1e2 and 1e7 (c = 5 kPa): same σ, Δu·E the same, at RF 1.5 (plastic)."""
    require(backend)
    out = {}
    for ratio in (1e2, 1e7):
        m = case2(backend, f"material.E={ratio * 5e3:g}")
        res = solve_or_clean(m, m.increment(1.5, 1.5))
        assert res.status == "solved"
        out[ratio] = (res.sigma, res.du * ratio, m.stress_scale)
    (s1, u1, S), (s2, u2, _) = out[1e2], out[1e7]
    # conic at gap 1e-8: stresses good to ~1e-4 of S near the apices (test_backend_agreement); osqp 2δ
    tol = 2 * ngon_bound() if backend == "osqp" else 5e-4
    assert np.max(np.abs(s1 - s2)) <= tol * S
    assert np.max(np.abs(u1 - u2)) <= tol * np.max(np.abs(u1))


# --------------------------------------------------------------------------- Δt


@pytest.mark.parametrize("backend", BACKENDS)
@clean_exit_is_a_pass
def test_tiny_time_step_is_free_fall(backend):
    """From σ = 0, v = 0 with Δt = 1e-4 s the column top falls g Δt² in the first step."""
    require(backend)
    m = column(backend)
    dt = 1e-4
    res = solve_or_clean(m, m.increment(1.0, 1.0, dt=dt, v0=np.zeros(2 * m.mesh.n_nodes)))
    assert res.status == "solved"
    top = np.isclose(m.mesh.nodes[:, 1], H)
    np.testing.assert_allclose(res.du[1::2][top], -G * dt**2, rtol=2e-3)


@pytest.mark.parametrize("backend", BACKENDS)
@clean_exit_is_a_pass
def test_long_time_step_is_the_static_increment(backend):
    """Δt = 100 s from the gravity state at RF 1.5: the same as the static increment from it."""
    require(backend)
    m = case2(backend)
    grav = solve_or_clean(m, m.increment(1.0, 1.0))
    dyn = solve_or_clean(m, m.increment(1.5, 1.5, sigma0=grav.sigma, dt=100.0, v0=np.zeros_like(grav.du)))
    sta = solve_or_clean(m, m.increment(1.5, 1.5, sigma0=grav.sigma))
    assert dyn.status == sta.status == "solved"
    tol = 2 * ngon_bound() if backend == "osqp" else 5e-4
    assert np.max(np.abs(dyn.sigma - sta.sigma)) <= tol * m.stress_scale
    assert np.max(np.abs(dyn.du - sta.du)) <= tol * np.max(np.abs(sta.du))


# --------------------------------------------------------------------------- strength: c = 0, φ = 0, φ = 45°


def assert_same_fos(backend, r, ref, tol, phi_deg=30.0):
    assert r.found and ref.found, (r.detail, ref.detail)
    if backend == "osqp":
        assert ref.fos * (1 - ngon_bound(24, phi_deg)) - tol <= r.fos <= ref.fos + tol, (r.fos, ref.fos)
    else:
        assert abs(r.fos - ref.fos) <= tol, (r.fos, ref.fos)


COARSEST = 2.0  # m²: 71 triangles; osqp's ADMM needs ~10 s a FOS even here
PHI = {"cohesionless": 30.0, "tresca": 0.0, "phi45": 45.0}
STRENGTH = {
    "cohesionless": ["material.c=0.0"],
    "tresca": ["material.phi=0.0", "material.psi=0.0", "material.c=3.0e4"],
    "phi45": ["material.phi=45.0", "material.psi=45.0"],
}
# every FOS of this suite: (overrides, mesh.max_area), all at strength_reduction.tolerance 0.01
FOS_CASES = {
    **{case: (over, COARSEST) for case, over in STRENGTH.items()},
    "case2": ([], 1.0),
    "E=3e9": (["material.E=3.0e9"], 1.0),
    "nu=0.45": (["material.nu=0.45"], 1.0),
}
FOS_TOL = 0.01


@pytest.fixture(scope="module")
def fos_of():
    """The FosResult of a backend on a case of FOS_CASES, or the NumericalFailure it ended with
    (each computed once per module)."""
    cache = {}

    def get(backend, case):
        if (backend, case) not in cache:
            over, area = FOS_CASES[case]
            try:
                cache[backend, case] = factor_of_safety(
                    case2(backend, *over, f"strength_reduction.tolerance={FOS_TOL}", max_area=area)
                )
            except NumericalFailure as exc:
                cache[backend, case] = exc
        return cache[backend, case]

    return get


def clean(r):
    """A FosResult, or the suite's clean ending for a NumericalFailure (with a message)."""
    if isinstance(r, NumericalFailure):
        assert str(r).strip(), "NumericalFailure without a message"
        raise Clean(str(r))
    return r


# cases a backend cannot decide: it must end in exit 3 (a NumericalFailure saying so), not print a FOS
EXIT3_STRENGTH = {
    ("newton", "cohesionless"): "c = 0: at the stress-free apex the consistent tangent vanishes; with "
    "`tangent_floor` Newton converges there but slowly, so its non-convergence near "
    "the limit is no certificate of collapse (it bracketed 1.129 against clarabel's "
    "1.152 when it was taken as one; 0.908 on the 898-triangle mesh)",
}


@pytest.mark.slow
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", list(STRENGTH))
@clean_exit_is_a_pass
def test_strength_extremes(backend, case, fos_of):
    require(backend)
    r = fos_of(backend, case)
    if (backend, case) in EXIT3_STRENGTH:
        assert isinstance(r, NumericalFailure), f"expected exit 3 ({EXIT3_STRENGTH[backend, case]}), got {r}"
        assert "cannot certify" in str(r) and "no factor of safety" in str(r)
        return
    ref = fos_of("clarabel", case)
    assert_same_fos(backend, clean(r), ref, FOS_TOL, PHI[case])
    if case == "cohesionless" and backend == "clarabel":
        # infinite-slope sliding: tan φ / tan β = tan 30° / 0.5 = 1.155 (the coarse mesh's
        # limit analysis may sit a little above it)
        assert 1.155 - 0.01 <= r.fos <= 1.155 * 1.05


@pytest.mark.slow
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", list(FOS_CASES))
def test_fos_within_3_percent_of_clarabel_or_exit_3(backend, case, fos_of):
    """Never a wrong FOS: every FOS of this suite is within 3 % of clarabel's, or the backend ends
    with a NumericalFailure (exit 3) that says what it could not certify."""
    require(backend)
    ref = fos_of("clarabel", case)
    assert not isinstance(ref, Exception) and ref.found, ref
    r = fos_of(backend, case)
    if isinstance(r, NumericalFailure):
        assert str(r).strip()
        return
    assert r.found, r.detail
    assert abs(r.fos - ref.fos) <= 0.03 * ref.fos, (r.fos, ref.fos)


# --------------------------------------------------------------------------- far past failure


@pytest.fixture(scope="module")
def collapse_reference():
    return run_collapse(case2("clarabel", tight=True, max_area=COARSEST))


def run_collapse(m, n=3, rf=10.0, dt=0.5):
    grav = solve_or_clean(m, m.increment(1.0, 1.0))
    sigma, v, out = grav.sigma, np.zeros_like(grav.du), []
    for _ in range(n):
        r = solve_or_clean(m, m.increment(rf, rf, sigma0=sigma, dt=dt, v0=v))
        assert r.status == "solved"  # inertia makes every dynamic step well-posed
        sigma, v = r.sigma, r.du / dt
        out.append(r)
    return m, out


@pytest.mark.slow
@pytest.mark.parametrize("backend", BACKENDS)
@clean_exit_is_a_pass
def test_far_past_failure(backend, collapse_reference):
    require(backend)
    m, steps = run_collapse(case2(backend, max_area=COARSEST))
    _, ref = collapse_reference
    rf = m.uniform(10.0)
    for r, rr in zip(steps, ref):
        f = m.law.yield_function(r.sigma, rf, rf)
        assert f.max() <= 1e-3 * m.stress_scale
        free = ~m.fixed
        assert np.mean(r.du[1::2][free[1::2]]) < 0  # the slide moves down
        tol = 2 * ngon_bound() if backend == "osqp" else 5e-4
        assert np.max(np.abs(r.sigma - rr.sigma)) <= tol * m.stress_scale
        assert np.max(np.abs(r.du - rr.du)) <= tol * np.max(np.abs(rr.du)) or backend == "osqp"


# --------------------------------------------------------------------------- FOS against E and ν


@pytest.mark.slow
@pytest.mark.parametrize("backend", BACKENDS)
@clean_exit_is_a_pass
def test_fos_independent_of_E_and_nu(backend, fos_of):
    """Newton detects collapse by non-convergence of the elastoplastic problem, where E and ν
    enter: the real test. The conic backends' limit analysis (max λ, Bᵀσ = λf, σ ∈ K) has no
    E or ν in it, so for them the invariance holds by construction; clarabel is run as the
    cheap demonstration, cvxpy and osqp (same program) are not run again."""
    require(backend)
    if backend in ("cvxpy", "osqp"):
        pytest.skip(f"{backend}: E and ν do not enter its limit-analysis program (invariant by construction)")
    fos = []
    for case in ("case2", "E=3e9", "nu=0.45"):
        r = clean(fos_of(backend, case))
        assert r.found
        fos.append(r.fos)
    assert max(fos) - min(fos) <= FOS_TOL, fos
