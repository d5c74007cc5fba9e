"""What the conic backends share: increments, stability and load multipliers over one conic program.

A backend here says how to run one program with its solver (`ConicBackend._run`) and how to read
the answer (`Run`: a normalized status, the primal x and the equilibrium multipliers z in the
conventions of `conic_program`). The base builds the programs, maps the statuses to increment
results and verdicts, drives the non-associated iteration (`pfemkit.engine.nonassociated`) and
sums the solver clocks of one call. Backend-specific behaviour lives in the hooks: how an
increment's program is run (retries, a per-iteration solver kept across passes), what a stability
check of the associated law is, what a limit analysis reports besides λ.
"""

from __future__ import annotations

import functools
from abc import abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Generic, Literal, Protocol, TypeVar

import numpy as np
from pydantic import Field

from pfemkit.engine.nonassociated import AssociatedSolve, iteration_stability, solve_increment, solve_nonassociated
from pfemkit.errors import Interrupted, NumericalFailure
from pfemkit.plugin.contracts import (
    Cone,
    Increment,
    IncrementResult,
    PluginSettings,
    SolveInfo,
    SolverBackend,
    Stability,
)
from pfemkit_plugins.conic import conic_program

Kind = Literal["static", "dynamic", "limit"]

# solved: an optimum (also an inaccurate one the solver accepts); infeasible: no admissible stress
# field (an increment is unstable); unbounded: λ without bound (limit analysis); stalled: stopped
# at an iteration or time limit; failed: any other end
RunStatus = Literal["solved", "infeasible", "unbounded", "stalled", "failed"]


class NonassociatedSettings(PluginSettings):
    """The non-associated iteration's settings, the same in every conic backend."""

    nonassociated_tol: float = Field(2e-3, gt=0, description="non-associated iteration: relative stress change to stop")
    nonassociated_max_iter: int = Field(30, ge=1, description="non-associated iteration limit")
    nonassociated_anderson: int = Field(
        5,
        ge=0,
        description="Anderson mixing depth of the non-associated iteration of dynamic increments (static checks iterate damped, without it)",
    )


@dataclass
class Run:
    """One solver run, normalized.

    `z`: multipliers of the equilibrium rows of `conic_program` with Clarabel's sign (what
    `ConicProgram.displacement_from_dual` takes). `name`: the solver's own status, for messages.
    `tried`: what was attempted, for the failure message of a backend that retries.
    """

    status: RunStatus
    name: str
    x: np.ndarray | None
    z: np.ndarray | None
    iterations: int
    info: dict[str, Any]
    tried: list[str] = field(default_factory=list)

    def usable(self) -> bool:
        return (
            self.status == "solved" and self.x is not None and self.z is not None and bool(np.all(np.isfinite(self.x)))
        )


class Program(Protocol):
    """What the base reads of an adapter's program: answers in `conic_program`'s columns."""

    def sigma(self, x: np.ndarray, ns: int) -> np.ndarray: ...

    def displacement_from_dual(self, z: np.ndarray, n_dofs: int) -> np.ndarray: ...


ProgramT = TypeVar("ProgramT", bound=Program)


# A limit analysis solved at duality-gap tolerance t had λ within about t/2 of the tight answer near
# λ = 1 and within 3.5 t·λ far from it (Cases 1 and 2, the water table: docs/benchmarks.md, Tuning
# notes): its verdict λ ≥ 1 stands where |λ − 1| exceeds this many times t·max(λ, 1); nearer 1 the
# analysis goes on to `limit_tol`
VERDICT_GUARD = 5.0


def verdict_is_clear(lam: float, tol: float) -> bool:
    """Whether λ ≥ 1 is decided by a λ known to tolerance `tol` (`VERDICT_GUARD`)."""
    return bool(np.isfinite(lam)) and abs(lam - 1.0) > VERDICT_GUARD * tol * max(lam, 1.0)


