"""Certified answers: a backend says whether its answer meets its own criterion, and a factor of
safety or a run step built on one that does not ends in a NumericalFailure (exit 3) naming it."""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from pfemkit.app.build import build_model
from pfemkit.app.cli import main
from pfemkit.app.scene import load_scene
from pfemkit.engine.nonassociated import (
    iteration_stability,
    solve_nonassociated,
)
from pfemkit.engine.strength_reduction import factor_of_safety
from pfemkit.errors import NumericalFailure
from pfemkit.plugin.contracts import IncrementResult
from pfemkit_plugins.newton.backend import CONTINUATION_GAP, FailureReason

CASE2 = Path(__file__).resolve().parents[2] / "examples" / "case2.toml"
C = np.array([[2.0, -1.0, 0.5], [1.0, 3.0, -0.25]])


@dataclass
class Problem:  # the fields of Increment the iteration reads
    sigma_guess: np.ndarray | None = None
    dt: float | None = None
    sigma0: np.ndarray | None = None


def drifting(problem, frozen=None):
    """σ(σ̃) = σ̃ + C: no fixed point, the iteration never settles."""
    sigma = np.zeros_like(C) if frozen is None else frozen + C
    return IncrementResult(status="solved", sigma=sigma, du=np.zeros(2), iterations=1)


def test_a_dynamic_iteration_stopped_at_its_pass_limit_is_uncertified():
    result, history = solve_nonassociated(
        Problem(dt=0.5, sigma0=np.full_like(C, 3.0)), drifting, tol=1e-6, max_iter=4, anderson=0
    )
    assert result.status == "solved" and len(history) == 4 and history[-1] > 1e-6
    assert not result.certified and "stopped at 4 passes" in result.certificate


def test_the_one_pass_variant_is_the_method_asked_for():
    result, _ = solve_nonassociated(
        Problem(dt=0.5, sigma0=np.full_like(C, 3.0)), drifting, tol=1e-6, max_iter=30, anderson=0, dynamic_passes=1
    )
    assert result.certified and "dynamic_passes" in result.certificate


def test_a_static_iteration_that_does_not_settle_is_no_answer_but_a_certified_verdict():
    result, history = solve_nonassociated(Problem(), drifting, tol=1e-6, max_iter=5, anderson=0)
    assert result.status == "unstable" and not result.certified  # as a gravity balance: exit 3
    verdict = iteration_stability(result, history, "")
    assert not verdict.stable and verdict.certified  # as a stability check: the iteration's criterion


def coarse_newton(*extra):
    return build_model(
        load_scene(
            CASE2,
            [
                "mesh.max_area=2.0",
                "material.psi=30.0",
                "solver.backend=newton",
                "strength_reduction.tolerance=0.01",
                *extra,
            ],
        )
    )


def test_newton_verdicts_say_what_certifies_them():
    m = coarse_newton()
    stable = m.backend.stability(m.increment(1.5, 1.5))
    assert stable.stable and stable.certified and "converged" in stable.certificate
    collapse = m.backend.stability(m.increment(3.0, 3.0, backend_state=stable.backend_state))
    assert not collapse.stable and collapse.certified and "blow-up" in collapse.certificate


def test_a_newton_iteration_limit_is_no_certificate_of_collapse():
    """max_iter = 3 at RF 1.8 (stable, and more than 3 iterations from the gravity state): an
    unconverged associated check is not evidence of collapse."""
    m = coarse_newton("solver.max_iter=3")
    st = m.backend.stability(m.increment(1.8, 1.8))
    assert not st.stable and not st.certified
    assert "no convergence in 3 iterations" in st.certificate and "blow-up" in st.certificate
    with pytest.raises(NumericalFailure, match="cannot certify its verdict at RF"):
        factor_of_safety(m)


def test_newton_stops_at_its_budget_with_exit_3(capsys):
    """max_total_iter bounds a whole check (gravity state, attempts, continuation substeps)."""
    m = coarse_newton("solver.max_total_iter=4")
    st = m.backend.stability(m.increment(1.8, 1.8))
    assert not st.certified and "budget spent: 4 Newton iterations" in st.certificate
    assert st.info["check_iterations"] == 4
    code = main(
        [
            "fos",
            str(CASE2),
            "--set",
            "mesh.max_area=2.0",
            "--set",
            "material.psi=30.0",
            "--set",
            "solver.backend=newton",
            "--set",
            "solver.max_total_iter=4",
            "--no-files",
        ]
    )
    err = capsys.readouterr().err
    assert code == 3 and "max_total_iter = 4" in err and "no factor of safety" in err


def test_a_newton_dynamic_increment_over_its_budget_raises():
    m = coarse_newton("solver.max_total_iter=2", "material.psi=0.0")
    n = m.n_stress_nodes
    inc = m.increment(3.0, 3.0, sigma0=np.zeros((n, 3)), dt=0.5, v0=np.zeros(2 * m.mesh.n_nodes))
    with pytest.raises(NumericalFailure, match="budget spent: 2 Newton iterations"):
        m.backend.solve(inc)


def test_a_run_step_on_an_uncertified_answer_exits_3(tmp_path, capsys):
    """clarabel, ψ = 0, a non-associated iteration cut at 2 passes: the gravity balance's iteration
    does not settle, and the run stops there with exit 3 (it used to go on, counted unconverged)."""
    code = main(
        [
            "run",
            str(CASE2),
            "--set",
            "mesh.max_area=2.0",
            "--set",
            "solver.nonassociated_max_iter=2",
            "--set",
            "output.plots=false",
            "--set",
            "output.vtu=false",
            "--set",
            "time.t_end=0.5",
            "--out",
            str(tmp_path),
        ]
    )
    err = capsys.readouterr().err
    assert code == 3 and "gravity balance" in err and "misses its own criterion" in err


def test_a_strength_reduction_stops_at_its_newton_budget():
    """search_max_iter bounds all the checks of one search: coarse Case 2 (associated) needs about
    200 Newton iterations; at 30 the check under way ends uncertified, and so does the search."""
    with pytest.raises(NumericalFailure, match=r"in this strength reduction \(search_max_iter = 30\)"):
        factor_of_safety(coarse_newton("solver.search_max_iter=30"))
    m = coarse_newton()
    first = m.backend.stability(m.increment(1.2, 1.2))
    second = m.backend.stability(m.increment(1.4, 1.4, backend_state=first.backend_state))
    spent = second.backend_state["newton.search_iterations"]
    assert spent == first.info["check_iterations"] + second.info["check_iterations"]


@pytest.mark.parametrize(
    ("failure", "gap", "nonassociated", "certified"),
    [
        (FailureReason.BLOW_UP, None, False, True),
        (FailureReason.MAX_ITER, None, False, False),  # associated: slow convergence is not collapse
        (FailureReason.STALL, None, False, False),
        (FailureReason.BLOW_UP, None, True, True),
        (FailureReason.CONTINUATION, 0.005, True, True),  # the path stopped just below the factors asked
        (FailureReason.CONTINUATION, 0.2, True, False),  # ... far below them: Newton lost the path there
        (FailureReason.BUDGET, None, True, False),
    ],
)
def test_which_newton_failures_certify_collapse(failure, gap, nonassociated, certified):
    assert 0.005 < CONTINUATION_GAP < 0.2
    m = coarse_newton()
    info = {"failure": failure, "detail": "what Newton saw"}
    if gap is not None:
        info["continuation_gap"] = gap
    ok, why = m.backend._verdict(IncrementResult(status="unstable", info=info), nonassociated)
    assert ok is certified and why.startswith("what Newton saw")
