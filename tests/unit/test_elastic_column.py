"""Elastic gravity column under lateral rollers: the T6/3 element represents the exact field.

Plane strain, uniaxial strain: σy = −ρg(h − y), σx = σz = ν/(1−ν) σy (σz = ν(σx+σy)), τ = 0,
uy = −ρg/E' (h y − y²/2) with E' = E(1−ν)/((1+ν)(1−2ν)). σ is linear and u quadratic, so
both lie in the element's spaces and the discrete answer equals them to round-off.
"""

import numpy as np
import pytest
from conftest import model_from

RHO, G, H, NU, E = 2000.0, 9.81, 10.0, 0.3, 1.0e7
TOL = 1e-6


@pytest.mark.parametrize("law", ["mohr-coulomb", "drucker-prager"])
def test_column_stresses_and_settlement(column_data, law):
    column_data["material"]["law"] = law
    model = model_from(column_data)
    result = model.backend.solve(model.increment(1.0, 1.0))
    assert result.status == "solved"
    sigma = result.sigma
    assert sigma.shape == (model.n_stress_nodes, 4 if law == "drucker-prager" else 3)

    y = model.mesh.stress_node_coordinates()[:, 1]
    sy = -RHO * G * (H - y)
    scale = RHO * G * H
    np.testing.assert_allclose(sigma[:, 1], sy, rtol=0, atol=TOL * scale)
    np.testing.assert_allclose(sigma[:, 0], NU / (1 - NU) * sy, rtol=0, atol=TOL * scale)
    np.testing.assert_allclose(sigma[:, 2], 0.0, atol=TOL * scale)
    if law == "drucker-prager":
        np.testing.assert_allclose(sigma[:, 3], NU * (sigma[:, 0] + sigma[:, 1]), atol=TOL * scale)

    yn = model.mesh.nodes[:, 1]
    E_oed = E * (1 - NU) / ((1 + NU) * (1 - 2 * NU))
    uy = -RHO * G / E_oed * (H * yn - yn**2 / 2)
    top = RHO * G * H**2 / (2 * E_oed)
    np.testing.assert_allclose(result.du[1::2], uy, rtol=0, atol=TOL * top)
    np.testing.assert_allclose(result.du[0::2], 0.0, atol=TOL * top)
