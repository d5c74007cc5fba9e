"""Fans of element edges at the end points of surface loads (`mesh.fan_rays`, `fem/fans.py`)."""

from pathlib import Path

import numpy as np
import pytest

import pfemkit
from pfemkit.app.build import build_model
from pfemkit.errors import SceneError
from pfemkit.fem.fans import STOP_SHORT, fan_lines, interior_angle

FOOTING = Path(__file__).resolve().parents[2] / "examples" / "verification" / "weightless_footing_nq.toml"
BOX = np.array([[0, 0], [20, 0], [20, 10], [11, 10], [9, 10], [0, 10]], float)


def test_rays_spread_evenly_over_the_domain_angle_and_stay_inside():
    start, sweep = interior_angle(BOX, 3)  # (11, 10): from the direction of (9, 10), counter-clockwise
    assert start == pytest.approx(np.pi) and sweep == pytest.approx(np.pi)
    rays = fan_lines(BOX, (11.0, 10.0), 5, 1.0)
    assert len(rays) == 5
    angles = np.sort([np.arctan2(*(r[1] - r[0])[::-1]) % (2 * np.pi) for r in rays])
    np.testing.assert_allclose(angles, np.pi + np.pi * np.arange(1, 6) / 6)  # none along the surface
    np.testing.assert_allclose([np.linalg.norm(r[1] - r[0]) for r in rays], 1.0)
    # a ray that would leave the domain stops short of the boundary it meets
    long = fan_lines(BOX, (11.0, 10.0), 1, 50.0)[0]
    assert long[1] == pytest.approx([11.0, 10.0 - STOP_SHORT * 10.0])
    assert fan_lines(BOX, (5.0, 5.0), 3, 1.0) == []  # not a vertex of the domain: no fan


def test_the_footing_mesh_has_its_fans_and_the_corner_elements_are_thin():
    plain = build_model(pfemkit.load_scene(FOOTING, {"mesh.fan_rays": 0}))
    fanned = build_model(pfemkit.load_scene(FOOTING))
    edge = np.array([9.0, 10.0])

    def around(mesh):
        corners = mesh.nodes[mesh.corner_triangles]
        return int(np.sum(np.any(np.linalg.norm(corners - edge, axis=2) < 1e-9, axis=1)))

    assert around(plain.mesh) <= 6 < 17 < around(fanned.mesh)


def test_fans_refuse_the_meshes_that_would_refine_them_away():
    for key in ("mesh.adapt.cycles", "mesh.grading"):
        value = 2 if key.endswith("cycles") else {"depth": 1.0, "transition": 1.0, "deep_area": 1.0}
        with pytest.raises(SceneError, match="fan_rays: a fan is kept only on the first mesh"):
            pfemkit.load_scene(FOOTING, {key: value})
