"""Weakening laws: factors per stress node against hand-computed schedules."""

import math
from pathlib import Path

import numpy as np
import pytest

from pfemkit.app.scene import load_scene
from pfemkit.errors import SceneError

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
CASE2 = EXAMPLES / "case2.toml"


def weakening(overrides, path=CASE2):
    loaded = load_scene(path, overrides, kinds=("material", "weakening"))
    law = loaded.plugin("weakening").instance()
    law.bind(loaded.plugin("material").instance())
    return loaded, law


def test_default_is_sudden_with_scene_factors():
    loaded, law = weakening([])
    assert law.name == "sudden"
    peeq = np.zeros(7)
    rfc, rff = law.factors(0.0, peeq, loaded.scene.reduction.rfc, loaded.scene.reduction.rff)
    assert rfc.shape == (7,) and np.all(rfc == 1.953) and np.all(rff == 1.953)
    # gravity balance (t < 0): unreduced
    rfc, rff = law.factors(-1.0, peeq, 1.953, 1.953)
    assert np.all(rfc == 1.0) and np.all(rff == 1.0)


def test_ramp_seed_schedule_interpolates_and_holds():
    _, law = weakening([], EXAMPLES / "ramp_seed_4_2_4.toml")
    peeq = np.zeros(3)
    # halfway through T1 (140 s of 280): rfc 1.5 + 0.5 (1.98 − 1.5) = 1.74, rff 1.5 + 0.5 (0.4) = 1.70
    rfc, rff = law.factors(140.0, peeq, 9.0, 9.0)
    np.testing.assert_allclose(rfc, 1.74, rtol=1e-14)
    np.testing.assert_allclose(rff, 1.70, rtol=1e-14)
    # in the hold, and 3/4 through T3 (2900 + 825 s of 1100): rfc 1.98 + 0.75·0.02, rff 1.9 + 0.75·0.1
    assert law.factors(1000.0, peeq, 9, 9)[0][0] == pytest.approx(1.98, rel=1e-14)
    rfc, rff = law.factors(3725.0, peeq, 9, 9)
    np.testing.assert_allclose(rfc, 1.995, rtol=1e-13)
    np.testing.assert_allclose(rff, 1.975, rtol=1e-13)
    # held after the last stage, which is when the factors stop changing
    rfc, rff = law.factors(1e6, peeq, 9, 9)
    assert rfc[0] == 2.0 and rff[0] == 2.0
    assert law.changes_until() == 4000.0


@pytest.mark.parametrize(
    "stages, key",
    [
        ("[{t = 0, rfc = 1.5, rff = 1.5}, {t = 0, rfc = 2, rff = 2}]", "weakening.stages"),
        ("[{t = 0, rfc = 0, rff = 1.5}]", "weakening.stages.0.rfc"),
        ("[{t = 0, rfc = 1.5}]", "weakening.stages.0.rff"),
        ("[]", "weakening.stages"),
    ],
)
def test_ramp_validation_names_the_key(stages, key):
    with pytest.raises(SceneError) as err:
        weakening(["weakening.law=ramp", f"weakening.stages={stages}"])
    assert err.value.key == key
    assert str(CASE2) in str(err.value)


def test_strain_softening_linear_in_peeq():
    c, phi = 5e3, 30.0  # case2 material
    rfc, rff = 1.25, 1.5
    _, law = weakening(
        [
            "weakening.law='strain-softening'",
            "weakening.peeq_start=0.1",
            "weakening.peeq_end=0.3",
            "weakening.c_residual=1000.0",
            "weakening.phi_residual=10.0",
        ]
    )
    peeq = np.array([0.0, 0.1, 0.2, 0.3, 5.0])
    fc, ff = law.factors(3.0, peeq, rfc, rff)
    # peak c 4000 Pa; halfway (PEEQ 0.2) c = 2500 Pa -> factor 5000/2500 = 2; residual 1000 Pa -> 5
    np.testing.assert_allclose(fc, [1.25, 1.25, 2.0, 5.0, 5.0], rtol=1e-13)
    tp, tr = math.tan(math.radians(phi)) / rff, math.tan(math.radians(10.0))
    expected = math.tan(math.radians(phi)) / np.array([tp, tp, 0.5 * (tp + tr), tr, tr])
    np.testing.assert_allclose(ff, expected, rtol=1e-13)
    # the reduced strength the material sees is the interpolated one
    np.testing.assert_allclose(c / fc, [4000, 4000, 2500, 1000, 1000], rtol=1e-13)


def test_strain_softening_factor_form_and_zero_residual():
    _, law = weakening(["weakening.law='strain-softening'", "weakening.peeq_end=0.5", "weakening.rfc_residual=4.0"])
    fc, ff = law.factors(0.0, np.array([0.0, 0.25, 0.5]), 2.0, 1.3)
    # c_peak = c/2, c_res = c/4: halfway c = 3c/8 -> factor 8/3; friction has no residual -> stays 1.3
    np.testing.assert_allclose(fc, [2.0, 8 / 3, 4.0], rtol=1e-13)
    assert np.all(ff == 1.3)
    _, law = weakening(["weakening.law='strain-softening'", "weakening.peeq_end=0.5", "weakening.c_residual=0.0"])
    fc, _ = law.factors(0.0, np.array([0.0, 0.5]), 1.0, 1.0)
    assert fc[0] == 1.0 and np.isinf(fc[1]) and 5e3 / fc[1] == 0.0


@pytest.mark.parametrize(
    "extra, key",
    [
        (["weakening.peeq_end=0.1", "weakening.peeq_start=0.2", "weakening.rfc_residual=3.0"], "weakening"),
        (["weakening.peeq_end=0.1", "weakening.c_residual=-1.0"], "weakening.c_residual"),
        (["weakening.peeq_end=0.1", "weakening.phi_residual=95.0"], "weakening.phi_residual"),
        (["weakening.peeq_end=0.1", "weakening.c_residual=1.0", "weakening.rfc_residual=2.0"], "weakening"),
        (["weakening.peeq_end=0.1"], "weakening"),
    ],
)
def test_strain_softening_validation(extra, key):
    with pytest.raises(SceneError) as err:
        weakening(["weakening.law='strain-softening'", *extra])
    assert err.value.key == key


def test_strain_softening_residual_above_peak_is_an_error():
    # the scene's own [reduction] peak: refused when the scene is validated (the law is bound there)
    with pytest.raises(SceneError, match="exceeds the peak") as err:
        weakening(["weakening.law='strain-softening'", "weakening.peeq_end=0.1", "weakening.c_residual=1e9"])
    assert err.value.key == "weakening.c_residual" and "case2.toml" in str(err.value)
    _, law = weakening(
        [
            "weakening.law='strain-softening'",
            "weakening.peeq_end=0.1",
            "weakening.c_residual=4500.0",
            "reduction.rfc=1.0",
            "reduction.rff=1.0",
        ]
    )
    with pytest.raises(SceneError, match="exceeds the peak") as err:
        law.factors(0.0, np.zeros(2), 1.25, 1.0)  # peak 4000 Pa < 4500 Pa
    assert err.value.key == "weakening.c_residual"
