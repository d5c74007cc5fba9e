"""Conic backend: the incremental problem as an SOCP, handed to Clarabel directly.

P, q, A, b and the cone list are assembled with scipy.sparse (`conic_program`); cvxpy is
not on this path. Infeasibility of the static problem is a result ("unstable"), found
either from Clarabel's certificate or, for strength reduction, from the limit-analysis
load multiplier λ (stable ⇔ λ ≥ 1), which stays a well-posed bounded problem right up
to collapse where an infeasibility certificate is least reliable.
"""

from __future__ import annotations

import functools
import time
from typing import Literal

import numpy as np
from pydantic import Field

from pfemkit.engine.nonassociated import iteration_stability, solve_increment, solve_nonassociated
from pfemkit.errors import NumericalFailure
from pfemkit.plugin.contracts import Increment, IncrementResult, PluginSettings, SolverBackend, Stability
from pfemkit.plugin.hookspecs import hookimpl
from pfemkit_plugins.conic import conic_program
from pfemkit_plugins.conic.limit_sensitivity import load_multiplier_slopes


class ClarabelSettings(PluginSettings):
    tol_gap_abs: float = Field(1e-8, gt=0, description="Clarabel absolute duality-gap tolerance (scaled units)")
    tol_gap_rel: float = Field(1e-8, gt=0, description="Clarabel relative duality-gap tolerance")
    tol_feas: float = Field(1e-8, gt=0, description="Clarabel feasibility tolerance")
    tol_infeas_abs: float = Field(1e-8, gt=0, description="Clarabel infeasibility-certificate tolerance")
    max_iter: int = Field(200, ge=1, description="Clarabel interior-point iteration limit")
    direct_solve_method: Literal["qdldl", "faer"] = Field(
        "qdldl", description="sparse LDLᵀ factorization; qdldl was faster on 2 cores"
    )
    equilibrate: bool = Field(True, description="Clarabel's Ruiz equilibration")
    refinement: bool = Field(
        True,
        description="Clarabel's iterative refinement of each KKT solve at the full tolerance (inexact "
        "non-associated passes skip it): without it an elastic gravity balance was good to 2.6e-6 of the stress "
        "scale instead of 7e-9; plastic answers, good to ~6e-5 at gap 1e-8 anyway, did not change",
    )
    refinement_tol: float = Field(
        1e-8,
        gt=0,
        description="with `refinement`: relative and absolute tolerance of Clarabel's iterative "
        "refinement of each KKT solve: Clarabel's own 1e-13/1e-12 cost 15 % of a Case 2 dynamic step (3.16 s against 2.67 s) for "
        "the same iterations and answer; 1e-6 was faster still but moved stresses by 5e-5 relative",
    )
    time_limit: float = Field(0.0, ge=0, description="seconds per solve, 0 for none")
    verbose: bool = False
    retry_tol: float = Field(1e-6, gt=0, description="tolerance of the one retry after a stalled solve")
    stall_iter: int = Field(
        50,
        ge=1,
        description="static solves: iterations after which the load multiplier decides whether the "
        "problem is infeasible before any retry (a near-limit infeasible substitute took 139 iterations, "
        "9 s, to its certificate on Case 1; feasible ones take 10-30)",
    )
    limit_tol: float = Field(
        1e-6,
        gt=0,
        description="duality-gap and feasibility tolerance of limit analyses (load multipliers, FOS "
        "trials): λ to about 1e-6 (Case 1 near the limit: λ within 7e-7 of the 1e-8 answer in 23-24 instead of "
        "29-36 interior-point iterations, several of which ended AlmostSolved at 1e-8)",
    )
    nonassociated_tol: float = Field(2e-3, gt=0, description="non-associated iteration: relative stress change to stop")
    nonassociated_max_iter: int = Field(30, ge=1, description="non-associated iteration limit")
    inexact_passes: bool = Field(
        True,
        description="non-associated iteration: passes stop at a duality gap of 0.1·(last change)² "
        "(at most 1e-4, at least the tolerances above) instead of the full tolerance",
    )
    nonassociated_anderson: int = Field(
        5,
        ge=0,
        description="Anderson mixing depth of the non-associated iteration of dynamic increments (static checks iterate damped, without it)",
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


_SOLVED = ("Solved", "AlmostSolved")
_INFEASIBLE = ("PrimalInfeasible", "AlmostPrimalInfeasible")


def _status_name(status) -> str:
    return str(status).split(".")[-1]


class ClarabelBackend(SolverBackend):
    name = "clarabel"
    Settings = ClarabelSettings
    requires = "cone"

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

    def _run(
        self,
        prog: conic_program.ConicProgram,
        relaxed: bool = False,
        reuse: _Reuse | None = None,
        max_iter: int | None = None,
        gap: float | None = None,
    ):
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
        sol = solver.solve()
        wall = time.perf_counter() - t0
        return sol, _status_name(sol.status), wall

    # ------------------------------------------------------------------ increments
    def _solve_associated(
        self, problem: Increment, sigma_frozen=None, reuse: _Reuse | None = None, gap: float | None = None
    ) -> IncrementResult:
        law = problem.law
        cones = law.cones(problem.rfc, problem.rff, sigma_frozen)
        kind = "static" if problem.dt is None else "dynamic"
        prog = conic_program.build(problem, cones, kind)
        stall = min(self.settings.stall_iter, self.settings.max_iter) if kind == "static" else None
        sol, status, wall = self._run(prog, reuse=reuse, max_iter=stall, gap=gap)
        info = {"clarabel_status": status, "solve_s": wall}
        tried = [f"{status} at tolerance {max(self.settings.tol_gap_rel, gap or 0):g}"]
        if status not in _SOLVED + _INFEASIBLE and stall is not None:
            # slow near the limit state: ask the load multiplier first (one well-posed solve)
            if self._beyond_limit(problem, sigma_frozen, tried):
                info["detail"] = "static problem at or beyond its limit load (" + "; ".join(tried) + ")"
                return IncrementResult(status="unstable", iterations=sol.iterations, info=info)
            if stall < self.settings.max_iter:
                sol, status, wall2 = self._run(prog)
                wall += wall2
                tried.append(f"{status} at tolerance {self.settings.tol_gap_rel:g}")
                info.update(clarabel_status=status, solve_s=wall)
        if status not in _SOLVED + _INFEASIBLE:
            # near the limit state the feasible set is thin and the interior-point method may
            # stall: retry at a looser tolerance (a static problem got here with λ ≥ 1)
            sol, status, wall2 = self._run(prog, relaxed=True)
            wall += wall2
            tried.append(f"{status} at tolerance {self.settings.retry_tol:g}")
            info.update(clarabel_status=status, solve_s=wall, retried=True)
        if status in _INFEASIBLE:
            return IncrementResult(status="unstable", iterations=sol.iterations, info=info)
        if status not in _SOLVED:
            raise NumericalFailure(
                f"clarabel could not solve a {kind} increment ({prog.A.shape[1]} variables); tried: "
                + "; ".join(tried)
                + "; scaled stresses and equilibration throughout"
            )
        x = np.asarray(sol.x)
        z = np.asarray(sol.z)
        if not np.all(np.isfinite(x)):
            raise NumericalFailure(f"clarabel returned non-finite values ({status}) on a {kind} increment")
        ns = problem.ops.n_components
        sigma = prog.sigma(x, ns)
        n_dofs = problem.load.size
        du = prog.displacement_from_dual(z, n_dofs)
        return IncrementResult(status="solved", sigma=sigma, du=du, iterations=sol.iterations, info=info)

    def _beyond_limit(self, problem: Increment, sigma_frozen, tried: list[str]) -> bool:
        """Whether the load multiplier of the (substitute) problem is at or below 1."""
        lim = self.load_multiplier(problem, sigma_frozen)
        lam = lim.info.get("load_multiplier", np.inf if lim.stable else 0.0)
        tried.append(f"load multiplier {lam:.6f}")
        return lam < 1.0 + self.settings.retry_tol

    def solve(self, problem: Increment) -> IncrementResult:
        # one Clarabel solver serves all substitutes of a non-associated iteration
        return solve_increment(problem, functools.partial(self._solve_associated, reuse=_Reuse()), self.settings)

    # ------------------------------------------------------------------ stability
    def load_multiplier(self, problem: Increment, sigma_frozen=None) -> Stability:
        """Limit analysis: the largest λ with Bᵀσ = λ f, σ ∈ K; the mechanism is its dual."""
        cones = problem.law.cones(problem.rfc, problem.rff, sigma_frozen)
        prog = conic_program.build(problem, cones, "limit")
        sol, status, wall = self._run(prog, gap=self.settings.limit_tol)
        info = {"clarabel_status": status, "solve_s": wall, "iterations": sol.iterations}
        if status in ("DualInfeasible", "AlmostDualInfeasible"):
            return conic_program.limit_stability(np.inf, info)
        if status in ("PrimalInfeasible", "AlmostPrimalInfeasible"):
            return conic_program.limit_stability(None, info)
        if status not in ("Solved", "AlmostSolved"):
            raise NumericalFailure(f"clarabel ended {status} after {sol.iterations} iterations on the limit problem")
        x = np.asarray(sol.x)
        if sigma_frozen is None and problem.law.associated:
            # the Newton signal of the strength-reduction search (limit_sensitivity)
            info["load_multiplier_slopes"] = load_multiplier_slopes(problem, prog, x, np.asarray(sol.z))
        return conic_program.limit_stability(
            float(x[-1]),
            info,
            sigma=prog.sigma(x, problem.ops.n_components),
            mechanism=prog.displacement_from_dual(np.asarray(sol.z), problem.load.size),
        )

    def stability(self, problem: Increment) -> Stability:
        if problem.law.associated:
            return self.load_multiplier(problem)
        s = self.settings
        result, history = solve_nonassociated(
            problem,
            functools.partial(self._solve_associated, reuse=_Reuse()),
            s.nonassociated_tol,
            s.nonassociated_max_iter,
            s.nonassociated_anderson,
            inexact=s.inexact_passes,
        )
        return iteration_stability(
            result,
            history,
            f"non-associated iteration converged in {len(history)} iterations",
            substitute_limit=lambda frozen: self.load_multiplier(problem, frozen),
        )


@hookimpl
def pfemkit_solver(name):
    if name == ClarabelBackend.name:
        return ClarabelBackend
