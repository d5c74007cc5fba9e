"""The non-associated fixed-point iteration on maps whose answers are known.

`solve_nonassociated` only sees `solve_associated(problem, frozen) -> IncrementResult`, so
a map σ̃ ↦ σ written by hand checks its control flow exactly: damping, the confirming run
after a failure, and what a stability check reports as margin.
"""

from dataclasses import dataclass

import numpy as np
import pytest

from pfemkit.engine.nonassociated import PLAIN_RELAXATION, iteration_stability, solve_nonassociated
from pfemkit.plugin.contracts import IncrementResult, Stability

C = np.array([[2.0, -1.0, 0.5], [1.0, 3.0, -0.25]])  # the fixed point of the maps below is C / 2


@dataclass
class Problem:  # the fields of Increment the iteration reads
    sigma_guess: np.ndarray | None = None
    dt: float | None = None
    sigma0: np.ndarray | None = None


def reflecting_map(calls, infeasible_near=None):
    """σ(σ̃) = C − σ̃: the undamped iteration cycles between two states for ever, the damped one
    (ω = 1/2) lands on C/2 in one step. `infeasible_near`: substitutes frozen there are infeasible."""

    def solve(problem, frozen=None):
        calls.append(None if frozen is None else frozen.copy())
        if frozen is None:
            return IncrementResult(status="solved", sigma=np.zeros_like(C), du=None, iterations=1)
        if infeasible_near is not None and np.linalg.norm(frozen - infeasible_near) < 1e-9:
            return IncrementResult(status="unstable", iterations=1, info={})
        return IncrementResult(status="solved", sigma=C - frozen, du=np.zeros(2), iterations=1)

    return solve


def test_plain_iteration_is_damped_and_reaches_the_fixed_point():
    assert PLAIN_RELAXATION == 0.5
    calls = []
    result, history = solve_nonassociated(Problem(), reflecting_map(calls), tol=1e-12, max_iter=10, anderson=0)
    assert result.status == "solved"
    np.testing.assert_allclose(result.sigma, C / 2, rtol=0, atol=1e-15)
    # associated start σ = 0, pass 1 frozen at 0 (σ = C), damped step to C/2, pass 2 converged
    assert len(history) == 2 and history[-1] == 0.0
    assert calls[0] is None and np.allclose(calls[2], C / 2)


def test_a_failed_warm_start_is_confirmed_from_the_associated_answer_with_damping():
    bad_guess = np.full_like(C, 7.0)
    calls = []
    result, history = solve_nonassociated(
        Problem(sigma_guess=bad_guess), reflecting_map(calls, infeasible_near=bad_guess), tol=1e-12, max_iter=10
    )
    assert result.status == "solved"  # the warm start failed; the confirming run did not
    np.testing.assert_allclose(result.sigma, C / 2, atol=1e-15)
    assert np.allclose(calls[0], bad_guess) and calls[1] is None  # retry starts from the associated answer


def test_a_static_failure_is_one_damped_run_or_a_warm_start_and_its_confirmation():
    calls = []

    def infeasible_substitutes(problem, frozen=None):
        calls.append(frozen)
        if frozen is None:
            return IncrementResult(status="solved", sigma=np.ones_like(C), du=None, iterations=1)
        return IncrementResult(status="unstable", iterations=1, info={})

    # static, no guess: the damped iteration from the associated answer is already the confirming one
    result, history = solve_nonassociated(Problem(), infeasible_substitutes, tol=1e-6, max_iter=5, anderson=5)
    assert result.status == "unstable" and "substitute 1 is infeasible" in result.info["detail"]
    assert [f is None for f in calls] == [True, False]  # associated start, first substitute
    # a warm start that fails is confirmed from the associated answer
    calls.clear()
    result, history = solve_nonassociated(Problem(sigma_guess=2 * C), infeasible_substitutes, tol=1e-6, max_iter=5)
    assert result.status == "unstable"
    assert [f is None for f in calls] == [False, True, False]


