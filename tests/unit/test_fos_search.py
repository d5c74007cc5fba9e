"""The strength-reduction search's Newton signal: dλ/dRF from the duals of a limit analysis."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pfemkit.app.build import build_model
from pfemkit.app.scene import load_scene
from pfemkit.engine.strength_reduction import factor_of_safety
from pfemkit.errors import SceneError

CASE1 = Path(__file__).resolve().parents[2] / "examples" / "case1.toml"


def model(*overrides: str):
    return build_model(load_scene(CASE1, ["mesh.max_area=2.0", *overrides]))


def test_load_multiplier_slopes_match_finite_differences():
    m = model("material.psi=20")
    rf, h = 1.3, 1e-3

    def lam(rfc, rff):
        return m.backend.load_multiplier(m.increment(rfc, rff)).info["load_multiplier"]

    sc, sf = m.backend.load_multiplier(m.increment(rf, rf)).info["load_multiplier_slopes"]
    fd_c = (lam(rf * (1 + h), rf) - lam(rf * (1 - h), rf)) / (math.log1p(h) - math.log1p(-h))
    fd_f = (lam(rf, rf * (1 + h)) - lam(rf, rf * (1 - h))) / (math.log1p(h) - math.log1p(-h))
    assert sc == pytest.approx(fd_c, rel=1e-3)
    assert sf == pytest.approx(fd_f, rel=1e-3)
    # λ is homogeneous of degree -1 in the cohesion factor: dλ/d log RFC = -λ exactly
    assert sc == pytest.approx(-lam(rf, rf), rel=1e-5)


def test_cohesive_slope_fos_is_its_load_multiplier_in_three_solves():
    # φ = 0: λ(RF) = λ(1)/RF exactly, so the FOS is λ(1) and one Newton step from RF 1 lands on it
    m = model("material.phi=0", "material.psi=0", "material.c=5e4")
    lam1 = m.backend.load_multiplier(m.increment(1.0, 1.0)).info["load_multiplier"]
    assert lam1 > 1.1
    res = factor_of_safety(m)
    lo, hi = res.bracket
    assert res.found and lo <= lam1 <= hi and hi - lo <= m.config.strength_reduction.tolerance
    # three trials; the one at the root, λ within the guard of 1, is solved again tight (`verdict_tol`)
    assert len(res.trials) <= 3 and res.solves <= len(res.trials) + 1


def test_associated_search_brackets_the_root_of_lambda():
    m = model("material.psi=20")
    res = factor_of_safety(m)
    lo, hi = res.bracket
    tol = m.config.strength_reduction.tolerance
    assert res.found and hi - lo <= tol
    lam = {t["rf"]: t["margin"] + 1 for t in res.trials}
    assert lam[lo] >= 1.0 > lam[hi]
    assert res.solves <= 5


def test_a_search_started_near_the_fos_brackets_the_same_root_in_fewer_solves():
    m = model("material.psi=20", "mesh.max_area=8.0")
    cold = factor_of_safety(m)
    tol = m.config.strength_reduction.tolerance
    for start in (1.01 * cold.fos, 0.99 * cold.fos):  # from the unstable side and from the stable one
        res = factor_of_safety(m, start=start)
        lo, hi = res.bracket
        lam = {t["rf"]: t["margin"] + 1 for t in res.trials}
        assert res.trials[0]["rf"] == start
        assert res.found and hi - lo <= tol and lam[lo] >= 1.0 > lam[hi]
        assert abs(res.fos - cold.fos) <= tol and res.solves < cold.solves


@pytest.mark.slow
def test_warm_started_nonassociated_search_agrees_with_cold():
    warm = factor_of_safety(model("strength_reduction.warm_start=true"))
    cold = factor_of_safety(model())
    tol = 0.005
    assert warm.found and cold.found
    # both brackets are verified, so they overlap; the FOS differ by less than the tolerance
    assert max(warm.bracket[0], cold.bracket[0]) < min(warm.bracket[1], cold.bracket[1])
    assert abs(warm.fos - cold.fos) < tol
    assert np.isfinite(warm.fos)


def test_cohesion_only_reduction_fos_is_the_load_multiplier():
    # mode "c": λ is homogeneous of degree -1 in the cohesion factor, so λ(RF) = λ(1)/RF at the
    # scene's fixed friction factor and the FOS is λ(1) whatever the friction
    m = model("material.psi=20", 'strength_reduction.mode="c"')
    rff = m.config.reduction.rff
    lam1 = m.backend.load_multiplier(m.increment(1.0, rff)).info["load_multiplier"]
    res = factor_of_safety(m)
    lo, hi = res.bracket
    assert res.found and lo <= lam1 <= hi and hi - lo <= m.config.strength_reduction.tolerance
    assert len(res.trials) <= 3 and res.solves <= len(res.trials) + 1  # as above


class _ScriptedLimits:
    """A backend whose verdicts are known: the associated load multiplier is ASSOC/RF (a cohesive
    slope) and the non-associated slope stands up to LIMIT; a stable non-associated check costs 20
    solves (iterated to convergence), an unstable one 5 (stopped at an infeasible substitute)."""

    name = "scripted"

    def __init__(self, limit: float, assoc: float = 1.3820):
        self.limit, self.assoc = limit, assoc

    def solve(self, problem):
        from pfemkit.plugin.contracts import IncrementResult

        ns = problem.ops.n_components
        return IncrementResult(status="solved", sigma=np.zeros((problem.rfc.size, ns)), du=np.zeros(problem.load.size))

    def stability(self, problem):
        from pfemkit.plugin.contracts import Stability

        rf = float(problem.rfc[0])
        if problem.law.associated:
            lam = self.assoc / rf
            return Stability(stable=lam >= 1.0, margin=lam - 1.0, info={"load_multiplier": lam})
        stable = rf <= self.limit
        return Stability(stable=stable, solves=20 if stable else 5)


@pytest.mark.parametrize("limit", [1.3479, 1.3539, 1.3575, 1.3586, 1.2, 1.05])
def test_nonassociated_search_below_its_associated_bound_steps_down_from_an_unstable_start(limit):
    # the search starts at lo·(1 − 3 tol) of the associated bracket (1.3586 here); where that trial is
    # unstable it steps down by 0.95 tol, 1.9 tol, ... so that the first stable trial closes the bracket
    from dataclasses import replace

    base = model()
    m = replace(base, backend=_ScriptedLimits(limit))
    res = factor_of_safety(m)
    tol = m.config.strength_reduction.tolerance
    lo, hi = res.bracket
    assert res.found and lo <= limit < hi and hi - lo <= tol
    nonassoc = [t for t in res.trials if t["detail"] != "associated counterpart unstable"]
    stable = [t for t in nonassoc if t["stable"]]
    start = res.associated.bracket[0] * (1 - 3 * tol)
    if limit >= start - 0.95 * tol:
        # within one step below the start: one unstable trial, then one stable trial closes it
        assert [t["stable"] for t in nonassoc] == [False, True]
    else:
        # farther below (a wide gap between the associated and non-associated limits): steps of 0.95,
        # 1.9, 3.8 and then 7.6 tol, so that the bracket left to bisect is at most 7.6 tol wide
        first_stable = next(i for i, t in enumerate(nonassoc) if t["stable"])
        walk = [t["rf"] for t in nonassoc[: first_stable + 1]]
        steps = -np.diff(walk) / tol
        assert steps == pytest.approx([0.95 * 2 ** min(k, 3) for k in range(len(steps))], rel=1e-9)
        assert len(stable) <= 4


class _ZeroCohesion(_ScriptedLimits):
    """A slope of zero cohesion: the associated load multiplier is unbounded where the slope stands and
    about 0 where it does not (no margin to interpolate), the non-associated limit is the associated one
    (a planar slip: ψ does not enter), and a stable non-associated check's substitute λ* stays near 1.05."""

    def stability(self, problem):
        from pfemkit.plugin.contracts import Stability

        rf = float(problem.rfc[0])
        if problem.law.associated:
            stable = rf <= self.assoc
            lam = np.inf if stable else 1e-5
            return Stability(stable=stable, margin=lam - 1.0, info={"load_multiplier": lam})
        stable = rf <= self.limit
        info = {"substitute_load_multiplier": 1.05} if stable else {}
        return Stability(stable=stable, margin=0.05 if stable else None, solves=20 if stable else 5, info=info)


