"""Limit analyses stopped at their verdict (clarabel `verdict_tol`): λ at the loose tolerance is within the
accuracy the guard assumes (`conic.base.VERDICT_GUARD`), a verdict is the tight one's, and a λ too near
1 for the loose tolerance is taken to `limit_tol` in the same solve."""

import numpy as np
import pytest

import pfemkit
from pfemkit.app.build import build_model
from pfemkit_plugins.conic.base import VERDICT_GUARD


@pytest.fixture(scope="module")
def case2():
    return build_model(pfemkit.load_scene("examples/case2.toml", {"material.psi": 30.0, "mesh.max_area": 0.5}))


def test_loose_multipliers_are_as_accurate_as_the_guard_assumes(case2):
    backend, settings = case2.backend, case2.backend.settings
    assert settings.verdict_tol > settings.limit_tol  # as shipped
    for rf in np.linspace(1.3, 2.2, 10):  # below about 1.2 λ is unbounded (φ = 30° above the 26.6° slope)
        problem = case2.increment(rf, rf)
        tight = backend.load_multiplier(problem)
        loose = backend.load_multiplier(problem, tol=settings.verdict_tol)
        lam = tight.info["load_multiplier"]
        # about t/2 near λ = 1 (a tenth of the guard), and within the guard far from it (3.5 t·λ at
        # λ = 16), where the verdict is clear anyway
        error = abs(loose.info["load_multiplier"] - lam) / (VERDICT_GUARD * settings.verdict_tol * max(lam, 1.0))
        assert error <= (0.1 if 0.8 < lam < 1.25 else 1.0)
        verdict = backend.stability(problem)
        assert verdict.stable == tight.stable and verdict.solves == 1
        assert verdict.info["verdict_at"] == settings.verdict_tol  # λ here is far enough from 1
        assert verdict.info["iterations"] < tight.info["iterations"]


def test_a_multiplier_near_one_is_solved_to_limit_tol_in_the_same_solve(case2):
    backend, settings = case2.backend, case2.backend.settings

    def log_lam(rf: float) -> float:
        return float(np.log(backend.load_multiplier(case2.increment(rf, rf)).info["load_multiplier"]))

    (a, fa), (b, fb) = (1.9, log_lam(1.9)), (2.0, log_lam(2.0))
    for _ in range(3):  # secant steps in log RF to the root of log λ
        a, fa, b = b, fb, float(np.exp(np.log(b) - fb * (np.log(b) - np.log(a)) / (fb - fa)))
        fb = log_lam(b)
    root = b
    problem = case2.increment(root, root)
    tight = backend.load_multiplier(problem)
    assert abs(tight.info["load_multiplier"] - 1.0) < VERDICT_GUARD * settings.verdict_tol
    verdict = backend.stability(problem)
    assert verdict.solves == 1 and verdict.info["verdict_at"] == settings.limit_tol
    assert verdict.stable == tight.stable
    assert verdict.info["load_multiplier"] == pytest.approx(tight.info["load_multiplier"], abs=1e-6)
