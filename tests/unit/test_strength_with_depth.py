"""A cohesion that grows with depth (`c_gradient`, `c_datum`): the law bound to its stress nodes, the
model's law at its stress nodes, a moved mesh keeping the strength where its soil started, and the
limit analysis of a column on a far stronger slab (which needs the backend's retry)."""

from pathlib import Path

import numpy as np
import pytest

import pfemkit
from pfemkit.app.build import build_model
from pfemkit.engine.dynamics import reference_points
from pfemkit.engine.model import on_mesh
from pfemkit.fem.mesh import Mesh
from pfemkit_plugins.material.mohr_coulomb import MohrCoulomb

COLUMN = Path(__file__).resolve().parents[2] / "examples" / "verification" / "clay_column_strength_with_depth.toml"


def cohesion_at(y, c=5e3, k=2e3, datum=10.0):
    return c + k * np.maximum(datum - np.asarray(y), 0.0)


def test_the_law_at_points_has_the_cohesion_of_their_depth():
    law = MohrCoulomb(MohrCoulomb.Settings(c=5e3, phi=0.0, psi=0.0, c_gradient=2e3, c_datum=10.0))
    points = np.array([[0.0, 12.0], [3.0, 10.0], [1.0, 7.5], [2.0, 0.0]])
    bound = law.at_points(points)
    assert bound.bound_nodes == 4 and law.bound_nodes is None
    np.testing.assert_allclose(bound.reference_strength().cohesion, cohesion_at(points[:, 1]))
    rf = np.full(4, 2.0)
    (cone,) = bound.yield_cones(rf, rf)
    np.testing.assert_allclose(cone.h[:, 0], 2.0 * cohesion_at(points[:, 1]) / 2.0)  # 2 c cos φ / RFC, φ = 0
    plain = MohrCoulomb(MohrCoulomb.Settings(c=5e3, phi=0.0, psi=0.0))
    assert plain.at_points(points) is plain


def test_a_model_binds_every_material_to_its_stress_nodes():
    model = build_model(pfemkit.load_scene(COLUMN, {"mesh.max_area": 1.0}))
    y = model.mesh.stress_node_coordinates()[:, 1]
    c = np.asarray(model.law.reference_strength().cohesion)
    in_slab = np.repeat(np.asarray(model.element_material) == 1, 3)
    np.testing.assert_allclose(c[~in_slab], 1e4 * (11.0 - y[~in_slab]), atol=1e-6)
    np.testing.assert_array_equal(c[in_slab], 1e7)


def test_a_moved_mesh_keeps_the_strength_where_its_soil_started():
    model = build_model(pfemkit.load_scene(COLUMN, {"mesh.max_area": 1.0}))
    down = np.zeros_like(model.mesh.nodes)
    down[:, 1] = -2.0
    moved = Mesh(model.mesh.nodes + down, model.mesh.triangles, model.mesh.n_corners)
    em = model.element_material
    started = on_mesh(model, moved, model.ops, em, reference_points(moved, down))
    here = on_mesh(model, moved, model.ops, em)
    c0 = np.asarray(model.law.reference_strength().cohesion)
    np.testing.assert_allclose(started.law.reference_strength().cohesion, c0)
    column = np.repeat(np.asarray(em) == 0, 3)
    np.testing.assert_allclose(np.asarray(here.law.reference_strength().cohesion)[column], c0[column] + 2e4)


def test_a_limit_analysis_far_below_its_load_is_answered():
    """c = 20 kPa everywhere in the column on a slab of 10 MPa: at RF 1 the first interior-point run ends
    NumericalError (clarabel 0.11, 961 triangles); the retry with the stronger regularization answers."""
    model = build_model(pfemkit.load_scene(COLUMN, {"material.c_gradient": 0.0, "material.c": 2e4}))
    verdict = model.backend.load_multiplier(model.increment(1.0, 1.0))
    assert not verdict.stable
    assert verdict.info["load_multiplier"] == pytest.approx(0.2541, abs=2e-3)
