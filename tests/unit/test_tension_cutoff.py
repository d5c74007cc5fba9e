"""Mohr–Coulomb's tension cut-off (`tension_cutoff`): σ1 ≤ T / RFC as a second cone per node."""

from pathlib import Path

import numpy as np
import pytest

import pfemkit
from pfemkit.app.build import build_model
from pfemkit.errors import SceneError
from pfemkit_plugins.material.mohr_coulomb import MohrCoulomb

BLOCK = Path(__file__).resolve().parents[2] / "examples" / "verification" / "pulled_block_tension_cutoff.toml"


def law(**kw):
    return MohrCoulomb(MohrCoulomb.Settings(c=1e4, phi=20.0, **kw))


def test_the_cutoff_bounds_the_largest_principal_stress_and_is_reduced_with_c():
    rf = np.array([1.0, 2.0])
    assert len(law(psi=20.0).yield_cones(rf, rf)) == 1
    cut = law(psi=0.0, tension_cutoff=5e3)
    cones = cut.yield_cones(rf, rf)
    assert len(cones) == 2 and len(cut.flow_cones(rf, rf)) == 2
    np.testing.assert_allclose(cones[1].h[:, 0], 2 * 5e3 / rf)
    # σ1 = (σx+σy)/2 + sqrt(((σx−σy)/2)² + τ²): (4, 0, 0) kPa has σ1 = 4 kPa, inside T/1, outside T/2
    sigma = np.array([[4e3, 0.0, 0.0], [4e3, 0.0, 0.0]])
    f = cut.yield_function(sigma, rf, rf)
    assert f[0] < 0 < f[1]
    assert law(psi=0.0).yield_function(sigma, rf, rf)[1] < 0  # the apex c·cot φ = 27.5 kPa is far


def test_isotropic_tension_fails_by_strength_reduction_only_with_a_cutoff():
    # the block pulled by t = 4 kPa: λ = T / (RF t) with the cut-off; without it the apex bounds the pull,
    # λ = c cot φ / t, at every RF alike ((c / F) / (tan φ / F))
    with_cut = build_model(pfemkit.load_scene(BLOCK, {"mesh.max_area": 2.0}))
    for rf in (1.0, 2.0):
        verdict = with_cut.backend.load_multiplier(with_cut.increment(rf, rf))
        assert verdict.info["load_multiplier"] == pytest.approx(5e3 / 4e3 / rf, rel=1e-5)
    data = pfemkit.load_scene(BLOCK, {"mesh.max_area": 2.0}).raw
    del data["material"]["tension_cutoff"]
    plain = build_model(pfemkit.load_scene(data, base_dir=BLOCK.parent))
    apex = 1e4 / np.tan(np.radians(20.0)) / 4e3
    for rf in (1.0, 4.0):
        lam = plain.backend.load_multiplier(plain.increment(rf, rf)).info["load_multiplier"]
        assert lam == pytest.approx(apex, rel=1e-5)


def test_newton_refuses_a_law_with_a_cutoff_by_name():
    with pytest.raises(SceneError, match="backend 'newton' returns onto one second-order cone"):
        build_model(pfemkit.load_scene(BLOCK, {"solver.backend": "newton"}))
