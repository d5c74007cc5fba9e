"""Which way `[seismic] kh` pushes the slope: it acts along +x as the scene says, and `pfemkit fos` says
whether that is out of the slope (the limit-equilibrium convention) or into it."""

from pathlib import Path

import numpy as np
import pytest

import pfemkit
from pfemkit.fem.loads import seismic_direction, surface_facing
from pfemkit.fem.mesh import triangulate_polygon

CASE1 = Path(__file__).resolve().parents[2] / "examples" / "case1.toml"
RIGHT = [[0, 0], [45, 0], [45, 5], [32, 5], [12, 15], [0, 15]]  # the toe at larger x
LEFT = [[0, 0], [45, 0], [45, 15], [33, 15], [13, 5], [0, 5]]  # its mirror image
VALLEY = [[0, 0], [40, 0], [40, 10], [30, 10], [22, 4], [18, 4], [10, 10], [0, 10]]


def facing(polygon):
    mesh = triangulate_polygon(np.array(polygon, float), 4.0, 30.0)
    x, y = mesh.nodes[:, 0], mesh.nodes[:, 1]
    return surface_facing(mesh, np.array([x.min(), x.max(), y.min()]))


def test_the_surface_faces_its_toe():
    assert facing(RIGHT) == pytest.approx(1.0)
    assert facing(LEFT) == pytest.approx(-1.0)
    assert abs(facing(VALLEY)) < 1e-12
    assert facing([[0, 0], [10, 0], [10, 5], [0, 5]]) == 0.0  # level ground has no inclined edge


def test_direction_names_where_kh_pushes():
    assert seismic_direction(0.1, 1.0) == "out of the slope"
    assert seismic_direction(-0.1, 1.0) == "into the slope"
    assert seismic_direction(0.1, -1.0) == "into the slope"
    assert seismic_direction(0.1, 0.0) == "across a surface facing both ways"
    assert seismic_direction(0.0, 1.0) is None


def test_fos_reports_a_kh_pushing_into_a_slope_and_the_sign_that_would_not():
    lines: list[str] = []
    scene = {"mesh.max_area": 4.0, "material.psi": 20.0, "geometry.polygon": LEFT}
    into = pfemkit.factor_of_safety(CASE1, {**scene, "seismic.kh": 0.1}, progress=lines.append)
    out = pfemkit.factor_of_safety(CASE1, {**scene, "seismic.kh": -0.1})
    assert into.summary()["seismic_towards"] == "into the slope"
    assert out.summary()["seismic_towards"] == "out of the slope"
    assert any("into the slope" in line and "kh < 0 pushes it towards its toe" in line for line in lines)
    assert into.fos > out.fos  # pushed into the slope it stands more
    assert "seismic_towards" not in pfemkit.factor_of_safety(CASE1, scene).summary()