class _ZeroCohesionSlopes(_ZeroCohesion):
    """Associated checks of zero cohesion as a limit analysis returns them: where the slope does not stand
    λ is the solver's zero (about 1e-5), with a sensitivity that points just below the trial."""

    def stability(self, problem):
        st = super().stability(problem)
        lam = st.info["load_multiplier"]
        if problem.law.associated and np.isfinite(lam):
            st.info["load_multiplier_slopes"] = (-2500.0 * lam, -2500.0 * lam)
        return st


def test_a_load_multiplier_of_numerical_zero_does_not_steer_the_search():
    # zero cohesion: λ = ∞ where the slope stands, ~0 where it does not; the Newton step and the secant
    # through such λ pointed just below the unstable trial, and the search stepped down by tol/2 at a
    # time (sand, φ = 35°: 24 solves); with both ends known it bisects
    from dataclasses import replace

    base = model()
    m = replace(base, law=base.law.associated_counterpart(), backend=_ZeroCohesionSlopes(0.0, assoc=1.40))
    res = factor_of_safety(m)
    assert res.found and res.bracket[0] <= 1.40 < res.bracket[1]
    lo = hi = None
    for trial in res.trials:
        if lo is not None and hi is not None:
            assert trial["rf"] == pytest.approx(0.5 * (lo + hi), rel=1e-12)
        if trial["stable"]:
            lo = trial["rf"]
        else:
            hi = trial["rf"]


