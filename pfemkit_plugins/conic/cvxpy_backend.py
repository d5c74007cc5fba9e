"""Conic backend through cvxpy: the same SOCP as `clarabel`, with a selectable solver.

The program comes from `conic_program.build` (scaled units, the clarabel backend's rows)
and is written as a cvxpy problem with constant data, one per solve. cvxpy Parameters for
the parts that change between solves (load, cone offsets h of the non-associated
iteration) are not used: the parametrized tensor grows as variables × parameter entries,
far beyond the constant-data program (docs/backends.md). Each run of equal-size cones is
one vectorized `cp.SOC(t, X, axis=0)` (column i of X is node i), not one constraint per
node. Canonicalization and solve times are reported apart (`canon_s`, `solve_s`).

cvxpy is imported only when this backend is used.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np
import scipy.sparse as sp
from pydantic import Field, field_validator

from pfemkit.errors import NumericalFailure
from pfemkit.plugin.contracts import Cone, Increment
from pfemkit.plugin.hookspecs import hookimpl
from pfemkit_plugins.conic import conic_program
from pfemkit_plugins.conic.base import ConicBackend, Kind, NonassociatedSettings, Run, RunStatus

# options the backend sets unless the scene gives its own (`solver_options`)
DEFAULT_OPTIONS: dict[str, dict[str, Any]] = {
    # qdldl explicitly (cvxpy's automatic choice, faer at larger sizes, was slower and inaccurate here),
    # and the clarabel backend's refinement tolerance, so that the two compare like for like
    "CLARABEL": {
        "direct_solve_method": "qdldl",
        "tol_gap_abs": 1e-8,
        "tol_gap_rel": 1e-8,
        "tol_feas": 1e-8,
        "max_iter": 200,
        "iterative_refinement_reltol": 1e-8,
        "iterative_refinement_abstol": 1e-8,
    },
    "SCS": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 200000},
    "ECOS": {"abstol": 1e-8, "reltol": 1e-8, "feastol": 1e-8, "max_iters": 200},
}


def soc_solvers() -> list[str]:
    """Installed cvxpy solvers that accept second-order cones."""
    import cvxpy as cp
    from cvxpy.constraints import SOC
    from cvxpy.reductions.solvers.defines import SOLVER_MAP_CONIC

    return [
        s for s in cp.installed_solvers() if s in SOLVER_MAP_CONIC and SOC in SOLVER_MAP_CONIC[s].SUPPORTED_CONSTRAINTS
    ]


class CvxpySettings(NonassociatedSettings):
    solver: str = Field("CLARABEL", description="cvxpy solver name (CLARABEL, SCS, ECOS, MOSEK, ... where installed)")
    solver_options: dict[str, Any] = Field(
        default_factory=dict, description="keyword options for the solver, over the backend's defaults"
    )
    verbose: bool = False
    limit_tol: float = Field(
        1e-6,
        gt=0,
        description="with solver CLARABEL: duality-gap and feasibility tolerance of limit analyses, "
        "as in the clarabel backend; other solvers use their own tolerance",
    )
    inexact_passes: bool = Field(
        True,
        description="with solver CLARABEL: non-associated passes stop at a duality gap of 0.1·(last change)² "
        "(at most 1e-4), as in the clarabel backend; other solvers solve every pass at their own tolerance",
    )

    @field_validator("solver")
    @classmethod
    def _installed(cls, v: str) -> str:
        name = v.upper()
        ok = soc_solvers()
        if name not in ok:
            raise ValueError(
                f"{v!r} is not an installed cvxpy solver for second-order cones (installed: {', '.join(ok)})"
            )
        return name


def cvxpy_problem(prog: conic_program.ConicProgram):
    """The conic program as a cvxpy problem: (problem, x, equilibrium constraint).

    Each run of equal-size cones is one `cp.SOC(t, X, axis=0)` (a run of half-spaces one
    inequality): rows are node-major
    (node i, component j at row i·k + j), so row slices with step k give t and X.
    """
    import cvxpy as cp

    A = prog.A.tocsr()
    x = cp.Variable(A.shape[1])
    eq = A[: prog.n_eq] @ x == prog.b[: prog.n_eq]
    constraints = [eq]
    r = prog.n_eq
    for k, n in conic_program.cone_runs(prog.cone_dims):
        rows, b = A[r : r + n * k], prog.b[r : r + n * k]
        parts = [b[c::k] - rows[c::k] @ x for c in range(k)]
        constraints.append(parts[0] >= 0 if k == 1 else cp.SOC(parts[0], cp.vstack(parts[1:]), axis=0))
        r += n * k
    cost = prog.q @ x
    if prog.P.nnz:
        P = prog.P + prog.P.T - sp.diags(prog.P.diagonal())  # conic_program stores the upper triangle
        cost = 0.5 * cp.quad_form(x, cp.psd_wrap(P.tocsc())) + cost
    return cp.Problem(cp.Minimize(cost), constraints), x, eq


_STATUS: dict[str, RunStatus] = {
    "optimal": "solved",
    "optimal_inaccurate": "solved",
    "infeasible": "infeasible",
    "infeasible_inaccurate": "infeasible",
    "unbounded": "unbounded",
    "unbounded_inaccurate": "unbounded",
    "user_limit": "stalled",
}


class CvxpyBackend(ConicBackend[conic_program.ConicProgram]):
    name = "cvxpy"
    Settings = CvxpySettings
    CLOCK = {"canon_s": 0.0, "solve_s": 0.0, "cvxpy_solves": 0}

    def _options(self, gap: float | None = None) -> dict[str, Any]:
        s = self.settings
        out = {**DEFAULT_OPTIONS.get(s.solver, {}), **s.solver_options}
        if gap is not None and s.solver == "CLARABEL" and gap > out.get("tol_gap_rel", 1e-8):
            # an inexact non-associated pass, as the clarabel backend solves it
            for key in ("tol_gap_abs", "tol_gap_rel", "tol_feas"):
                out[key] = max(out.get(key, 1e-8), gap)
            out["iterative_refinement_enable"] = False
        return out

    def _program(self, problem: Increment, cones: list[Cone], kind: Kind) -> conic_program.ConicProgram:
        return conic_program.build(problem, cones, kind)

    def _run(self, prog: conic_program.ConicProgram, kind: Kind, gap: float | None = None) -> Run:
        import cvxpy as cp

        s = self.settings
        t0 = time.perf_counter()
        problem, x, eq = cvxpy_problem(prog)
        build_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        try:
            with warnings.catch_warnings():  # "may be inaccurate": the status goes to info instead
                warnings.simplefilter("ignore", UserWarning)
                problem.solve(solver=s.solver, verbose=s.verbose, **self._options(gap))
        except cp.error.SolverError as exc:
            raise NumericalFailure(
                f"cvxpy solver {s.solver} failed on a {kind} increment ({prog.A.shape[1]} variables, "
                f"options {self._options()}): {exc}; tried: scaled stresses (conic_program)"
            ) from exc
        wall = time.perf_counter() - t1
        canon = float(problem.compilation_time or 0.0)
        stats = problem.solver_stats
        iterations = int(stats.num_iters or 0) if stats is not None else 0
        info = {
            "cvxpy_status": problem.status,
            "solver": s.solver,
            "canon_s": build_s + canon,  # building the expressions + cvxpy's compilation
            "solve_s": wall - canon,  # the solver with its interface
        }
        self._count(canon_s=info["canon_s"], solve_s=info["solve_s"], cvxpy_solves=1)
        # cvxpy's dual of `A x == b` enters the Lagrangian as +yᵀ(A x − b), Clarabel's z
        # as −zᵀ(b − A x): the same sign, so z = y
        y = eq.dual_value
        return Run(
            status=_STATUS.get(problem.status, "failed"),
            name=problem.status,
            x=x.value,
            z=None if y is None else np.asarray(y),
            iterations=iterations,
            info=info,
        )

    def _failure(self, run: Run, kind: Kind, prog: conic_program.ConicProgram) -> NumericalFailure:
        return NumericalFailure(
            f"cvxpy solver {self.settings.solver} ended {run.name!r} on a {kind} problem ({prog.A.shape[1]} variables, "
            f"options {self._options()}); tried: scaled stresses (conic_program)"
        )


@hookimpl
def pfemkit_solver(name):
    if name == CvxpyBackend.name:
        return CvxpyBackend
