"""The Newton backend solves the conic backend's discrete problem: same σ and Δu to solver
tolerance (elastic, plastic static, two dynamic steps, associated and ψ = 0), and the FOS
by non-convergence agrees with clarabel's load-multiplier FOS."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import model_from

from pfemkit.app.build import build_model
from pfemkit.app.scene import load_scene
from pfemkit.engine.strength_reduction import factor_of_safety
from pfemkit.errors import NumericalFailure

CASE2 = Path(__file__).resolve().parents[2] / "examples" / "case2.toml"
COARSE = ["mesh.max_area=1.0"]
# clarabel well below the comparison tolerance, so that the difference is Newton's own
TIGHT = [
    "solver.tol_gap_abs=1e-10",
    "solver.tol_gap_rel=1e-10",
    "solver.tol_feas=1e-10",
    "solver.nonassociated_tol=1e-6",
    "solver.nonassociated_max_iter=300",
]
TOL = 1e-5  # relative to the largest |σ| and |Δu|


def pair(psi, law="mohr-coulomb", extra=()):
    common = COARSE + [f"material.psi={psi}", f"material.law={law}", *extra]
    conic = build_model(load_scene(CASE2, common + TIGHT))
    newton = build_model(load_scene(CASE2, common + ["solver.backend=newton"]), mesh=conic.mesh)
    return conic, newton


def assert_same(rc, rn):
    assert rc.status == rn.status == "solved"
    np.testing.assert_allclose(rn.sigma, rc.sigma, rtol=0, atol=TOL * np.abs(rc.sigma).max())
    np.testing.assert_allclose(rn.du, rc.du, rtol=0, atol=TOL * np.abs(rc.du).max())


@pytest.mark.parametrize("law", ["mohr-coulomb", "drucker-prager"])
def test_elastic_column(column_data, law):
    column_data["material"]["law"] = law
    column_data["solver"] = {"backend": "newton"}
    model = model_from(column_data)
    result = model.backend.solve(model.increment(1.0, 1.0))
    assert result.status == "solved"
    rho, g, h, nu = 2000.0, 9.81, 10.0, 0.3
    y = model.mesh.stress_node_coordinates()[:, 1]
    sy = -rho * g * (h - y)
    scale = rho * g * h
    np.testing.assert_allclose(result.sigma[:, 1], sy, rtol=0, atol=1e-6 * scale)
    np.testing.assert_allclose(result.sigma[:, 0], nu / (1 - nu) * sy, rtol=0, atol=1e-6 * scale)
    np.testing.assert_allclose(result.sigma[:, 2], 0.0, atol=1e-6 * scale)


def test_elastic_equals_clarabel():
    conic, newton = pair(30.0, extra=["material.c=1e9"])
    rc = conic.backend.solve(conic.increment(1.0, 1.0))
    rn = newton.backend.solve(newton.increment(1.0, 1.0))
    assert rn.info["newton_iterations"] <= 2
    np.testing.assert_allclose(rn.sigma, rc.sigma, rtol=0, atol=1e-8 * np.abs(rc.sigma).max())
    np.testing.assert_allclose(rn.du, rc.du, rtol=0, atol=1e-8 * np.abs(rc.du).max())


@pytest.mark.slow
@pytest.mark.parametrize("law", ["mohr-coulomb", "drucker-prager"])
@pytest.mark.parametrize("psi", [30.0, 0.0])
def test_plastic_static_equals_clarabel(law, psi):
    conic, newton = pair(psi, law)
    rc = conic.backend.solve(conic.increment(1.8, 1.8))
    rn = newton.backend.solve(newton.increment(1.8, 1.8))
    assert rn.info["plastic_nodes"] > 0.2 * newton.n_stress_nodes
    assert_same(rc, rn)
    # the node-by-node return solves another (stress-node-lumped) problem
    lumped = build_model(
        load_scene(
            CASE2, COARSE + [f"material.psi={psi}", f"material.law={law}", "solver.backend=newton", "solver.local=node"]
        ),
        mesh=conic.mesh,
    )
    rl = lumped.backend.solve(lumped.increment(1.8, 1.8))
    assert np.abs(rl.sigma - rc.sigma).max() > 100 * TOL * np.abs(rc.sigma).max()


@pytest.mark.slow
@pytest.mark.parametrize("psi", [30.0, 0.0])
def test_two_dynamic_steps_equal_clarabel(psi):
    conic, newton = pair(psi)
    rf, dt = 2.3, 0.5  # above the FOS (about 2.0): the slope moves
    gravity = conic.backend.solve(conic.increment(1.0, 1.0))
    sigma, v = gravity.sigma, np.zeros(conic.ops.f.size)
    for _ in range(2):  # both start each step from clarabel's state
        rc = conic.backend.solve(conic.increment(rf, rf, sigma0=sigma, dt=dt, v0=v))
        rn = newton.backend.solve(newton.increment(rf, rf, sigma0=sigma, dt=dt, v0=v))
        # clarabel's ψ = 0 substitute cone is clipped at the apex and can leave K there (then the
        # two differ by design): check that this comparison is not such a case
        ones = np.ones(conic.n_stress_nodes)
        assert np.all(conic.law.yield_function(rc.sigma, rf * ones, rf * ones) <= 1e-4 * 5e3)
        assert_same(rc, rn)
        sigma, v = rc.sigma, rc.du / dt
    assert np.abs(v).max() > 1e-3  # the slope moves: plastic flow, not an elastic step


@pytest.mark.slow
def test_fos_equals_clarabel():
    conic, newton = pair(30.0)
    fc = factor_of_safety(conic)
    fn = factor_of_safety(newton)
    assert fc.found and fn.found
    assert abs(fn.fos - fc.fos) <= 0.02 * fc.fos
    assert all("converged" in t["detail"] for t in fn.trials if t["stable"])


def first_weakened_step(extra=(), max_area=0.32):
    """Case 2's first dynamic step at RF 1.953 (437 triangles) from the gravity state."""
    m = build_model(load_scene(CASE2, ["solver.backend=newton", f"mesh.max_area={max_area}", *extra]))
    g = m.backend.solve(m.increment(1.0, 1.0))
    return m, m.increment(1.953, 1.953, sigma0=g.sigma, dt=0.5, v0=np.zeros(2 * m.mesh.n_nodes))


