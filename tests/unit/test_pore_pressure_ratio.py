"""A pore pressure ratio (`water.ru`): p = r_u σ_v with σ_v the weight of the soil column above the
point, against closed forms: the column weight under sloping and vertical ground and through two
densities, and the laterally confined elastic column on effective stress."""

from pathlib import Path

import numpy as np
import pytest

from pfemkit.app.build import build_model
from pfemkit.app.scene import load_data
from pfemkit.engine.site_conditions import node_pore_pressure, stress_node_pore_pressure
from pfemkit.errors import SceneError
from pfemkit.fem.mesh import quadratic_mesh, triangulate_polygon
from pfemkit.fem.pore_pressure import overburden

G = 9.81


def ground(x, xs, ys):
    return np.interp(x, xs, ys)


def test_column_weight_under_a_slope_is_exact_at_every_corner():
    poly = np.array([[0, 0], [45, 0], [45, 5], [32, 5], [12, 15], [0, 15]], float)
    mesh = triangulate_polygon(poly, 1.0, 30.0)
    x, y = mesh.nodes[: mesh.n_corners].T
    expect = 2000.0 * G * (ground(x, [0, 12, 32, 45], [15, 15, 5, 5]) - y)
    np.testing.assert_allclose(overburden(mesh, 2000.0, G), expect, rtol=0, atol=1e-9 * expect.max())


def test_column_weight_at_a_vertical_face_and_on_the_walls_is_the_soil_side():
    # a vertical cut: the nodes on the face x = 10 carry the column of the crest side, those on the walls theirs
    poly = np.array([[0, 0], [20, 0], [20, 5], [10, 5], [10, 10], [0, 10]], float)
    mesh = triangulate_polygon(poly, 0.5, 30.0)
    x, y = mesh.nodes[: mesh.n_corners].T
    expect = 1000.0 * G * (np.where(x <= 10.0, 10.0, 5.0) - y)
    np.testing.assert_allclose(overburden(mesh, 1000.0, G), expect, rtol=0, atol=1e-9 * expect.max())
    assert np.any(np.isclose(x, 10.0) & (y > 5.0)) and np.any(np.isclose(x, 0.0)) and np.any(np.isclose(x, 20.0))


def test_column_weight_through_two_densities():
    # a grid with a row of element edges at y = 4: denser below
    x, yy = np.meshgrid(np.linspace(0, 4, 3), np.linspace(0, 10, 11), indexing="ij")
    pts = np.column_stack([x.ravel(), yy.ravel()])
    idx = np.arange(pts.shape[0]).reshape(3, 11)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    mesh = quadratic_mesh(pts, np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])]))
    centroid_y = mesh.nodes[mesh.corner_triangles][:, :, 1].mean(axis=1)
    rho = np.where(centroid_y < 4.0, 2200.0, 1800.0)
    y = mesh.nodes[: mesh.n_corners, 1]
    expect = G * (1800.0 * (10.0 - np.maximum(y, 4.0)) + 2200.0 * np.maximum(4.0 - y, 0.0))
    np.testing.assert_allclose(overburden(mesh, rho, G), expect, rtol=0, atol=1e-9 * expect.max())


def column_scene(ru: float, **material) -> dict:
    return {
        "geometry": {"polygon": [[0, 0], [4, 0], [4, 10], [0, 10]]},
        "mesh": {"max_area": 0.5},
        "material": {"law": "mohr-coulomb", "E": 1.0e7, "nu": 0.3, "rho": 2000.0, "c": 1.0e9, "phi": 0.0} | material,
        "gravity": {"g": G},
        "water": {"ru": ru},
    }


def test_confined_column_strains_on_effective_stress_with_a_pore_pressure_ratio():
    """σy = −ρ g (H − y) and p = r_u ρ g (H − y); the skeleton strains with the effective stress, so
    σx = K0 (σy + p) − p with K0 = ν / (1 − ν)."""
    ru, nu = 0.3, 0.3
    model = build_model(load_data(column_scene(ru), "<test>", Path.cwd()))
    y = model.mesh.stress_node_coordinates()[:, 1]
    weight = 2000.0 * G * (10.0 - y)
    p = stress_node_pore_pressure(model.config, model.mesh, 2000.0)
    np.testing.assert_allclose(p, ru * weight, rtol=0, atol=1e-9 * weight.max())
    nodal = node_pore_pressure(model.config, model.mesh, 2000.0)
    assert nodal is not None
    np.testing.assert_allclose(nodal, ru * 2000.0 * G * (10.0 - model.mesh.nodes[:, 1]), atol=1e-6 * weight.max())
    res = model.backend.solve(model.increment(1.0, 1.0))
    assert res.status == "solved"
    k0 = nu / (1 - nu)
    np.testing.assert_allclose(res.sigma[:, 1], -weight, rtol=0, atol=1e-6 * weight.max())
    np.testing.assert_allclose(res.sigma[:, 0], k0 * (-weight + p) - p, rtol=0, atol=1e-6 * weight.max())


def test_a_scene_gives_one_source_of_pore_pressure():
    data = column_scene(0.2)
    data["water"]["phreatic"] = [[0, 5], [4, 5]]
    with pytest.raises(SceneError, match="exactly one of 'phreatic'.*'ru'"):
        load_data(data, "<test>", Path.cwd())
    data["water"] = {"rho_w": 1000.0}
    with pytest.raises(SceneError, match="exactly one of"):
        load_data(data, "<test>", Path.cwd())
    data["water"] = {"ru": 1.2}
    with pytest.raises(SceneError, match="water.ru"):
        load_data(data, "<test>", Path.cwd())


def test_a_saturated_density_beside_a_pore_pressure_ratio_is_refused_by_name():
    with pytest.raises(SceneError, match="material.rho_sat: a saturated density applies below a phreatic line") as e:
        load_data(column_scene(0.2, rho_sat=2100.0), "<test>", Path.cwd())
    assert e.value.key == "material.rho_sat"
    data = column_scene(0.2)
    data["regions"] = [{"name": "lower", "polygon": [[0, 0], [4, 0], [4, 5], [0, 5]], "material": {"rho_sat": 2100.0}}]
    with pytest.raises(SceneError, match=r"regions\.0\.material\.rho_sat"):
        load_data(data, "<test>", Path.cwd())
