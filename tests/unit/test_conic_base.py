"""The conic backends' base on a toy adapter: only `_program` and `_run`, answers known by hand.

The toy program's stress map is σ(σ̃) = C − σ̃ (the damped non-associated iteration lands on C/2
in two passes, see test_nonassociated_iteration) and its load multiplier is λ = 2/RF, so what
the base makes of the runs - increments, verdicts, margins, clocks, failures - is checked exactly.
"""

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest

from pfemkit.errors import NumericalFailure
from pfemkit.plugin.contracts import PluginSettings
from pfemkit_plugins.conic.base import ConicBackend, Run

C = np.array([[2.0, -1.0, 0.5], [1.0, 3.0, -0.25]])
Z = np.array([0.5, -0.25, 1.0, 2.0])  # equilibrium multipliers: Δu = −z


class ToySettings(PluginSettings):
    nonassociated_tol: float = 1e-12
    nonassociated_max_iter: int = 10
    nonassociated_anderson: int = 0
    limit_tol: float = 1e-6


@dataclass
class ToyProgram:
    rf: float
    frozen: np.ndarray | None

    def sigma(self, x, ns):
        return x[: C.size].reshape(-1, ns)

    def displacement_from_dual(self, z, n_dofs):
        return -z[:n_dofs]


class ToyLaw:
    def __init__(self, associated):
        self.associated = associated

    def cones(self, rfc, rff, sigma_frozen=None):
        return [float(rfc[0]), sigma_frozen]  # what the toy program is built from


class Toy(ConicBackend[ToyProgram]):
    name = "toy"
    Settings = ToySettings
    CLOCK = {"toy_solves": 0}

    def __init__(self, settings, status="solved"):
        super().__init__(settings)
        self.status, self.calls = status, []

    def _program(self, problem, cones, kind):
        return ToyProgram(*cones)

    def _run(self, prog, kind, gap=None):
        self.calls.append((kind, gap))
        self._count(toy_solves=1)
        if kind == "limit":
            x = np.r_[C.ravel(), 2.0 / prog.rf]
        elif prog.rf > 2.0:
            return Run("infeasible", "no", None, None, 1, {"toy": kind})
        else:
            x = (C if prog.frozen is None else C - prog.frozen).ravel()
        return Run(self.status, self.status, x, Z, 3, {"toy": kind})


def problem(rf, associated=True):
    return SimpleNamespace(
        law=ToyLaw(associated),
        rfc=np.full(2, rf),
        rff=np.full(2, rf),
        dt=None,
        sigma0=np.zeros_like(C),
        sigma_guess=None,
        ops=SimpleNamespace(n_components=3),
        load=np.zeros(Z.size),
    )


def test_solve_an_associated_and_a_nonassociated_increment():
    toy = Toy(ToySettings())
    res = toy.solve(problem(1.0))
    assert res.status == "solved" and res.iterations == 3
    np.testing.assert_array_equal(res.sigma, C)
    np.testing.assert_array_equal(res.du, -Z)
    assert res.info == {"toy": "static", "toy_solves": 1}

    res = toy.solve(problem(1.0, associated=False))
    # the associated start, then passes at σ̃ = C (σ = 0) and, damped, at C/2 (σ = C/2: converged)
    np.testing.assert_array_equal(res.sigma, C / 2)
    assert res.info["nonassociated_iterations"] == 2 and res.info["toy_solves"] == 3  # clock reset per call
    assert toy.solve(problem(2.5)).status == "unstable"


def test_load_multiplier_and_its_statuses():
    toy = Toy(ToySettings())
    st = toy.load_multiplier(problem(1.6))
    assert st.stable and st.margin == pytest.approx(0.25) and st.detail == "load multiplier 1.25000"
    assert st.info == {"toy": "limit", "iterations": 3, "load_multiplier": 1.25}
    np.testing.assert_array_equal(st.mechanism, -Z)
    assert toy.calls[-1] == ("limit", 1e-6)  # limit analyses at `limit_tol`
    assert not toy.load_multiplier(problem(2.5)).stable
    unbounded = Toy(ToySettings(), status="unbounded").load_multiplier(problem(1.0))
    assert unbounded.stable and unbounded.margin == np.inf
    none = Toy(ToySettings(), status="infeasible").load_multiplier(problem(1.0))
    assert not none.stable and none.margin == -1.0