@pytest.mark.slow
def test_a_dynamic_direct_attempt_runs_past_direct_max_iter():
    """The first weakened step converges directly in more than `direct_max_iter` = 20 iterations
    (its residual keeps falling); cut at 20 (dynamic_max_iter = 20) it needs a fallback (the
    substitute path by default; with the direct path only, a continuation, the strength path
    first for a dynamic increment) and costs more iterations for the same answer.

    At max_area 0.31 (453 triangles): whether the strength continuation gets through or the
    flow-rule one takes over depends on the mesh (measured, before the canonical meshing frame:
    strength at 0.32 and 0.34, flow-rule at 0.30, 0.31 and 0.33; after it: strength at 0.31,
    flow-rule at 0.30, 0.32, 0.33 and 0.34), and this test is about the strength path."""
    m, inc = first_weakened_step(max_area=0.31)
    direct = m.backend.solve(inc)
    assert direct.status == "solved" and "substeps" not in direct.info["detail"]
    assert "substitute" not in direct.info["detail"]
    assert m.backend.settings.direct_max_iter < direct.iterations <= m.backend.settings.dynamic_max_iter
    for mode, fallback in (("auto", "substitute passes"), ("direct", "strength substeps")):
        m20, inc20 = first_weakened_step(
            ["solver.dynamic_max_iter=20", f"solver.dynamic_nonassociated={mode}"], max_area=0.31
        )
        cut = m20.backend.solve(inc20)
        assert cut.status == "solved" and fallback in cut.info["detail"]
        assert cut.iterations > direct.iterations
        np.testing.assert_allclose(cut.du, direct.du, atol=1e-6 * np.abs(direct.du).max())


@pytest.mark.slow
def test_diverging_continuation_substeps_stop_early_with_the_same_answer(monkeypatch):
    """The first weakened step through the flow-rule continuation (after a direct attempt cut at
    20 iterations; `solve` itself tries the strength path first on dynamic increments): substeps
    whose residual grows tenfold stop after 4 iterations, so the homotopy halves sooner: fewer
    iterations and the same σ and Δu (to 1e-9 of their maxima, far inside Newton's tolerance: the
    last substeps start from iterates that differ by round-off)."""
    import pfemkit_plugins.newton.backend as newton

    m, inc = first_weakened_step(["solver.max_iter=20"])

    def through_flow_rule():
        failed = m.backend._newton(inc, max_iter=20)
        assert failed.status != "solved"
        return m.backend._flow_continuation(inc, failed)

    fast = through_flow_rule()
    assert "flow-rule substeps" in fast.info["detail"]
    monkeypatch.setattr(newton, "DYNAMIC_ABORT_GROWTH", np.inf)  # never abort
    full = through_flow_rule()
    assert fast.status == full.status == "solved"
    assert fast.iterations < full.iterations
    np.testing.assert_allclose(fast.du, full.du, rtol=0, atol=1e-9 * np.abs(full.du).max())
    np.testing.assert_allclose(fast.sigma, full.sigma, rtol=0, atol=1e-9 * np.abs(full.sigma).max())


