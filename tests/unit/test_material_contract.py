"""The material contract: a law declares its cones and strength, the kernel derives the rest.

The third-party `tresca` of examples/plugins/pfemkit-tresca is one class (a cone and a
strength). Its cone is exactly Mohr–Coulomb's at φ = 0, so every figure it produces must equal
Mohr–Coulomb φ = 0 on the same scene: FOS with clarabel and newton, and a dynamic run with
strain softening (which reaches the law only through its declared reference strength).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO

from pfemkit.app.scene import LoadedScene, load_data
from pfemkit.engine.material_field import MaterialField
from pfemkit.plugin import registry
from pfemkit.plugin.contracts import Cone
from pfemkit.plugin.derived_cones import AssociatedFlow, return_cones, substitute
from pfemkit_plugins.material.drucker_prager import DruckerPrager, DruckerPragerSettings
from pfemkit_plugins.material.mohr_coulomb import MohrCoulomb, MohrCoulombSettings

TRESCA = REPO / "examples" / "plugins" / "pfemkit-tresca" / "pfemkit_tresca" / "tresca.py"
C = 2.0e4


def _tresca_module():
    name = "pfemkit_tresca_example_tresca"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, TRESCA)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        sys.modules[name] = module
        registry.register(module, name="test:tresca")
    return sys.modules[name]


def _loaded(law: dict, backend: str = "clarabel", **extra) -> LoadedScene:
    _tresca_module()
    data = {
        "geometry": {"slope": {"La": 7.0, "Lb": 20.0, "Lc": 2.0, "Ld": 5.0, "Le": 5.0}},
        "mesh": {"max_area": 1.0},
        "material": {"E": 3.0e7, "nu": 0.3, "rho": 1850.0, **law},
        "solver": {"backend": backend},
        "strength_reduction": {"tolerance": 0.01},
        **extra,
    }
    return load_data(data, "<test>", Path.cwd(), kinds=registry.KINDS)


TRESCA_LAW = {"law": "tresca", "c": C}
MC_PHI0 = {"law": "mohr-coulomb", "c": C, "phi": 0.0, "psi": 0.0}


def test_tresca_is_one_class_of_about_thirty_lines():
    code = [ln for ln in TRESCA.read_text().splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    start = next(i for i, ln in enumerate(code) if ln.startswith("from __future__"))
    assert len(code) - start <= 35
    assert "pfemkit_plugins" not in TRESCA.read_text()  # no solver internals


@pytest.mark.parametrize("backend", ["clarabel", "newton"])
def test_third_party_tresca_fos_equals_mohr_coulomb_phi0(backend):
    from pfemkit.app.build import build_model
    from pfemkit.engine.strength_reduction import factor_of_safety

    results = [factor_of_safety(build_model(_loaded(law, backend))) for law in (TRESCA_LAW, MC_PHI0)]
    tresca, mc = results
    assert tresca.found and mc.found
    assert tresca.fos == pytest.approx(mc.fos, abs=1e-9)
    assert 1.0 < tresca.fos < 3.0


@pytest.mark.parametrize("backend", ["clarabel", "newton"])
def test_third_party_tresca_runs_with_strain_softening_like_mohr_coulomb(backend):
    from pfemkit.app.build import build_loop
    from pfemkit.engine.dynamics import gravity_balance, run

    extra = {
        "reduction": {"rfc": 1.4, "rff": 1.0},
        "time": {"dt": 0.5, "t_end": 1.5, "stop_velocity": 1e-6},
        "weakening": {"law": "strain-softening", "peeq_end": 0.05, "c_residual": 0.6 * C},
    }
    finals = []
    for law in (TRESCA_LAW, MC_PHI0):
        loop = build_loop(_loaded(law, backend, **extra))
        state, _ = gravity_balance(loop)
        finals.append([r for _, r in run(loop, state)])
    tresca, mc = finals
    assert len(tresca) == len(mc) == 3
    for a, b in zip(tresca, mc):
        assert a["max_displacement"] == pytest.approx(b["max_displacement"], rel=1e-6, abs=1e-12)
    assert tresca[-1]["max_displacement"] > 0


def test_substitute_is_krabbenhoft_for_mohr_coulomb():
    """The kernel's substitute of MC (ψ < φ) at σ̃: friction sinψ, apex 2c cosφ − (σ̃x+σ̃y)(sinφ − sinψ)
    clipped at 0, and the true apex plane (σx+σy) sinφ ≤ 2c cosφ."""
    law = MohrCoulomb(MohrCoulombSettings(c=C, phi=30.0, psi=10.0))
    rng = np.random.default_rng(3)
    frozen = rng.normal(size=(40, 3)) * 4 * C
    one = np.ones(40)
    cone, plane = law.cones(one, one, frozen)
    phi, psi = np.radians(30.0), np.radians(10.0)
    np.testing.assert_allclose(cone.G[:, 0, :2], np.sin(psi))
    expected = np.maximum(2 * C * np.cos(phi) - frozen[:, :2].sum(axis=1) * (np.sin(phi) - np.sin(psi)), 0)
    np.testing.assert_allclose(cone.h[:, 0], expected, rtol=1e-13, atol=1e-9 * C)
    assert plane.dim == 1
    np.testing.assert_allclose(plane.G[:, 0, :2], np.sin(phi))
    np.testing.assert_allclose(plane.h[:, 0], 2 * C * np.cos(phi))
    # at σ = σ̃ the substitute cone is the true yield condition (where its apex is not clipped)
    ok = expected > 0
    f_true = law.yield_function(frozen, one, one)
    s = cone.slack(frozen)
    np.testing.assert_allclose((np.linalg.norm(s[:, 1:], axis=1) - s[:, 0])[ok], f_true[ok], rtol=1e-10, atol=1e-6)


def test_associated_counterpart_and_newton_cones_are_derived():
    law = DruckerPrager(DruckerPragerSettings(c=C, phi=30.0, psi=0.0))
    assert not law.associated
    twin = law.associated_counterpart()
    assert isinstance(twin, AssociatedFlow) and twin.associated and twin.name == law.name
    one = np.ones(5)
    Gy, _, Gf = return_cones(law, one, one)
    np.testing.assert_array_equal(Gy, law.yield_cones(one, one)[0].G)
    np.testing.assert_array_equal(Gf, law.flow_cones(one, one)[0].G)
    np.testing.assert_array_equal(*[return_cones(twin, one, one)[i] for i in (0, 2)])  # associated: G_f = G_y


def test_material_field_scatters_each_law_to_its_nodes():
    """Two laws in one model: each node's cones are its own law's at its own factors; a missing cone
    is padded as always satisfied, so the yield function is each law's."""
    mc = MohrCoulomb(MohrCoulombSettings(c=C, phi=25.0, psi=5.0))
    weak = MohrCoulomb(MohrCoulombSettings(c=0.3 * C, phi=10.0, psi=10.0))
    node_material = np.array([0, 1, 1, 0, 1, 0])
    field = MaterialField([mc, weak], node_material)
    rfc = np.array([1.0, 1.2, 1.5, 2.0, 1.0, 1.1])
    rff = rfc[::-1].copy()
    sigma = np.random.default_rng(5).normal(size=(6, 3)) * C
    f = field.yield_function(sigma, rfc, rff)
    for i, law in enumerate((mc, weak)):
        idx = np.flatnonzero(node_material == i)
        np.testing.assert_allclose(f[idx], law.yield_function(sigma[idx], rfc[idx], rff[idx]), rtol=1e-13)
    assert not field.associated
    s = field.reference_strength()
    np.testing.assert_array_equal(s.cohesion, np.where(node_material == 0, C, 0.3 * C))
    with pytest.raises(ValueError, match="evaluated at"):
        field.yield_cones(np.ones(4), np.ones(4))
    # a Tresca with a tension cut-off (two cones) beside a one-cone law: the second slot is padded
    two = [Cone(G=np.zeros((3, 3)), h=np.tile([2.0, 0, 0], (1, 1))), Cone(G=np.eye(3), h=np.zeros((1, 3)))]

    class _Two(MohrCoulomb):
        def yield_cones(self, rfc, rff):
            n = np.shape(rfc)[0]
            return [Cone(G=c.G, h=np.repeat(c.h, n, axis=0)) for c in two]

    padded = MaterialField([mc, _Two(mc.settings)], node_material).yield_cones(np.ones(6), np.ones(6))
    assert [c.dim for c in padded] == [3, 3]
    np.testing.assert_array_equal(padded[1].h[node_material == 0], [[1.0, 0, 0]] * 3)
    np.testing.assert_array_equal(padded[1].G[node_material == 0], 0.0)