class ConicBackend(SolverBackend, Generic[ProgramT]):
    """A solver backend over `conic_program`: adapters implement `_program` and `_run`."""

    requires = "cone"
    # counters summed over the solves of one call (`_count`), reported as they are named here
    CLOCK: ClassVar[Mapping[str, float]] = {}

    def __init__(self, settings: PluginSettings):
        super().__init__(settings)
        self._reset_clock()

    # ------------------------------------------------------------------ adapter hooks
    @abstractmethod
    def _program(self, problem: Increment, cones: list[Cone], kind: Kind) -> ProgramT:
        """The program the solver takes (usually `conic_program.build(problem, cones, kind)`)."""

    @abstractmethod
    def _run(self, prog: ProgramT, kind: Kind, gap: float | None = None) -> Run:
        """Run the solver once; `gap`, where given, a looser duality-gap tolerance it may stop at."""

    def _failure(self, run: Run, kind: Kind, prog: ProgramT) -> NumericalFailure:
        return NumericalFailure(f"{self.name} ended {run.name!r} after {run.iterations} iterations on a {kind} problem")

    def _session(self) -> Any:
        """State shared by the passes of one non-associated iteration (None: nothing)."""
        return None

    def _run_increment(
        self,
        prog: ProgramT,
        kind: Kind,
        problem: Increment,
        sigma_frozen: np.ndarray | None,
        gap: float | None,
        session: Any,
        checking: bool,
    ) -> Run:
        """Run the program of a static or dynamic increment (`checking`: as a stability check)."""
        return self._run(prog, kind, gap)

    def _associated_by_limit(self) -> bool:
        """Whether the stability of an associated law is its load multiplier (else its static problem)."""
        return True

    def _retry_limit(self, prog: ProgramT, run: Run) -> Run:
        """A limit analysis that ended without an answer, run once more the way the backend retries a
        stalled solve (default: not retried, `run` as it was)."""
        return run

    def _limit_info(self, run: Run) -> dict[str, Any]:
        return {**run.info, "iterations": run.iterations}

    def _limit_slopes(self, problem: Increment, prog: ProgramT, run: Run) -> tuple[float, float] | None:
        """dλ/d log RF of an associated limit analysis, for the strength-reduction search (None: not given)."""
        return None

    def _limit_label(self) -> str:
        return ""

    def _stop_if_interrupted(self) -> None:
        if self.interrupted.is_set():
            raise Interrupted(f"{self.name}: interrupted")

    # ------------------------------------------------------------------ clocks
    def _reset_clock(self) -> None:
        self._clock = dict(self.CLOCK)

    def _count(self, **amounts: float) -> None:
        for key, amount in amounts.items():
            self._clock[key] += amount

    def _totals(self) -> dict[str, float]:
        return dict(self._clock)

    # ------------------------------------------------------------------ increments
    def _solve_associated(
        self,
        problem: Increment,
        sigma_frozen: np.ndarray | None = None,
        gap: float | None = None,
        *,
        session: Any = None,
        checking: bool = False,
    ) -> IncrementResult:
        """The increment at the associated (substitute) cone frozen at `sigma_frozen`."""
        self._stop_if_interrupted()
        kind: Kind = "static" if problem.dt is None else "dynamic"
        cones = problem.law.cones(problem.rfc, problem.rff, sigma_frozen)
        prog = self._program(problem, cones, kind)
        run = self._run_increment(prog, kind, problem, sigma_frozen, gap, session, checking)
        if run.status == "infeasible":
            return IncrementResult(status="unstable", iterations=run.iterations, info=run.info)
        if not run.usable():
            raise self._failure(run, kind, prog)
        assert run.x is not None and run.z is not None  # usable
        sigma = prog.sigma(run.x, problem.ops.n_components)
        du = prog.displacement_from_dual(run.z, problem.load.size)
        return IncrementResult(status="solved", sigma=sigma, du=du, iterations=run.iterations, info=run.info)

    def _passes(self, checking: bool = False) -> AssociatedSolve:
        """`_solve_associated` for the passes of one increment or check, with their own session."""
        return functools.partial(self._solve_associated, session=self._session(), checking=checking)

    def solve(self, problem: Increment) -> IncrementResult:
        self._reset_clock()
        result = solve_increment(problem, self._passes(), self.settings)
        result.info.update(self._totals())
        return result

    # ------------------------------------------------------------------ stability
    def load_multiplier(
        self,
        problem: Increment,
        sigma_frozen: np.ndarray | None = None,
        tol: float | None = None,
        verdict_tol: float | None = None,
    ) -> Stability:
        """Limit analysis: the largest λ with Bᵀσ = λ f, σ ∈ K; the mechanism is its dual. Solved at the
        duality-gap tolerance `tol` (default: the settings' `limit_tol`, where the backend has one), or,
        with `verdict_tol`, only until λ ≥ 1 is decided at that looser tolerance (`_run_limit`)."""
        self._stop_if_interrupted()
        self._reset_clock()
        cones = problem.law.cones(problem.rfc, problem.rff, sigma_frozen)
        prog = self._program(problem, cones, "limit")
        run = self._run_limit(prog, getattr(self.settings, "limit_tol", None) if tol is None else tol, verdict_tol)
        if run.status not in ("unbounded", "infeasible") and not run.usable():
            run = self._retry_limit(prog, run)
        info = self._limit_info(run)
        if run.status == "unbounded":
            return conic_program.limit_stability(np.inf, info)
        if run.status == "infeasible":
            return conic_program.limit_stability(None, info)
        if not run.usable():
            raise self._failure(run, "limit", prog)
        assert run.x is not None and run.z is not None  # usable
        if sigma_frozen is None and problem.law.associated:
            slopes = self._limit_slopes(problem, prog, run)
            if slopes is not None:
                info["load_multiplier_slopes"] = slopes
        verdict = conic_program.limit_stability(
            float(run.x[-1]),
            info,
            sigma=prog.sigma(run.x, problem.ops.n_components),
            mechanism=prog.displacement_from_dual(run.z, problem.load.size),
            label=self._limit_label(),
        )
        verdict.solves = int(run.info.get("limit_runs", 1))
        return verdict

    def _run_limit(self, prog: ProgramT, tol: float | None, verdict_tol: float | None) -> Run:
        """The limit program at `tol`, or, with a `verdict_tol` looser than it, only until λ ≥ 1 is
        decided at `verdict_tol` (`_run_to_verdict`)."""
        if verdict_tol is None or (tol is not None and verdict_tol <= tol):
            return self._run(prog, "limit", tol)
        return self._run_to_verdict(prog, tol, verdict_tol)

    def _run_to_verdict(self, prog: ProgramT, tol: float | None, verdict_tol: float) -> Run:
        """The limit program at `verdict_tol`, and again at `tol` only where λ is too near 1 for it
        (`verdict_is_clear`: then `info["limit_runs"]` = 2). A backend that can stop its own iteration
        once the verdict is clear does it in one run instead."""
        first = self._run(prog, "limit", verdict_tol)
        lam = float(first.x[-1]) if first.usable() and first.x is not None else np.nan
        if not first.usable() or verdict_is_clear(lam, verdict_tol):
            return first
        again = self._run(prog, "limit", tol)
        again.info.update(limit_runs=2, screened_load_multiplier=lam)
        return again

    # whether a stability check runs its passes as `solve` does (`_run_increment` ignores `checking`)
    _checks_repeat_solves: ClassVar[bool] = True

    def stability_of(self, problem: Increment, solved: IncrementResult) -> Stability | None:
        """A non-associated static check iterates exactly as `solve` did (the same passes from the same
        start): judge that iteration by its substitute's load multiplier without iterating again."""
        history = solved.info.get("nonassociated_history")
        if (
            not self._checks_repeat_solves
            or problem.law.associated
            or problem.dt is not None
            or problem.sigma_guess is not None
            or history is None
        ):
            return None
        return self._nonassociated_verdict(problem, solved, list(history))

    def _nonassociated_verdict(
        self, problem: Increment, result: IncrementResult, history: list[float], extra_info: SolveInfo | None = None
    ) -> Stability:
        """The verdict of a static non-associated iteration, with its substitute's limit analysis."""
        default = f"non-associated iteration converged in {len(history)} iterations"
        limit = lambda frozen: self.load_multiplier(problem, frozen)  # noqa: E731
        return iteration_stability(result, history, default, extra_info, substitute_limit=limit)

    def stability(self, problem: Increment) -> Stability:
        associated = problem.law.associated
        if associated and self._associated_by_limit():
            # a trial's verdict: its λ to `verdict_tol` where that decides λ ≥ 1, to limit_tol otherwise
            return self.load_multiplier(problem, verdict_tol=getattr(self.settings, "verdict_tol", None))
        self._reset_clock()
        s = self.settings
        check = self._passes(checking=True)
        if associated:
            result = check(problem, None)
            default = "static problem feasible" if result.status == "solved" else "static problem infeasible"
            return iteration_stability(result, [], default, self._totals())
        result, history = solve_nonassociated(
            problem,
            check,
            s.nonassociated_tol,
            s.nonassociated_max_iter,
            s.nonassociated_anderson,
            inexact=getattr(s, "inexact_passes", False),
        )
        return self._nonassociated_verdict(problem, result, history, self._totals())