def test_static_checks_iterate_damped_whatever_the_anderson_depth():
    calls = []
    result, history = solve_nonassociated(Problem(), reflecting_map(calls), tol=1e-12, max_iter=10, anderson=5)
    assert result.status == "solved" and len(history) == 2  # as with anderson = 0 above
    np.testing.assert_allclose(result.sigma, C / 2, atol=1e-15)


def test_dynamic_increments_are_never_retried():
    calls = []
    result, history = solve_nonassociated(
        Problem(dt=0.5, sigma0=np.full_like(C, 3.0)),
        reflecting_map(calls),
        tol=1e-12,
        max_iter=3,
        anderson=5,
        dynamic_passes=1,
    )
    assert len(calls) == 1 and np.allclose(calls[0], 3.0)  # the one-pass variant: σ̃ = σ₀, once
    assert result.status == "solved"


def test_stable_checks_report_the_substitute_load_multiplier_as_margin():
    calls = []
    result, history = solve_nonassociated(Problem(), reflecting_map(calls), tol=1e-12, max_iter=10, anderson=0)
    seen = []

    def limit(frozen):
        seen.append(frozen)
        return Stability(True, margin=0.25, info={"load_multiplier": 1.25})

    st = iteration_stability(result, history, "converged", substitute_limit=limit)
    assert st.stable and st.margin == 0.25 and st.solves == len(history) + 1
    assert np.allclose(seen[0], C / 2)  # frozen at the converged stress
    failed = IncrementResult(status="unstable", iterations=3, info={"detail": "associated substitute 3 is infeasible"})
    st = iteration_stability(failed, [0.1, 0.2], "converged", substitute_limit=limit)
    assert not st.stable and st.margin is None and len(seen) == 1  # no margin, no extra solve


def test_inexact_passes_ask_for_the_accuracy_the_last_change_needs():
    """Each pass gets gap = min(LOOSE_GAP, 0.1·change²) of the pass before (the first: LOOSE_GAP),
    so the loose tolerance of early passes cannot stop an iteration that has not converged."""
    from pfemkit.engine.nonassociated import LOOSE_GAP, pass_gap

    gaps = []

    def halving(problem, frozen=None, gap=None):  # σ(σ̃) = (C + σ̃)/2: the change halves each pass
        gaps.append(gap)
        sigma = np.zeros_like(C) if frozen is None else 0.5 * (C + frozen)
        return IncrementResult(status="solved", sigma=sigma, du=np.zeros(2), iterations=1)

    result, history = solve_nonassociated(
        Problem(dt=1.0, sigma0=np.zeros_like(C)), halving, tol=1e-4, max_iter=40, anderson=0, inexact=True
    )
    assert result.status == "solved" and history[-1] < 1e-4
    assert gaps[0] == LOOSE_GAP
    assert gaps[1:] == [pass_gap(c) for c in history[:-1]]
    assert gaps[-1] == 0.1 * history[-2] ** 2 < LOOSE_GAP
    # without `inexact` the backend is never asked
    solve_nonassociated(
        Problem(dt=1.0, sigma0=np.zeros_like(C)),
        lambda p, f=None: halving(p, f, gap="unused"),
        tol=1e-4,
        max_iter=40,
        anderson=0,
    )
    assert gaps[-1] == "unused"


