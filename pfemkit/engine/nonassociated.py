"""Non-associated flow for conic backends: a sequence of associated problems.

Krabbenhoft, Karim, Lyamin & Sloan (2012): freeze part of the friction at a stress σ̃,
solve the associated problem of the substitute cone, and update σ̃ from the answer
until it stops changing. Dynamic increments accelerate the fixed-point map σ̃ ↦ σ(σ̃) with
Anderson mixing (depth `anderson`), which takes far fewer passes than the plain map away from
the limit. Static checks, whose strength-reduction trials sit near the limit, use the damped
plain iteration σ̃ ← σ̃ + ½(σ − σ̃): there Anderson mixing can leave the feasible substitutes and
the undamped map can cycle, where the damped one settles (docs/formulation.md §6). How one
associated problem is solved is the backend's business; this module owns the iteration and
its convergence report.

Feasibility of a non-associated static problem is judged as: the iteration starts from
the associated answer (which satisfies the first substitute cone exactly), every
substitute problem in the sequence is feasible (a failed warm start is confirmed from the
associated answer), and the relative change
‖σ − σ̃‖₂ / ‖σ‖₂ falls below `tol` within `max_iter` iterations. A substitute that is
infeasible means the slope cannot stand with the frozen confinement; a sequence that
does not settle is reported unstable too, with the last change in the detail, in the
way displacement-based SSR codes take non-convergence as failure. Where the slope stands the
change stalls at the accuracy floor of the map (solver tolerance included), where it does not it
grows well past it before infeasibility; the default tol = 2e-3 sits between (docs/formulation.md §6).

That floor rises as the mesh is refined, so "not below tol" alone would read a floor as collapse
(docs/formulation.md §6, "Stalled iterations"). A static iteration that *stalls* - after
`STALL_MIN_PASSES` passes the change has not fallen by a fifth over the last `STALL_WINDOW`, or
`max_iter` is reached, with the change below `STALL_CEILING`·tol - is therefore judged by the
limit analysis of the substitute frozen at its last stress: stable if λ* ≥ 1, i.e. if the slope
carries its weight with the confinement it has reached. A change above the ceiling at the end,
or an infeasible substitute, is unstable.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from pfemkit.plugin.contracts import Increment, IncrementResult, SolveInfo, Stability

# solve_associated(problem, sigma_frozen[, gap=...]) -> the increment at the associated substitute
AssociatedSolve = Callable[..., IncrementResult]


def solve_nonassociated(
    problem: Increment,
    solve_associated: AssociatedSolve,
    tol: float,
    max_iter: int,
    anderson: int = 5,
    dynamic_passes: int = 0,
    inexact: bool = False,
) -> tuple[IncrementResult, list[float]]:
    """Iterate `solve_associated(problem, sigma_frozen) -> IncrementResult` to a fixed point.

    A `problem.sigma_guess` (say, the answer at a nearby RF) is tried first. A static iteration
    from it that fails is run again from the associated answer, whose first substitute is
    feasible by construction, so that a failure is not an artifact of the warm start. Returns
    (result, history), history being the relative change of each iteration.

    Dynamic increments are always feasible (inertia), so they start from σ̃ = σ₀, the stress
    at the start of the step, and an iteration that has not met `tol` is not a failure.
    `dynamic_passes > 0` caps their passes: 1 is the one-pass variant (σ̃ = σ₀) of the
    formulation notes, first order in the stress change of a step.

    `inexact`: the backend's `solve_associated` takes `gap=`, a duality-gap tolerance the pass
    may stop at (`pass_gap`): early passes, whose answer only feeds the next σ̃, are solved
    loosely, later ones as tightly as the change still to come needs.
    """
    if problem.dt is not None and dynamic_passes > 0:
        max_iter = dynamic_passes
    if problem.dt is None:
        # static checks (strength reduction) sit near the limit, where Anderson mixing wandered out
        # of the feasible substitutes and the damped plain iteration settles (module docstring)
        anderson = 0
    result, history = _iterate(problem, solve_associated, tol, max_iter, anderson, inexact)
    if problem.dt is not None and dynamic_passes > 0 and result.status == "solved":
        # the k-pass variant is the method asked for, not an iteration stopped short of its tolerance
        result.certified, result.certificate = True, f"{len(history)} non-associated passes (dynamic_passes)"
    if result.status == "solved" or problem.dt is not None or problem.sigma_guess is None:
        return result, history
    # a static failure must not be an artifact of the warm start: confirm it from the associated answer
    cold, cold_history = _iterate(
        replace(problem, sigma_guess=None), solve_associated, tol, max_iter, anderson, inexact
    )
    cold.iterations += result.iterations
    return cold, history + cold_history


# relaxation ω of the plain iteration (anderson = 0) σ̃ ← σ̃ + ω (σ − σ̃): undamped (ω = 1) it can
# cycle near the limit, where ω = 0.5 settles (docs/formulation.md §6)
PLAIN_RELAXATION = 0.5

# stalled static iterations (module docstring): judged by λ* instead of "not converged"
STALL_MIN_PASSES = 12
STALL_WINDOW = 6
STALL_CEILING = 5.0

# Inexact passes: an interior-point answer at duality gap g has stress errors of about √g/10 of
# the stress scale (docs/benchmarks.md, Tuning notes), so a pass may stop at g = 0.1·change² of the
# pass before, which keeps its error a tenth of the change still to come, and at LOOSE_GAP at most
# (a looser one saves few further interior-point iterations).
LOOSE_GAP = 1e-4


def pass_gap(change: float | None) -> float:
    return LOOSE_GAP if change is None else min(LOOSE_GAP, 0.1 * change**2)


def relative_change(residual: np.ndarray, sigma: np.ndarray, weights: np.ndarray | None = None) -> float:
    """‖residual‖ / ‖σ‖ over the stress components, each node weighted by `weights` (one per component)
    where given (a graded mesh: areas, so that the change is that of the stress field, not of its nodes)."""
    if weights is None:
        return float(np.linalg.norm(residual) / max(float(np.linalg.norm(sigma)), 1e-300))
    return float(np.sqrt(np.dot(weights, residual**2) / max(float(np.dot(weights, sigma**2)), 1e-300)))


def _iterate(
    problem: Increment,
    solve_associated: AssociatedSolve,
    tol: float,
    max_iter: int,
    anderson: int,
    inexact: bool = False,
) -> tuple[IncrementResult, list[float]]:
    history: list[float] = []
    total_iterations = 0

    used = [0.0]  # the duality gap the last pass was solved at (0: the backend's own tolerance)

    full = [False]  # the next pass at the backend's own tolerance (see below)

    def solve(frozen: np.ndarray | None) -> IncrementResult:
        if not inexact or full[0]:
            used[0] = 0.0
            return solve_associated(problem, frozen)
        used[0] = pass_gap(history[-1] if history else None)
        return solve_associated(problem, frozen, gap=used[0])

    frozen = problem.sigma_guess
    if frozen is None and problem.dt is not None:
        frozen = problem.sigma0
    if frozen is None:
        first = solve(None)
        total_iterations += first.iterations
        if first.status != "solved":
            first.info.update(
                {
                    "nonassociated_iterations": 0,
                    "nonassociated_history": history,
                    "detail": "the associated problem that starts the iteration is infeasible",
                }
            )
            return first, history
        frozen = first.sigma
        assert frozen is not None  # a solved increment has its stress
    shape = frozen.shape
    x = frozen.ravel()
    node_weights = getattr(problem, "stress_weights", None)  # a duck-typed problem may not have it
    weights = None if node_weights is None else np.repeat(node_weights, shape[1])
    F_hist: list[np.ndarray] = []
    R_hist: list[np.ndarray] = []
    result: IncrementResult | None = None
    converged = False
    last_plain = None  # the last un-extrapolated iterate, to fall back on
    for k in range(1, max_iter + 1):
        result = solve(x.reshape(shape))
        total_iterations += result.iterations
        if result.status != "solved" and last_plain is not None:
            # an Anderson extrapolation can step outside where substitutes are feasible:
            # drop the history and take the plain fixed-point step instead
            x, last_plain = last_plain, None
            F_hist, R_hist = [], []
            continue
        if result.status != "solved":
            result.info.update(
                {
                    "nonassociated_iterations": k,
                    "nonassociated_history": history,
                    "detail": f"associated substitute {k} is infeasible",
                }
            )
            result.iterations = total_iterations
            return result, history
        assert result.sigma is not None  # a solved increment has its stress
        F = result.sigma.ravel()
        residual = F - x
        change = relative_change(residual, F, weights)
        history.append(change)
        # a pass solved at a gap whose stress error (about √gap/10, see LOOSE_GAP) exceeds tol is
        # not the answer yet, even if its change is below tol: one more pass (the first pass of a
        # step near rest, at LOOSE_GAP, with a tolerance tighter than 1e-3)
        if change < tol and used[0] <= 100 * tol**2:
            if problem.dt is not None and used[0] >= LOOSE_GAP:
                # a dynamic step whose first, loose pass already meets tol is at or near rest, where
                # the answer's Δu is the velocity the run's stop test reads: one more pass at the
                # full tolerance (a loose answer's error alone can exceed the stop speed)
                full[0] = True
            else:
                converged = True
                break
        if (
            problem.dt is None
            and k >= STALL_MIN_PASSES
            and change < STALL_CEILING * tol
            and change > 0.8 * history[-1 - STALL_WINDOW]
        ):
            break  # stalled: more passes would not settle it
        F_hist = (F_hist + [F])[-(anderson + 1) :]
        R_hist = (R_hist + [residual])[-(anderson + 1) :]
        if anderson > 0 and len(R_hist) > 1:
            dR = np.diff(np.array(R_hist), axis=0).T
            dF = np.diff(np.array(F_hist), axis=0).T
            gamma = np.linalg.lstsq(dR, residual, rcond=None)[0]
            x, last_plain = F - dF @ gamma, F
        else:
            x, last_plain = (F if anderson > 0 else x + PLAIN_RELAXATION * residual), None
    assert result is not None  # max_iter >= 1 (the backends' settings: ge=1)
    if not converged and problem.dt is not None:
        result.info["nonassociated_converged"] = False
        # the passes' last answer: not the fixed point to `tol` (a step built on it exits 3)
        result.certified = False
        result.certificate = (
            f"non-associated iteration stopped at {len(history)} passes with a change of "
            f"{history[-1]:.2e} (nonassociated_tol {tol:g}, nonassociated_max_iter {max_iter})"
        )
    elif not converged:
        result = replace(result, status="unstable")
        stalled = history[-1] < STALL_CEILING * tol
        result.info = {
            **result.info,
            "nonassociated_stalled": stalled,
            "detail": f"non-associated iteration {'stalled' if stalled else 'did not converge'}: change "
            f"{history[-1]:.2e} after {len(history)} iterations",
        }
        # as the answer of a static increment (a gravity balance) it is no answer; as a stability
        # verdict it is the iteration's collapse criterion (`iteration_stability`)
        result.certified = False
        result.certificate = result.info["detail"] + f" (nonassociated_tol {tol:g}, nonassociated_max_iter {max_iter})"
    result.iterations = total_iterations
    result.info.update({"nonassociated_iterations": len(history), "nonassociated_history": history})
    return result, history


def iteration_stability(
    result: IncrementResult,
    history: list[float],
    default_detail: str,
    extra_info: SolveInfo | None = None,
    substitute_limit: Callable[[np.ndarray], Stability] | None = None,
) -> Stability:
    """The `Stability` of a static feasibility check that solved increments (non-associated or not).

    Stable means the last increment was solved; its Δu from the initial state is the mechanism forming.
    `substitute_limit(sigma_frozen) -> Stability`, if given, is the limit analysis of the substitute
    cone frozen at the converged stress: its load multiplier λ* ≥ 1 (to the iteration's tolerance)
    and it falls smoothly to 1 as the reduction approaches the non-associated limit
    (docs/formulation.md §6), so λ* − 1 is the margin that lets the FOS search interpolate instead
    of bisecting. Unstable checks get no margin: λ* of the substitute that turned infeasible is
    below 1 but scattered, too noisy to interpolate.
    """
    info: SolveInfo = {**result.info, **(extra_info or {})}
    detail = info.pop("detail", default_detail)
    stable = result.status == "solved"
    stalled = bool(info.get("nonassociated_stalled")) and result.sigma is not None
    margin, solves = None, max(len(history), 1)
    if (stable or stalled) and history and substitute_limit is not None:
        assert result.sigma is not None  # a solved increment, or a stalled one with its last stress
        limit = substitute_limit(result.sigma)
        solves += 1
        lam = limit.info.get("load_multiplier")
        if stalled:  # a stalled iteration is judged by the substitute at its last stress
            lam_value = np.inf if lam is None and limit.stable else (lam if lam is not None else 0.0)
            stable = bool(lam_value >= 1.0)
            detail += f"; substitute load multiplier {lam_value:.5f}: " + ("stable" if stable else "unstable")
        if lam is not None and np.isfinite(lam):
            info["substitute_load_multiplier"] = float(lam)
            if stable:
                margin = float(lam) - 1.0
                if not stalled:
                    detail += f"; substitute load multiplier {lam:.5f}"
    # the verdict follows the criterion above (docs/formulation.md): a converged iteration, an
    # infeasible substitute, an iteration that does not settle, or a stalled one judged by λ*
    certificate = detail + (
        "" if result.certified or stable else " (the non-associated iteration's collapse criterion)"
    )
    return Stability(
        stable,
        margin=margin,
        solves=solves,
        detail=detail,
        sigma=result.sigma,
        mechanism=result.du if stable else None,
        info=info,
        certified=True,
        certificate=certificate,
    )


def solve_increment(problem: Increment, solve_associated, settings) -> IncrementResult:
    """One increment with a conic backend's `solve_associated(problem, sigma_frozen)`: directly for an
    associated law, by the non-associated iteration otherwise (settings: the `nonassociated_*` keys,
    and `dynamic_passes` where the backend has it)."""
    if problem.law.associated:
        return solve_associated(problem)
    result, _ = solve_nonassociated(
        problem,
        solve_associated,
        settings.nonassociated_tol,
        settings.nonassociated_max_iter,
        settings.nonassociated_anderson,
        getattr(settings, "dynamic_passes", 0),
        getattr(settings, "inexact_passes", False),
    )
    return result
