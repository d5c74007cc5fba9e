"""The cvxpy backend (CLARABEL underneath) solves the clarabel backend's problem: same σ, Δu, λ."""

import numpy as np
import pytest

pytest.importorskip("cvxpy")

from pfemkit.app.build import build_model  # noqa: E402
from pfemkit.app.scene import load_scene  # noqa: E402
from pfemkit.errors import NumericalFailure, SceneError  # noqa: E402

COARSE = ["mesh.max_area=1.0"]
ASSOCIATED = ["material.psi=30"]  # case 2 has phi = 30


def model(backend, extra=()):
    return build_model(load_scene("examples/case2.toml", COARSE + [f'solver.backend="{backend}"', *extra]))


def rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


@pytest.fixture(scope="module")
def pair():
    return model("clarabel", ASSOCIATED), model("cvxpy", ASSOCIATED)


@pytest.mark.parametrize("rf, plastic", [(0.5, False), (1.9, True)])
def test_static_matches_clarabel(pair, rf, plastic):
    ref, cvx = pair
    a = ref.backend.solve(ref.increment(rf, rf))
    b = cvx.backend.solve(cvx.increment(rf, rf))
    assert a.status == b.status == "solved"
    # the two cases are what they claim: no node at yield, many at yield
    f = ref.law.yield_function(a.sigma, ref.uniform(rf), ref.uniform(rf)) / ref.law.cohesion
    assert (np.count_nonzero(f > -1e-6) > 50) == plastic
    assert rel(b.sigma, a.sigma) < 1e-6
    assert rel(b.du, a.du) < 1e-6  # Δu from the equilibrium dual: the sign convention agrees
    assert b.info["solver"] == "CLARABEL" and b.info["canon_s"] > 0 and b.info["solve_s"] > 0


def test_dynamic_step_matches_clarabel(pair):
    ref, cvx = pair
    # statically inadmissible strength: the step moves plastically. 14 % past the FOS (2.015): within
    # about 10 % of it cvxpy's CLARABEL ends the static problem with NumericalError instead of
    # proving it infeasible (RF 2.05-2.2 on this mesh, 2.05-2.1 on the one before the canonical frame)
    rf, dt = 2.3, 0.05
    v0 = np.zeros(ref.ops.f.size)
    assert cvx.backend.solve(cvx.increment(rf, rf)).status == "unstable"
    a = ref.backend.solve(ref.increment(rf, rf, dt=dt, v0=v0))
    b = cvx.backend.solve(cvx.increment(rf, rf, dt=dt, v0=v0))
    assert a.status == b.status == "solved"
    assert rel(b.sigma, a.sigma) < 1e-6
    assert rel(b.du, a.du) < 1e-6


def test_load_multiplier_matches_clarabel(pair):
    ref, cvx = pair
    # at limit_tol both (clarabel's FOS trials are screened at its looser verdict_tol first)
    a = ref.backend.load_multiplier(ref.increment(1.5, 1.5))
    b = cvx.backend.load_multiplier(cvx.increment(1.5, 1.5))
    assert a.stable and b.stable
    assert abs(b.margin - a.margin) < 1e-6 * (1 + a.margin)
    assert rel(b.mechanism, a.mechanism) < 1e-4  # the mechanism is the limit problem's dual


def test_nonassociated_matches_clarabel():
    ref, cvx = model("clarabel"), model("cvxpy")
    a = ref.backend.stability(ref.increment(1.5, 1.5))
    b = cvx.backend.stability(cvx.increment(1.5, 1.5))
    assert a.stable and b.stable and a.solves == b.solves
    assert rel(b.sigma, a.sigma) < 1e-5
    # the iteration: the associated start, then one per substitute (solves adds the final limit analysis)
    assert b.info["cvxpy_solves"] == len(b.info["nonassociated_history"]) + 1
    assert b.solves == len(b.info["nonassociated_history"]) + 1
    assert abs(b.margin - a.margin) < 1e-5 * (1 + a.margin)  # the substitute's load multiplier − 1


def test_statuses():
    cvx = model("cvxpy", ASSOCIATED)
    assert cvx.backend.solve(cvx.increment(3.0, 3.0)).status == "unstable"
    st = cvx.backend.stability(cvx.increment(3.0, 3.0))
    assert not st.stable and st.margin < 0
    free = model("cvxpy", ASSOCIATED + ["gravity.g=0"])  # no load: λ unbounded
    st = free.backend.stability(free.increment(1.0, 1.0))
    assert st.stable and st.margin == np.inf
    capped = model("cvxpy", ASSOCIATED + ["solver.solver_options={max_iter=2}"])
    with pytest.raises(NumericalFailure, match="CLARABEL.*max_iter"):
        capped.backend.solve(capped.increment(1.0, 1.0))


@pytest.mark.parametrize("name", ["NOPE", "HIGHS"])  # HIGHS is installed with cvxpy but has no SOC
def test_solver_must_be_installed_conic(name):
    with pytest.raises(SceneError) as err:
        model("cvxpy", [f'solver.solver="{name}"'])
    assert err.value.key == "solver.solver" and "CLARABEL" in str(err.value)


def test_scs_through_cvxpy_agrees(pair):
    # another solver behind the same problem: cvxpy's dual convention does not depend on it
    if "SCS" not in __import__("cvxpy").installed_solvers():
        pytest.skip("SCS not installed")
    ref, _ = pair
    scs = model("cvxpy", ASSOCIATED + ['solver.solver="SCS"'])
    a = ref.backend.solve(ref.increment(1.5, 1.5))
    b = scs.backend.solve(scs.increment(1.5, 1.5))
    assert b.info["solver"] == "SCS" and b.status == "solved"
    # SCS (first order, eps 1e-7 in its own scaling) is looser than the interior point
    assert rel(b.sigma, a.sigma) < 1e-4
    assert rel(b.du, a.du) < 1e-4
