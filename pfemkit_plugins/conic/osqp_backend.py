"""QP backend: Mohr–Coulomb discs replaced by inscribed n-gons, solved by OSQP (ADMM).

The yield set becomes linear (`polygonal_cone`), so the static and dynamic increments
are QPs and limit analysis an LP; the answer is on the safe side (smaller yield set,
lower FOS: FOS_n ≥ r·FOS, see `polygonal_cone`). Only materials whose cones are all Q³ qualify.

Scaling is part of the method, not a detail: ADMM's stopping rules and step size ρ are
absolute, and unscaled OSQP stalls at its iteration limit on large problems. The QP is in
conic_program's scaled units (stresses in units of the problem's stress scale, B/h̄, C/c̄)
with every constraint row normalized to unit 2-norm. Equilibrium rows are equalities
(l = u); Δu is recovered from their multipliers (undoing the row scaling).

The OSQP workspace is kept between solves of the same matrices (the substitutes of the
non-associated iteration differ only in the bounds): then only l, u, q are updated and
the solve is warm-started from the previous answer.

osqp is imported only when this backend is used.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import replace
from typing import Literal

import numpy as np
import scipy.sparse as sp
from pydantic import Field

from pfemkit.errors import NumericalFailure
from pfemkit.plugin.contracts import Cone, Increment, MaterialLaw
from pfemkit.plugin.hookspecs import hookimpl
from pfemkit_plugins.conic import conic_program
from pfemkit_plugins.conic.base import ConicBackend, Kind, NonassociatedSettings, Run, RunStatus
from pfemkit_plugins.conic.polygonal_cone import polygon_rows


class OsqpSettings(NonassociatedSettings):
    n_sides: int = Field(
        24,
        ge=3,
        description="sides of the polygon inscribed in each Mohr–Coulomb disc; "
        "FOS low by at most 1 − r, r = min(cos(π/n), tanφ'/tanφ) with sinφ' = cos(π/n) sinφ "
        "(1.1 % for 24 sides at φ = 30°)",
    )
    eps_abs: float = Field(1e-4, gt=0, description="OSQP absolute tolerance (scaled units)")
    eps_rel: float = Field(1e-4, gt=0, description="OSQP relative tolerance")
    eps_prim_inf: float = Field(1e-4, gt=0, description="OSQP primal-infeasibility tolerance")
    eps_dual_inf: float = Field(1e-4, gt=0, description="OSQP dual-infeasibility (unbounded) tolerance")
    max_iter: int = Field(20000, ge=1, description="OSQP iteration limit")
    polish: bool = Field(True, description="OSQP solution polishing (active-set refinement)")
    rho: float = Field(0.1, gt=0, description="initial ADMM step size")
    adaptive_rho: bool = Field(True, description="let OSQP adapt rho")
    sigma: float = Field(1e-6, gt=0, description="ADMM primal regularization")
    alpha: float = Field(1.6, gt=0, lt=2, description="ADMM relaxation")
    scaling: int = Field(10, ge=0, description="OSQP Ruiz equilibration passes")
    time_limit: float = Field(0.0, ge=0, description="seconds per solve, 0 for none")
    stability: Literal["static", "limit"] = Field(
        "static",
        description="how stability is judged for associated flow: 'static' = the static QP is feasible, "
        "'limit' = the limit-analysis LP gives λ ≥ 1 (ADMM converges poorly on it: see docs/backends.md)",
    )
    stability_max_iter: int = Field(
        4000,
        ge=1,
        description="iteration limit of a stability check; a static QP that has not converged by then "
        "is taken as unstable (safe side)",
    )
    warm_start: bool = Field(True, description="reuse the workspace and last answer when only bounds change")
    verbose: bool = False


_STATUS: dict[str, RunStatus] = {
    "solved": "solved",
    "solved inaccurate": "solved",
    "primal infeasible": "infeasible",
    "primal infeasible inaccurate": "infeasible",
    "dual infeasible": "unbounded",
    "dual infeasible inaccurate": "unbounded",
    "maximum iterations reached": "stalled",
}


def _digest(*arrays) -> str:
    h = hashlib.blake2b(digest_size=16)
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


class QP:
    """min ½xᵀPx + qᵀx, l ≤ Ax ≤ u with the first n_eq rows equalities; rows unit-norm."""

    def __init__(self, prog: conic_program.ConicProgram, problem: Increment, cones, n_sides: int):
        ns = problem.ops.n_components
        n_cols = prog.A.shape[1]
        A_eq = prog.A[: prog.n_eq]
        b_eq = prog.b[: prog.n_eq]
        d = 1.0 / np.sqrt(np.asarray(A_eq.multiply(A_eq).sum(axis=1)).ravel())
        A_poly, u_poly = polygon_rows(cones, problem.ops.n_stress_nodes, ns, prog.S, n_sides, n_cols)
        self.A = sp.vstack([sp.diags(d) @ A_eq, A_poly], format="csc")
        self.l = np.concatenate([d * b_eq, np.full(u_poly.size, -np.inf)])
        self.u = np.concatenate([d * b_eq, u_poly])
        self.P = prog.P if prog.P.nnz else sp.csc_matrix((n_cols, n_cols))
        self.q = prog.q
        self.row_scale = d
        self.prog = prog

    def key(self) -> str:
        return _digest(self.P.indptr, self.P.indices, self.P.data, self.A.indptr, self.A.indices, self.A.data)

    def eq_dual(self, y: np.ndarray) -> np.ndarray:
        """Multipliers of the unscaled equilibrium rows (Clarabel's z sign convention)."""
        return self.row_scale * y[: self.row_scale.size]

    def sigma(self, x: np.ndarray, ns: int) -> np.ndarray:
        return self.prog.sigma(x, ns)

    def displacement_from_dual(self, z: np.ndarray, n_dofs: int) -> np.ndarray:
        return self.prog.displacement_from_dual(z, n_dofs)


class OsqpBackend(ConicBackend[QP]):
    name = "osqp"
    _checks_repeat_solves = False  # a check has its own iteration limit (`_run_increment`)
    Settings = OsqpSettings
    CLOCK = {"solve_s": 0.0, "setup_s": 0.0, "osqp_iterations": 0, "osqp_solves": 0}

    def __init__(self, settings):
        super().__init__(settings)
        self._workspace: tuple[str, object] | None = None

    def check_material(self, law: MaterialLaw) -> str | None:
        reason = super().check_material(law)
        if reason:
            return reason
        one = np.ones(law.bound_nodes or 1)  # a law bound to a mesh (several materials) is evaluated on it
        dims = sorted({c.dim for c in law.cones(one, one)})
        if law.n_components != 3 or dims != [3]:
            cones = " and ".join(f"Q^{k}" for k in dims)
            return (
                f"backend 'osqp' replaces Q³ (Mohr–Coulomb) cones by polygons; material {law.name!r} "
                f"has {law.n_components} stress components and {cones} cones (use backend 'clarabel' or 'cvxpy')"
            )
        return None

    def _osqp_settings(self) -> dict:
        s = self.settings
        out = dict(
            eps_abs=s.eps_abs,
            eps_rel=s.eps_rel,
            eps_prim_inf=s.eps_prim_inf,
            eps_dual_inf=s.eps_dual_inf,
            max_iter=s.max_iter,
            polishing=s.polish,
            rho=s.rho,
            adaptive_rho=s.adaptive_rho,
            sigma=s.sigma,
            alpha=s.alpha,
            scaling=s.scaling,
            warm_starting=s.warm_start,
            verbose=s.verbose,
        )
        if s.time_limit > 0:
            out["time_limit"] = s.time_limit
        return out

    def _program(self, problem: Increment, cones: list[Cone], kind: Kind) -> QP:
        prog = conic_program.build(problem, cones, kind)
        return QP(prog, problem, cones, self.settings.n_sides)

    def _run(self, qp: QP, kind: Kind, gap: float | None = None, *, max_iter: int | None = None) -> Run:
        """`gap` is not used: ADMM has no duality-gap tolerance to loosen."""
        import osqp

        max_iter = max_iter or self.settings.max_iter
        t0 = time.perf_counter()
        key = qp.key() if self.settings.warm_start else None
        if self._workspace is not None and key is not None and self._workspace[0] == key:
            solver = self._workspace[1]
            solver.update(q=qp.q, l=qp.l, u=qp.u)
            solver.update_settings(max_iter=max_iter)
        else:
            solver = osqp.OSQP()
            settings = dict(self._osqp_settings(), max_iter=max_iter)
            solver.setup(P=sp.triu(qp.P, format="csc"), q=qp.q, A=qp.A, l=qp.l, u=qp.u, **settings)
            self._workspace = (key, solver) if key is not None else None
        setup = time.perf_counter() - t0
        t1 = time.perf_counter()
        res = solver.solve(raise_error=False)
        wall = time.perf_counter() - t1
        status = res.info.status
        info = {
            "osqp_status": status,
            "osqp_iterations": int(res.info.iter),
            "setup_s": setup,
            "solve_s": wall,
            "n_sides": self.settings.n_sides,
            "polish": int(res.info.status_polish),
        }
        self._count(setup_s=setup, solve_s=wall, osqp_iterations=int(res.info.iter), osqp_solves=1)
        return Run(
            status=_STATUS.get(status, "failed"),
            name=status,
            x=res.x,
            z=None if res.y is None else qp.eq_dual(res.y),
            iterations=int(res.info.iter),
            info=info,
        )

    def _failure(self, run: Run, kind: Kind, qp: QP) -> NumericalFailure:
        s = self.settings
        return NumericalFailure(
            f"osqp ended {run.name!r} after {run.iterations} iterations on a {kind} problem "
            f"({qp.A.shape[1]} variables, {qp.A.shape[0]} rows, n_sides {s.n_sides}, eps {s.eps_abs:g}/{s.eps_rel:g}); tried: scaled stresses, unit-norm rows, OSQP equilibration"
            + (", adaptive rho" if s.adaptive_rho else "")
        )

    # ------------------------------------------------------------------ increments
    def _run_increment(
        self,
        qp: QP,
        kind: Kind,
        problem: Increment,
        sigma_frozen: np.ndarray | None,
        gap: float | None,
        session: None,
        checking: bool,
    ) -> Run:
        """A stability check (`checking`) has its own iteration limit, and not converging counts as unstable."""
        run = self._run(qp, kind, max_iter=self.settings.stability_max_iter if checking else None)
        if checking and run.status == "stalled":
            # near collapse the admissible set is thin and ADMM stalls, as a displacement code
            # stops converging: taken as failure, which errs on the safe side
            run.info["detail"] = f"osqp did not converge in {run.iterations} iterations: taken as unstable"
            return replace(run, status="infeasible")
        return run

    # ------------------------------------------------------------------ stability
    def _associated_by_limit(self) -> bool:
        return self.settings.stability == "limit"

    def _limit_info(self, run: Run) -> dict:
        return run.info

    def _limit_label(self) -> str:
        return f" ({self.settings.n_sides}-gon)"


@hookimpl
def pfemkit_solver(name):
    if name == OsqpBackend.name:
        return OsqpBackend