class _SlowMargins(_ZeroCohesion):
    """Non-associated margins that fall too slowly to reach 0 below the limit (λ* − 1 = 0.06 − 0.3·(RF − 1.35),
    as zero-cohesion sand's λ* stays near 1.05 up to its limit)."""

    def stability(self, problem):
        st = super().stability(problem)
        if not problem.law.associated and st.stable:
            st.margin = 0.06 - 0.3 * (float(problem.rfc[0]) - 1.35)
            st.info["substitute_load_multiplier"] = 1.0 + st.margin
        return st


def test_margins_that_put_the_root_beyond_the_unstable_end_aim_just_below_it():
    # two stable trials whose λ* secant reaches 1 far above the unstable end: the next trial is 0.95·tol
    # under that end (it closes the bracket if stable), not the midpoint (zero-cohesion sand: 4 → 3 trials)
    from dataclasses import replace

    m = replace(model(), backend=_SlowMargins(1.399, assoc=1.40))
    res = factor_of_safety(m)
    tol = m.config.strength_reduction.tolerance
    assert res.found and res.bracket[0] <= 1.399 < res.bracket[1]
    nonassoc = [t for t in res.trials if t["detail"] != "associated counterpart unstable"]
    stable = [t["rf"] for t in nonassoc if t["stable"]]
    assert len(stable) >= 3
    hi = res.associated.bracket[1]
    assert stable[2] == pytest.approx(max(hi - 0.95 * tol, 0.5 * (stable[1] + hi)), rel=1e-12)
    assert len(nonassoc) == 3 and res.bracket[1] == hi


def test_the_associated_figure_is_never_below_the_nonassociated_one():
    # the two limits coincide and both searches bisect: the non-associated one ended with its stable end
    # above the associated one's (as zero-cohesion sand did: 1.4034 against 1.4026); the associated
    # bracket then starts there (Radenkovic: the associated limit is at least the non-associated one)
    from dataclasses import replace

    m = replace(model(), backend=_ZeroCohesion(1.40, assoc=1.40))
    res = factor_of_safety(m)
    assoc = res.associated
    assert res.found and assoc is not None and assoc.found
    lo, hi = res.bracket
    assert lo <= 1.40 < hi and assoc.bracket[0] <= 1.40 < assoc.bracket[1]
    assert "raised" in assoc.detail and assoc.bracket == (lo, hi) and assoc.fos == res.fos


class _NearLimit(_ScriptedLimits):
    """Stable non-associated checks report a substitute load multiplier just above 1 (within tol/2),
    as they do just below a non-associated limit."""

    def stability(self, problem):
        st = super().stability(problem)
        if not problem.law.associated and st.stable:
            st.margin = 1e-3
            st.info["substitute_load_multiplier"] = 1.001
        return st


