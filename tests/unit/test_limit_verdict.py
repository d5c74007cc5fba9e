"""Screened limit analyses (clarabel `verdict_tol`): a verdict taken at the loose tolerance is the tight
one's, and λ there is within the accuracy the guard assumes (`conic.base.VERDICT_GUARD`)."""

import numpy as np
import pytest

import pfemkit
from pfemkit.app.build import build_model
from pfemkit_plugins.conic.base import VERDICT_GUARD


@pytest.mark.parametrize("scene,over", [("examples/case2.toml", {"material.psi": 30.0, "mesh.max_area": 0.5})])
def test_screened_verdicts_are_the_tight_ones(scene, over):
    model = build_model(pfemkit.load_scene(scene, over))
    backend, settings = model.backend, model.backend.settings
    assert settings.verdict_tol > settings.limit_tol  # as shipped
    for rf in np.linspace(1.3, 2.2, 10):  # below about 1.2 λ is unbounded (φ = 30° above the 26.6° slope)
        problem = model.increment(rf, rf)
        tight = backend.load_multiplier(problem)
        loose = backend.load_multiplier(problem, tol=settings.verdict_tol)
        lam, lam_loose = tight.info["load_multiplier"], loose.info["load_multiplier"]
        # the accuracy the guard takes for granted: about t/2 near λ = 1 (a tenth of the guard), and
        # within the guard far from it (3.5 t·λ at λ = 16), where the verdict is clear anyway
        error = abs(lam_loose - lam) / (VERDICT_GUARD * settings.verdict_tol * max(lam, 1.0))
        assert error <= (0.1 if 0.8 < lam < 1.25 else 1.0)
        assert loose.info["iterations"] < tight.info["iterations"]
        verdict = backend.stability(problem)
        assert verdict.stable == tight.stable
        near = abs(lam_loose - 1.0) <= VERDICT_GUARD * settings.verdict_tol * max(lam_loose, 1.0)
        assert verdict.solves == (2 if near else 1)
