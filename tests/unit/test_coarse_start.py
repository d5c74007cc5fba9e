"""The coarse start of an associated search (`strength_reduction.coarse_start`): the FOS on a coarser
mesh of the same slope places the first trial, and the search brackets the same root of λ."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from pfemkit.app import api
from pfemkit.app.build import build_model
from pfemkit.app.scene import load_scene
from pfemkit.engine.strength_reduction import coarse_guess, factor_of_safety
from pfemkit.errors import NumericalFailure, SceneError

CASE1 = Path(__file__).resolve().parents[2] / "examples" / "case1.toml"


def loaded(*overrides: str):
    return load_scene(CASE1, list(overrides))


def model(*overrides: str):
    return build_model(loaded(*overrides))


def test_a_coarse_start_brackets_the_same_root_in_fewer_limit_analyses_on_the_fine_mesh():
    fine = model("material.psi=20", "mesh.max_area=2.0")
    coarse = model("material.psi=20", "mesh.max_area=32.0")
    tol = fine.config.strength_reduction.tolerance
    plain = factor_of_safety(fine)
    res = factor_of_safety(fine, coarse=coarse)
    assert res.coarse is not None and res.coarse.found
    assert res.coarse_triangles == coarse.mesh.n_triangles < fine.mesh.n_triangles
    assert res.trials[0]["rf"] == coarse_guess(res.coarse.fos, 16.0) < res.coarse.fos
    lo, hi = res.bracket
    lam = {t["rf"]: t["margin"] + 1 for t in res.trials}
    assert res.found and hi - lo <= tol and lam[lo] >= 1.0 > lam[hi]
    # both brackets are verified around the one root of λ = 1 (λ falls with RF), so they overlap
    assert max(lo, plain.bracket[0]) <= min(hi, plain.bracket[1])
    # every solve counts, the coarse mesh's too (one limit analysis a trial)
    assert res.solves == res.coarse.solves + len(res.trials)
    assert len(res.trials) < len(plain.trials)


def test_a_nonassociated_law_is_not_started_from_a_coarse_mesh():
    fine = model("mesh.max_area=8.0")
    res = factor_of_safety(fine, coarse=model("mesh.max_area=32.0"))
    assert res.coarse is None


class _Failing:
    """A backend that cannot certify any verdict."""

    name = "failing"
    concurrent_checks = False

    def stability(self, problem):
        raise NumericalFailure("scripted: no verdict")


def test_a_coarse_search_without_a_verdict_leaves_the_search_as_it_was():
    fine = model("material.psi=20", "mesh.max_area=8.0")
    coarse = replace(model("material.psi=20", "mesh.max_area=32.0"), backend=_Failing())
    lines: list[str] = []
    res = factor_of_safety(fine, progress=lines.append, coarse=coarse)
    plain = factor_of_safety(fine)
    assert res.coarse is not None and not res.coarse.found
    assert any("no FOS" in line and "scripted: no verdict" in line for line in lines)
    assert [t["rf"] for t in res.trials] == [t["rf"] for t in plain.trials]
    assert res.fos == plain.fos


def test_the_scene_decides_where_a_coarse_start_is_made():
    assoc = loaded("material.psi=20")  # Case 1: 2,825 triangles
    m = build_model(assoc)
    coarse = api._coarse_model(assoc, m)
    assert coarse is not None
    assert coarse.mesh.n_triangles < m.mesh.n_triangles / 8
    assert coarse.law.associated and coarse.config.mesh.max_area == 16 * assoc.scene.mesh.max_area
    # off, a non-associated law, a small mesh, or a first trial the scene asks for: no coarse mesh
    for overrides in (
        ["material.psi=20", "strength_reduction.coarse_start=0"],
        ["material.psi=20", "strength_reduction.coarse_start=1"],
        [],
        ["material.psi=20", "mesh.max_area=1.0"],
        ["material.psi=20", "strength_reduction.rf_start=1.3"],
    ):
        scene = loaded(*overrides)
        assert api._coarse_model(scene, build_model(scene)) is None, overrides


def test_a_coarse_start_between_zero_and_one_is_a_scene_error():
    with pytest.raises(SceneError) as err:
        loaded("strength_reduction.coarse_start=0.5")
    assert "strength_reduction.coarse_start" in str(err.value)


def test_the_json_reports_the_coarse_search(monkeypatch):
    monkeypatch.setattr(api, "COARSE_START_MIN_TRIANGLES", 100)  # Case 1 at 2 m²: 338 triangles
    fos = api.factor_of_safety(CASE1, ["material.psi=20", "mesh.max_area=2.0", "strength_reduction.coarse_start=8"])
    c = fos.summary()["coarse_start"]
    assert c["n_triangles"] < fos.n_triangles and fos.trials[0]["rf"] == coarse_guess(c["fos"], 8.0)
    # a trial whose λ is within the guard of 1 is solved twice (`verdict_tol`), so at least one each
    assert fos.solves >= c["solves"] + len(fos.trials) and c["wall_s"] <= fos.wall_s
    exact = api.factor_of_safety(
        CASE1, ["material.psi=20", "mesh.max_area=2.0", "strength_reduction.coarse_start=8", "solver.verdict_tol=1e-6"]
    )
    assert exact.solves == exact.summary()["coarse_start"]["solves"] + len(exact.trials)  # one each
    off = api.factor_of_safety(CASE1, ["material.psi=20", "mesh.max_area=2.0", "strength_reduction.coarse_start=0"])
    assert "coarse_start" not in off.summary()
    assert max(fos.bracket[0], off.bracket[0]) <= min(fos.bracket[1], off.bracket[1])


def test_the_first_trial_is_the_coarse_fos_less_the_drop_of_refinement():
    assert coarse_guess(1.4, 1.0) == 1.4  # the same mesh: no drop
    assert coarse_guess(1.4, 16.0) == pytest.approx(1.4 * (1 - 0.025))
    assert coarse_guess(1.4, 4.0) == pytest.approx(1.4 * (1 - 0.025 / 3))  # linear in h ∝ √max_area
    assert coarse_guess(1.4, 1e6) == pytest.approx(1.4 * 0.8)  # never below 0.8 × the coarse FOS


def test_a_coarse_model_that_overflows_gives_no_coarse_start(monkeypatch):
    # larger elements can overflow where the scene's own mesh did not (a density near 1e308): the
    # overflow is caught where it happens and the search starts as the scene says
    import numpy as np

    scene = loaded("material.psi=20")
    fine = build_model(scene)

    def overflowing(loaded_scene):
        return np.float64(1e308) * np.float64(10.0)

    monkeypatch.setattr(api, "build_model", overflowing)
    assert api._coarse_model(scene, fine) is None