def test_a_bracket_under_two_tolerances_near_the_limit_closes_at_its_midpoint():
    # one step down from the unstable start finds a stable end near the limit with the bracket 1.9·tol
    # wide: its midpoint closes it in one more trial, stable or not
    from dataclasses import replace

    m = replace(model(), backend=_NearLimit(1.3520))
    res = factor_of_safety(m)
    tol = m.config.strength_reduction.tolerance
    nonassoc = [t for t in res.trials if t["detail"] != "associated counterpart unstable"]
    assert [t["stable"] for t in nonassoc][:3] == [False, False, True]
    lo3, hi2 = nonassoc[2]["rf"], nonassoc[1]["rf"]
    assert hi2 - lo3 == pytest.approx(1.9 * tol)
    assert len(nonassoc) == 4 and nonassoc[3]["rf"] == pytest.approx(0.5 * (lo3 + hi2))
    assert res.found and res.bracket[1] - res.bracket[0] <= tol


class _StalledGravity(_ScriptedLimits):
    """The gravity balance stalls (an uncertified answer, as the conic backends return it); stability
    checks answer as `_ScriptedLimits` with a stress field of their own."""

    def solve(self, problem):
        res = super().solve(problem)
        res.status, res.certified = "unstable", False
        res.certificate = "non-associated iteration stalled: change 5.00e-03 after 15 iterations"
        res.info = {"nonassociated_stalled": True, "nonassociated_iterations": 15, "detail": res.certificate}
        return res

    def stability(self, problem):
        st = super().stability(problem)
        if st.stable and not problem.law.associated:
            st.sigma = np.full((problem.rfc.size, problem.ops.n_components), 7.0)
        return st


@pytest.mark.parametrize("limit", [1.03, 0.9])
def test_a_stalled_gravity_balance_is_judged_by_the_stability_check_at_rf_1(limit):
    # a slope a few per cent from its non-associated limit: its gravity balance stalls and is no
    # answer; the check at RF 1 decides, as for every trial: stable, its stress is the initial state;
    # unstable, the reduction starts from zero stress (FOS below 1)
    from dataclasses import replace

    m = replace(model(), backend=_StalledGravity(limit, assoc=1.07))
    res = factor_of_safety(m)
    lo, hi = res.bracket
    assert res.found and lo <= limit < hi
    if limit >= 1.0:
        assert res.sigma0 is not None and np.all(res.sigma0 == 7.0)
        assert res.initial_state.startswith("the stability check at RF 1 (the gravity balance stalled")
    else:
        assert res.sigma0 is None and res.initial_state.startswith("zero stress")


def test_a_gravity_balance_that_does_not_settle_still_stops_the_search():
    # not stalled (the change did not come down near the tolerance): no answer and no verdict to lean
    # on, so the search stops with the balance's own message
    from dataclasses import replace

    from pfemkit.errors import NumericalFailure

    class _Diverging(_StalledGravity):
        def solve(self, problem):
            res = super().solve(problem)
            res.info["nonassociated_stalled"] = False
            return res

    with pytest.raises(NumericalFailure, match="gravity balance"):
        factor_of_safety(replace(model(), backend=_Diverging(1.03, assoc=1.07)))


def test_a_tolerance_below_floating_point_ends_at_the_narrowest_bracket():
    # scenes refuse a tolerance below 1e-6; a script's config is not validated, and a bracket cannot
    # narrow below a few ulps: the search ends there instead of trying forever
    from dataclasses import replace

    m = model("material.psi=20", "mesh.max_area=8.0")
    cfg = m.config.strength_reduction.model_copy(update={"tolerance": 1e-300})
    res = factor_of_safety(replace(m, config=m.config.model_copy(update={"strength_reduction": cfg})))
    lo, hi = res.bracket
    assert res.found and lo < hi <= lo * (1 + 1e-11) and res.solves < 40
    with pytest.raises(SceneError, match="strength_reduction.tolerance"):
        load_scene(CASE1, ["strength_reduction.tolerance=1e-9"])
