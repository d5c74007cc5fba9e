"""Conic backend: the incremental problem as an SOCP, handed to Clarabel directly.

P, q, A, b and the cone list are assembled with scipy.sparse (`conic_program`); cvxpy is
not on this path. Infeasibility of the static problem is a result ("unstable"), found
either from Clarabel's certificate or, for strength reduction, from the limit-analysis
load multiplier λ (stable ⇔ λ ≥ 1), which stays a well-posed bounded problem right up
to collapse where an infeasibility certificate is least reliable.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any, Literal

import numpy as np
from pydantic import Field

from pfemkit.errors import NumericalFailure
from pfemkit.plugin.contracts import Cone, Increment
from pfemkit.plugin.hookspecs import hookimpl
from pfemkit_plugins.conic import conic_program
from pfemkit_plugins.conic.base import ConicBackend, Kind, NonassociatedSettings, Run, RunStatus, verdict_is_clear
from pfemkit_plugins.conic.limit_sensitivity import load_multiplier_slopes


class ClarabelSettings(NonassociatedSettings):
    tol_gap_abs: float = Field(1e-8, gt=0, description="Clarabel absolute duality-gap tolerance (scaled units)")
    tol_gap_rel: float = Field(1e-8, gt=0, description="Clarabel relative duality-gap tolerance")
    tol_feas: float = Field(1e-8, gt=0, description="Clarabel feasibility tolerance")
    tol_infeas_abs: float = Field(1e-8, gt=0, description="Clarabel infeasibility-certificate tolerance")
    max_iter: int = Field(200, ge=1, description="Clarabel interior-point iteration limit")
    direct_solve_method: Literal["qdldl", "faer"] = Field(
        "qdldl", description="sparse LDLᵀ factorization (qdldl: the faster one here)"
    )
    equilibrate: bool = Field(True, description="Clarabel's Ruiz equilibration")
    refinement: bool = Field(
        True,
        description="Clarabel's iterative refinement of each KKT solve at the full tolerance (inexact "
        "non-associated passes and limit analyses at `limit_tol` skip it): it makes elastic answers much "
        "more accurate",
    )
    refinement_tol: float = Field(
        1e-8,
        gt=0,
        description="with `refinement`: relative and absolute tolerance of Clarabel's iterative "
        "refinement of each KKT solve; looser than Clarabel's own 1e-13/1e-12, which costs time for the same "
        "answer, and much looser moves stresses",
    )
    time_limit: float = Field(0.0, ge=0, description="seconds per solve, 0 for none")
    verbose: bool = False
    retry_tol: float = Field(1e-6, gt=0, description="tolerance of the one retry after a stalled solve")
    stall_iter: int = Field(
        50,
        ge=1,
        description="static solves: iterations after which the load multiplier decides whether the "
        "problem is infeasible before any retry (a near-limit infeasible substitute is slow to certify)",
    )
    limit_tol: float = Field(
        1e-6,
        gt=0,
        description="duality-gap and feasibility tolerance of limit analyses (load multipliers, FOS "
        "trials): λ to about 1e-6, in fewer interior-point iterations than the full tolerance",
    )
    verdict_tol: float = Field(
        1e-4,
        gt=0,
        description="FOS trials of associated flow: the limit analysis is solved at this duality-gap "
        "tolerance: the solve stops at the first interior-point iterate that meets it with |λ − 1| > 5 × it × "
        "max(λ, 1) (λ's error was about half of it near 1), and goes on to limit_tol otherwise; at or below "
        "limit_tol: every trial at limit_tol",
    )
    inexact_passes: bool = Field(
        True,
        description="non-associated iteration: passes stop at a duality gap of 0.1·(last change)² "
        "(at most 1e-4, at least the tolerances above) instead of the full tolerance",
    )
    dynamic_passes: int = Field(
        0,
        ge=0,
        description="non-associated passes per dynamic step; 0 iterates to nonassociated_tol, "
        "1 is the one-pass variant (σ̃ = stress at the start of the step)",
    )


class _Reuse:
    """One Clarabel solver kept across a non-associated iteration, whose substitutes differ in b only."""

    def __init__(self):
        self.solver = None
        self._key = None

    @staticmethod
    def _signature(prog):
        return (
            prog.A.shape,
            prog.P.nnz,
            prog.A.indptr.tobytes(),
            prog.A.indices.tobytes(),
            prog.A.data.tobytes(),
            prog.P.data.tobytes(),
            prog.q.tobytes(),
        )

    def matches(self, prog) -> bool:
        return self.solver is not None and self._key == self._signature(prog) and self.solver.is_data_update_allowed()

    def keep(self, solver, prog) -> None:
        self.solver, self._key = solver, self._signature(prog)


_STATUS: dict[str, RunStatus] = {
    "Solved": "solved",
    "AlmostSolved": "solved",
    "PrimalInfeasible": "infeasible",
    "AlmostPrimalInfeasible": "infeasible",
    "DualInfeasible": "unbounded",
    "AlmostDualInfeasible": "unbounded",
    "MaxIterations": "stalled",
    "MaxTime": "stalled",
}


def _status_name(status) -> str:
    return str(status).split(".")[-1]


class ClarabelBackend(ConicBackend[conic_program.ConicProgram]):
    name = "clarabel"
    Settings = ClarabelSettings
    concurrent_checks = True  # Clarabel releases the GIL while it solves; the kept solver is per check (`_Reuse`)

    def _settings(self, relaxed: bool = False, max_iter: int | None = None, gap: float | None = None):
        import clarabel

        s = self.settings
        st = clarabel.DefaultSettings()
        st.verbose = s.verbose
        st.tol_gap_abs = s.tol_gap_abs
        st.tol_gap_rel = s.tol_gap_rel
        st.tol_feas = s.tol_feas
        st.tol_infeas_abs = s.tol_infeas_abs
        st.max_iter = s.max_iter if max_iter is None else max_iter
        st.direct_solve_method = s.direct_solve_method
        st.equilibrate_enable = s.equilibrate
        st.iterative_refinement_enable = s.refinement
        st.iterative_refinement_reltol = st.iterative_refinement_abstol = s.refinement_tol
        if s.time_limit > 0:
            st.time_limit = s.time_limit
        if gap is not None and gap <= s.tol_gap_rel:
            gap = None  # as tight as the backend's own tolerance: a full solve
        if gap is not None:  # a looser solve: an inexact non-associated pass or a limit analysis (`limit_tol`)
            st.iterative_refinement_enable = False
            st.tol_gap_abs, st.tol_gap_rel, st.tol_feas = (
                max(t, gap) for t in (s.tol_gap_abs, s.tol_gap_rel, s.tol_feas)
            )
        if relaxed:
            st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = s.retry_tol
            st.max_iter = 2 * s.max_iter
            st.static_regularization_constant = 1e-7
        return st

    def _program(self, problem: Increment, cones: list[Cone], kind: Kind) -> conic_program.ConicProgram:
        return conic_program.build(problem, cones, kind)

    def _run(
        self,
        prog: conic_program.ConicProgram,
        kind: Kind,
        gap: float | None = None,
        *,
        relaxed: bool = False,
        reuse: _Reuse | None = None,
        max_iter: int | None = None,
        stop: Callable[[Any], bool] | None = None,
    ) -> Run:
        """One Clarabel solve; `stop(info) -> bool`, if given, is asked after every interior-point
        iteration and ends the solve with that iterate as the answer (a criterion of the caller's, met)."""
        import clarabel

        t0 = time.perf_counter()
        settings = self._settings(relaxed, max_iter, gap)
        if reuse is not None and not relaxed and reuse.matches(prog):
            # only b moved (a non-associated substitute): keep the factorization's symbolic setup
            settings.presolve_enable = False
            solver = reuse.solver
            solver.update(b=prog.b, settings=settings)
        else:
            cones = [clarabel.ZeroConeT(prog.n_eq)]
            for k, count in conic_program.cone_runs(prog.cone_dims):
                cones += [clarabel.NonnegativeConeT(count)] if k == 1 else [clarabel.SecondOrderConeT(k)] * count
            if reuse is not None:
                settings.presolve_enable = False  # data updates need the unreduced problem
            solver = clarabel.DefaultSolver(prog.P, prog.q, prog.A, prog.b, cones, settings)
            if reuse is not None and not relaxed:
                reuse.keep(solver, prog)
        if stop is not None:
            solver.set_termination_callback(stop)
        sol = solver.solve()
        wall = time.perf_counter() - t0
        name = _status_name(sol.status)
        status = "solved" if stop is not None and name == "CallbackTerminated" else _STATUS.get(name, "failed")
        return Run(
            status=status,
            name=name,
            x=np.asarray(sol.x),
            z=np.asarray(sol.z),
            iterations=sol.iterations,
            info={"clarabel_status": name, "solve_s": wall},
        )

    def _run_to_verdict(self, prog: conic_program.ConicProgram, tol: float | None, verdict_tol: float) -> Run:
        """The limit program at `tol`, stopped at the first iterate that meets `verdict_tol` (gap and
        residuals) with a λ that decides λ ≥ 1 at that tolerance (`verdict_is_clear`): one solve either way,
        as short as the verdict allows."""

        def decided(info) -> bool:
            met = min(info.gap_abs, info.gap_rel) <= verdict_tol and max(info.res_primal, info.res_dual) <= verdict_tol
            return met and verdict_is_clear(-info.cost_primal, verdict_tol)  # the program minimizes −λ

        run = self._run(prog, "limit", tol, stop=decided)
        run.info["verdict_at"] = verdict_tol if run.name == "CallbackTerminated" else tol
        return run

    # ------------------------------------------------------------------ increments
    def _session(self) -> _Reuse:
        # one Clarabel solver serves all substitutes of a non-associated iteration
        return _Reuse()

    def _run_increment(
        self,
        prog: conic_program.ConicProgram,
        kind: Kind,
        problem: Increment,
        sigma_frozen: np.ndarray | None,
        gap: float | None,
        session: _Reuse | None,
        checking: bool,
    ) -> Run:
        """Static problems stop early and ask the load multiplier; a stalled solve is retried looser."""
        s = self.settings
        stall = min(s.stall_iter, s.max_iter) if kind == "static" else None
        run = self._run(prog, kind, gap, reuse=session, max_iter=stall)
        info, wall = run.info, run.info["solve_s"]
        tried = [f"{run.name} at tolerance {max(s.tol_gap_rel, gap or 0):g}"]
        if run.status not in ("solved", "infeasible") and stall is not None:
            # slow near the limit state: ask the load multiplier first (one well-posed solve)
            if self._beyond_limit(problem, sigma_frozen, tried):
                info["detail"] = "static problem at or beyond its limit load (" + "; ".join(tried) + ")"
                return replace(run, status="infeasible", info=info, tried=tried)
            if stall < s.max_iter:
                run = self._run(prog, kind)
                wall += run.info["solve_s"]
                tried.append(f"{run.name} at tolerance {s.tol_gap_rel:g}")
                info.update(clarabel_status=run.name, solve_s=wall)
        if run.status not in ("solved", "infeasible"):
            # near the limit state the feasible set is thin and the interior-point method may
            # stall: retry at a looser tolerance (a static problem got here with λ ≥ 1)
            run = self._run(prog, kind, relaxed=True)
            wall += run.info["solve_s"]
            tried.append(f"{run.name} at tolerance {s.retry_tol:g}")
            info.update(clarabel_status=run.name, solve_s=wall, retried=True)
        return replace(run, info=info, tried=tried)

    def _retry_limit(self, prog: conic_program.ConicProgram, run: Run) -> Run:
        # a limit analysis far from λ = 1 can end NumericalError where one with the retry's stronger
        # static regularization solves (a column of clay on a slab 500 times stronger, λ = 0.25)
        again = self._run(prog, "limit", relaxed=True)
        again.info.update(
            retried=True,
            solve_s=run.info["solve_s"] + again.info["solve_s"],
            first_attempt=f"{run.name} after {run.iterations} iterations",
        )
        return again

    def _beyond_limit(self, problem: Increment, sigma_frozen, tried: list[str]) -> bool:
        """Whether the load multiplier of the (substitute) problem is at or below 1."""
        lim = self.load_multiplier(problem, sigma_frozen)
        lam = lim.info.get("load_multiplier", np.inf if lim.stable else 0.0)
        tried.append(f"load multiplier {lam:.6f}")
        return lam < 1.0 + self.settings.retry_tol

    def _failure(self, run: Run, kind: Kind, prog: conic_program.ConicProgram) -> NumericalFailure:
        if run.status == "solved":
            what = "the limit problem" if kind == "limit" else f"a {kind} increment"
            return NumericalFailure(f"clarabel returned non-finite values ({run.name}) on {what}")
        if kind == "limit":
            return NumericalFailure(f"clarabel ended {run.name} after {run.iterations} iterations on the limit problem")
        return NumericalFailure(
            f"clarabel could not solve a {kind} increment ({prog.A.shape[1]} variables); tried: "
            + "; ".join(run.tried)
            + "; scaled stresses and equilibration throughout"
        )

    # ------------------------------------------------------------------ stability
    def _limit_slopes(
        self, problem: Increment, prog: conic_program.ConicProgram, run: Run
    ) -> tuple[float, float] | None:
        assert run.x is not None and run.z is not None  # a solved limit analysis
        return load_multiplier_slopes(problem, prog, run.x, run.z)


@hookimpl
def pfemkit_solver(name):
    if name == ClarabelBackend.name:
        return ClarabelBackend