@pytest.mark.slow
def test_a_substitute_solve_equals_clarabels():
    """Newton on one associated substitute (`frozen`: Krabbenhoft's cone at σ̃ = σ₀ with the apex
    plane as a half-space of the return) solves the problem clarabel solves for that σ̃."""
    m, inc = first_weakened_step()
    conic = build_model(load_scene(CASE2, ["mesh.max_area=0.32", *TIGHT]), mesh=m.mesh)
    rc = conic.backend._solve_associated(inc, inc.sigma0)
    rn = m.backend._newton(inc, frozen=inc.sigma0, max_iter=100)
    assert rn.info["plastic_nodes"] > 0.1 * m.n_stress_nodes
    assert_same(rc, rn)


@pytest.mark.slow
def test_the_substitute_path_gives_the_direct_answer():
    """`dynamic_nonassociated = "substitute"`: passes over associated substitutes, then the direct
    Newton from their answer: the true non-associated answer to Newton's tolerance, as the direct
    path gives it (the passes alone stop at nonassociated_tol, a few 1e-3 of max|Δu| away)."""
    m, inc = first_weakened_step()
    direct = m.backend.solve(inc)
    ms, incs = first_weakened_step(["solver.dynamic_nonassociated=substitute"])
    sub = ms.backend.solve(incs)
    assert sub.status == "solved" and "substitute passes" in sub.info["detail"]
    assert sub.info["substitute_passes"] >= 2 and "polished" not in sub.info
    assert sub.iterations == sum(sub.info["substitute_iterations"]) + len(sub.info["residual_history"]) - 1
    np.testing.assert_allclose(sub.du, direct.du, rtol=0, atol=1e-6 * np.abs(direct.du).max())
    np.testing.assert_allclose(sub.sigma, direct.sigma, rtol=0, atol=1e-6 * np.abs(direct.sigma).max())


@pytest.mark.slow
def test_auto_takes_the_substitute_path_when_the_direct_attempt_fails():
    """'auto' (the default): a direct attempt cut short (dynamic_max_iter = 5) is followed by the
    substitute path, before any continuation, and ends at the direct answer."""
    m, inc = first_weakened_step()
    direct = m.backend.solve(inc)
    m5, inc5 = first_weakened_step(["solver.dynamic_max_iter=5"])
    r = m5.backend.solve(inc5)
    assert r.status == "solved" and "substitute passes" in r.info["detail"] and "substeps" not in r.info["detail"]
    np.testing.assert_allclose(r.du, direct.du, rtol=0, atol=1e-6 * np.abs(direct.du).max())
    with pytest.raises(NumericalFailure, match="substitute path"):
        off = first_weakened_step(
            [
                "solver.dynamic_max_iter=5",
                "solver.polish_max_iter=1",
                "solver.pass_max_iter=3",
                "solver.continuation=false",
            ]
        )
        off[0].backend.solve(off[1])


@pytest.mark.slow
def test_auto_starts_on_the_substitute_path_after_needing_it(monkeypatch):
    """'auto' says in its `backend_state` that the last increment needed the substitute path, and
    the next increment given that state starts there (same answer), until one settles in
    EASY_PASSES passes; then direct first again. The backend object itself keeps nothing: the same
    increment without the state starts direct again."""
    import pfemkit_plugins.newton.backend as newton

    m, inc = first_weakened_step(["solver.dynamic_max_iter=5"])
    first = m.backend.solve(inc)
    assert first.info["first_path"] == "auto" and "substitute passes" in first.info["detail"]
    assert first.backend_state[newton.SUBSTITUTE_FIRST]
    second = m.backend.solve(replace(inc, backend_state=first.backend_state))
    assert second.info["first_path"] == "substitute"
    assert second.iterations < first.iterations  # no direct attempt before the passes
    np.testing.assert_allclose(second.du, first.du, rtol=0, atol=1e-6 * np.abs(first.du).max())
    assert m.backend.solve(inc).info["first_path"] == "auto"  # no memory on the object
    monkeypatch.setattr(newton, "EASY_PASSES", 100)  # every increment counts as settled
    third = m.backend.solve(replace(inc, backend_state=second.backend_state))
    assert not third.backend_state[newton.SUBSTITUTE_FIRST]
    assert m.backend.solve(replace(inc, backend_state=third.backend_state)).info["first_path"] == "auto"