def test_substitute_refuses_unpaired_flow_cones():
    c3 = Cone(G=np.eye(3), h=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="pair"):
        substitute([c3], [c3, c3], np.zeros((2, 3)))


def test_a_region_may_use_another_law():
    """A `tresca` foundation under a Mohr–Coulomb slope: the same FOS as a Mohr–Coulomb φ = 0
    foundation of the same strength (the laws are grouped per stress node in a MaterialField)."""
    from pfemkit.app.build import build_model
    from pfemkit.engine.strength_reduction import factor_of_safety

    foundation = [[0, 0], [20, 0], [20, 2.0], [0, 2.0]]
    slope = {"law": "mohr-coulomb", "c": 5.0e3, "phi": 30.0, "psi": 30.0}
    results = []
    for region in ({"law": "tresca", "c": C}, {"c": C, "phi": 0.0, "psi": 0.0}):
        loaded = _loaded(slope, regions=[{"name": "foundation", "polygon": foundation, "material": region}])
        model = build_model(loaded)
        assert isinstance(model.law, MaterialField)
        results.append(factor_of_safety(model))
    assert results[0].found and results[0].fos == pytest.approx(results[1].fos, abs=1e-9)
    assert model.law.name == "mohr-coulomb"
    assert (
        build_model(
            _loaded(slope, regions=[{"name": "f", "polygon": foundation, "material": {"law": "tresca", "c": C}}])
        ).law.name
        == "mohr-coulomb+tresca"
    )


def test_a_strength_beyond_double_precision_is_a_scene_error():
    # Mohr-Coulomb's 2c·cos φ overflows to inf: a scene error naming the material, not a solver failure
    # (clarabel: InsufficientProgress, exit 3) later
    from pfemkit.app import api
    from pfemkit.errors import SceneError

    with pytest.raises(SceneError, match="is not finite .*too large for double precision") as info:
        api.load_scene(None, ["material.c=1e308"])
    assert info.value.key == "material.law"
