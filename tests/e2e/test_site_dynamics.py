"""Dynamic runs with a water table, a crest load and a seismic coefficient (Case 2, coarse mesh)."""

from pathlib import Path

import numpy as np
import pytest

from pfemkit.app.build import build_loop
from pfemkit.app.scene import load_scene
from pfemkit.engine import dynamics
from pfemkit.engine.site_conditions import stress_node_pore_pressure
from pfemkit.fem.pore_pressure import overburden

CASE2 = Path(__file__).resolve().parents[2] / "examples" / "case2.toml"
BASE = ["mesh.max_area=0.5", "reduction.rfc=1.6", "reduction.rff=1.6"]
WATER = ["water.phreatic=[[0,5],[5,5],[15,2],[20,2]]", "material.rho_sat=1950.0"]


def run_all(overrides):
    loop = build_loop(load_scene(CASE2, BASE + overrides))
    state, _ = dynamics.gravity_balance(loop)
    steps = list(dynamics.run(loop, state))
    return loop, state, steps


@pytest.mark.slow
def test_run_with_a_water_table_stops_and_conserves_area_like_the_dry_one():
    _, s_dry, dry = run_all([])
    loop, s0, wet = run_all(WATER)
    final = wet[-1][0]
    assert final.stop_reason == "velocity"
    assert dry[-1][0].stop_reason == "velocity"
    # the water weakens the slope: at the same factors it slides further than the dry one
    assert (
        final.displacement.max() > 0
        and np.linalg.norm(final.displacement[: final.mesh.n_corners], axis=1).max()
        > np.linalg.norm(dry[-1][0].displacement[: dry[-1][0].mesh.n_corners], axis=1).max()
    )
    loss_wet = abs(final.mesh.area() - s0.area_initial) / s0.area_initial
    loss_dry = abs(dry[-1][0].mesh.area() - s_dry.area_initial) / s_dry.area_initial
    assert loss_wet < 1e-3 and loss_dry < 1e-3
    # the phreatic line stays in space: p is that of the particles' current positions
    p = stress_node_pore_pressure(loop.config, final.mesh, loop.config.material.rho)
    y = final.mesh.stress_node_coordinates()
    yw = np.interp(y[:, 0], [0, 5, 15, 20], [5, 5, 2, 2])
    np.testing.assert_allclose(p, 1000.0 * 9.81 * np.maximum(yw - y[:, 1], 0.0))


@pytest.mark.slow
def test_run_with_a_pore_pressure_ratio_weighs_the_column_above_each_particle_now():
    loop, s0, steps = run_all(["water.ru=0.15"])
    final, dry = steps[-1][0], run_all([])[2][-1][0]
    assert final.stop_reason == "velocity"
    # the pore pressure weakens the slope: at the same factors it moves further than the dry one
    k, kd = final.mesh.n_corners, dry.mesh.n_corners
    assert np.linalg.norm(final.displacement[:k], axis=1).max() > np.linalg.norm(dry.displacement[:kd], axis=1).max()
    assert abs(final.mesh.area() - s0.area_initial) / s0.area_initial < 1e-3
    p = stress_node_pore_pressure(loop.config, final.mesh, loop.config.material.rho)
    column = overburden(final.mesh, loop.config.material.rho, loop.config.gravity.g)
    np.testing.assert_allclose(p, 0.15 * column[final.mesh.corner_triangles].ravel())
    assert p.max() > 0.15 * 0.9 * 1850.0 * 9.81 * 7.0  # the deepest particles carry nearly the whole 7 m


@pytest.mark.slow
def test_run_with_a_crest_load_and_kh_stops():
    _, s0, steps = run_all(["loads=[{from=[0.0,7.0],to=[4.0,7.0],q=5000.0}]", "seismic.kh=0.02"])
    final = steps[-1][0]
    assert final.stop_reason == "velocity"
    assert abs(final.mesh.area() - s0.area_initial) / s0.area_initial < 1e-3


def test_particles_carry_their_effective_stress_through_the_water_table(monkeypatch):
    """The water table stays in space while the slope moves: a particle keeps its effective stress
    σ + p·m from the end of a step, and its total stress follows the pore pressure where it now is
    (without remeshing: the stress nodes are the step's own)."""
    loop = build_loop(load_scene(CASE2, BASE + WATER + ["remesh.every=100"]))
    state, _ = dynamics.gravity_balance(loop)
    solved = []
    solve = loop.model.backend.solve
    monkeypatch.setattr(loop.model.backend, "solve", lambda problem: solved.append(solve(problem)) or solved[-1])
    new, record = dynamics.advance(loop, state)
    assert record["substeps"] == 1 and len(solved) == 1
    m = np.array([1.0, 1.0, 0.0])
    p_old = stress_node_pore_pressure(loop.config, state.mesh, loop.config.material.rho)
    p_new = stress_node_pore_pressure(loop.config, new.mesh, loop.config.material.rho)
    assert np.max(np.abs(p_new - p_old)) > 10.0  # the particles moved through the pressure field
    np.testing.assert_allclose(
        new.sigma + p_new[:, None] * m, solved[0].sigma + p_old[:, None] * m, rtol=0, atol=1e-9 * state.stress_scale
    )