def test_stability_associated_by_limit_and_nonassociated_by_iteration():
    toy = Toy(ToySettings())
    assert toy.stability(problem(1.6)).detail == "load multiplier 1.25000"
    st = toy.stability(problem(1.6, associated=False))
    assert st.stable and st.solves == 3  # two passes and the substitute's limit analysis
    assert st.detail == "non-associated iteration converged in 2 iterations; substitute load multiplier 1.25000"
    assert st.info["toy_solves"] == 3  # the passes (the substitute's limit analysis has its own clock)
    unstable = toy.stability(problem(2.5, associated=False))
    assert not unstable.stable and unstable.margin is None


def test_hooks_a_static_check_and_a_session_per_iteration():
    seen = []

    class Checked(Toy):
        def _associated_by_limit(self):
            return False

        def _session(self):
            return object()

        def _run_increment(self, prog, kind, problem, sigma_frozen, gap, session, checking):
            seen.append((session, checking))
            return super()._run_increment(prog, kind, problem, sigma_frozen, gap, session, checking)

    toy = Checked(ToySettings())
    st = toy.stability(problem(1.6))
    assert st.stable and st.detail == "static problem feasible" and st.margin is None
    assert toy.calls == [("static", None)] and seen[-1][1] is True
    assert not toy.stability(problem(2.5)).stable
    seen.clear()
    toy.solve(problem(1.0, associated=False))
    toy.solve(problem(1.0, associated=False))
    sessions = [s for s, _ in seen]
    assert len(set(map(id, sessions[:3]))) == 1 and sessions[3] is not sessions[0]  # one per increment
    assert not any(checking for _, checking in seen)


def test_failures():
    with pytest.raises(NumericalFailure, match="toy ended 'failed' after 3 iterations on a static problem"):
        Toy(ToySettings(), status="failed").solve(problem(1.0))
    with pytest.raises(NumericalFailure, match="on a limit problem"):
        Toy(ToySettings(), status="stalled").load_multiplier(problem(1.0))

    class NotFinite(Toy):
        def _run(self, prog, kind, gap=None):
            run = super()._run(prog, kind, gap)
            run.x = np.full_like(run.x, np.nan)
            return run

    with pytest.raises(NumericalFailure):
        NotFinite(ToySettings()).solve(problem(1.0))


class ScreeningSettings(ToySettings):
    verdict_tol: float = 1e-4


def test_associated_verdicts_are_screened_at_verdict_tol_and_solved_again_near_one():
    toy = Toy(ScreeningSettings())
    clear = toy.stability(problem(1.6))  # λ = 1.25: one limit analysis at verdict_tol
    assert clear.stable and clear.solves == 1 and toy.calls == [("limit", 1e-4)]
    toy.calls.clear()
    near = toy.stability(problem(2.0 / 1.0004))  # |λ − 1| = 4e-4 ≤ 5 × 1e-4: again at limit_tol
    assert near.stable and near.solves == 2 and toy.calls == [("limit", 1e-4), ("limit", 1e-6)]
    assert near.info["screened_load_multiplier"] == pytest.approx(1.0004)
    toy.calls.clear()
    toy.stability(problem(1.6, associated=False))  # non-associated: λ* of the substitute at limit_tol
    assert toy.calls[-1] == ("limit", 1e-6)
    off = Toy(ScreeningSettings(verdict_tol=1e-6))  # at or below limit_tol: no screening
    off.stability(problem(1.6))
    assert off.calls == [("limit", 1e-6)]