def test_a_loose_pass_is_not_taken_as_converged():
    """A step near rest with a tight tolerance: the first pass (at LOOSE_GAP, stress error about
    √1e-4/10 = 1e-3 of the stress scale) already changes σ̃ by less than tol = 2e-5; its answer is
    not kept, one more pass at the gap its change asks for is (accepted once √gap/10 ≤ tol). At the
    default tol = 2e-3 the first pass's stress error estimate is within tol, but a dynamic step whose
    loose first pass meets tol is at rest, where its Δu is the velocity the stop test reads: one more
    pass at the backend's own tolerance (gap None) is the answer. A static problem keeps the first."""
    from pfemkit.engine.nonassociated import LOOSE_GAP, pass_gap

    gaps = []

    def near_rest(problem, frozen=None, gap=None):  # σ(σ̃) = σ̃ + 1e-6·C/(pass): tiny changes
        gaps.append(gap)
        return IncrementResult(status="solved", sigma=frozen + 1e-6 * C / len(gaps), du=np.zeros(2), iterations=1)

    tol = 2e-5
    result, history = solve_nonassociated(
        Problem(dt=1.0, sigma0=C.copy()), near_rest, tol=tol, max_iter=40, anderson=0, inexact=True
    )
    assert result.status == "solved"
    assert history[0] < tol and len(history) == 2  # converged at pass 1 by its change, kept pass 2
    assert gaps == [LOOSE_GAP, pass_gap(history[0])] and gaps[1] <= 100 * tol**2
    gaps.clear()
    result, history = solve_nonassociated(
        Problem(dt=1.0, sigma0=C.copy()), near_rest, tol=2e-3, max_iter=40, anderson=0, inexact=True
    )
    assert result.status == "solved" and len(history) == 2 and gaps == [LOOSE_GAP, None]
    gaps.clear()
    result, history = solve_nonassociated(
        Problem(dt=None, sigma0=C.copy(), sigma_guess=C.copy()),
        near_rest,
        tol=2e-3,
        max_iter=40,
        anderson=0,
        inexact=True,
    )
    assert result.status == "solved" and len(history) == 1 and gaps == [LOOSE_GAP]


def floor_map(amplitude):
    """σ(σ̃) = C/2 + amplitude·(±1) alternating between calls: the change settles at a floor of
    about `amplitude`·‖1‖/‖C/2‖ instead of falling to 0 (the accuracy floor of a real map)."""
    calls = []

    def solve(problem, frozen=None):
        calls.append(frozen)
        sign = 1.0 if len(calls) % 2 else -1.0
        return IncrementResult(status="solved", sigma=C / 2 + amplitude * sign, du=np.zeros(2), iterations=1)

    return solve, calls


def test_a_stalled_static_iteration_is_judged_by_the_substitute_load_multiplier():
    from pfemkit.engine.nonassociated import STALL_CEILING, STALL_MIN_PASSES

    tol = 1e-3
    solve, calls = floor_map(amplitude=2e-3)  # a floor between tol and STALL_CEILING·tol
    result, history = solve_nonassociated(Problem(), solve, tol=tol, max_iter=30, anderson=0)
    assert tol < history[-1] < STALL_CEILING * tol
    assert len(history) == STALL_MIN_PASSES  # stopped as soon as the stall was seen, not at max_iter
    assert result.status == "unstable" and result.info["nonassociated_stalled"]
    for lam, verdict in ((1.01, True), (0.99, False)):
        seen = []

        def limit(frozen, lam=lam):
            seen.append(frozen)  # noqa: B023 - called within this iteration
            return Stability(lam >= 1, margin=lam - 1, info={"load_multiplier": lam})

        st = iteration_stability(result, history, "converged", substitute_limit=limit)
        assert st.stable is verdict and "stalled" in st.detail
        assert np.allclose(seen[0], result.sigma)  # the substitute frozen at the last stress
        assert st.margin == (pytest.approx(0.01) if verdict else None)
        assert st.solves == len(history) + 1


def test_an_iteration_that_stays_above_the_stall_ceiling_is_unstable_without_a_limit_analysis():
    solve, calls = floor_map(amplitude=5e-2)  # change ~ 5e-2, far above 5 × tol
    result, history = solve_nonassociated(Problem(), solve, tol=1e-3, max_iter=20, anderson=0)
    assert len(history) == 20 and not result.info["nonassociated_stalled"]
    st = iteration_stability(
        result,
        history,
        "converged",
        substitute_limit=lambda frozen: pytest.fail("no limit analysis for a non-stalled failure"),
    )
    assert not st.stable and "did not converge" in st.detail
