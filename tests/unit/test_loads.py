"""Surface loads, free water and the pseudo-static body force integrate to their closed-form
resultants and moments; `[boundary]` fixes the dofs it names."""

import copy
import tomllib

import numpy as np
import pytest
from conftest import REPO, model_from

from pfemkit.fem.boundary import fixed_dofs
from pfemkit.fem.loads import boundary_edges, stretch
from pfemkit.fem.mesh import triangulate_polygon

CASE1 = tomllib.loads((REPO / "examples" / "case1.toml").read_text())
CASE1["mesh"]["max_area"] = 2.0
G = 9.81


def case1(**sections):
    data = copy.deepcopy(CASE1)
    data.pop("time")
    data.update(sections)
    return data


def resultant(model, f):
    x, y = model.mesh.nodes[:, 0], model.mesh.nodes[:, 1]
    fx, fy = f[0::2], f[1::2]
    return fx.sum(), fy.sum(), float(np.sum(x * fy - y * fx))  # moment about the origin, N·m/m


def without_gravity(data):
    data = copy.deepcopy(data)
    data["gravity"] = {"g": 0.0}
    return data


def test_crest_pressure_resultant_and_moment():
    q = 20000.0
    model = model_from(without_gravity(case1(loads=[{"from": [0.0, 15.0], "to": [12.0, 15.0], "q": q}])))
    fx, fy, mz = resultant(model, model.ops.f)
    # q pushes down on 0 ≤ x ≤ 12: resultant −12 q at x = 6
    assert abs(fx) < 1e-9 * q
    assert fy == pytest.approx(-12 * q, rel=1e-12)
    assert mz == pytest.approx(-12 * q * 6.0, rel=1e-12)


def test_face_traction_and_pressure_on_a_part_of_the_face():
    """From (17, 12.5) to (27, 7.5) on the face (12, 15)-(32, 5): length √125, normal (1, 2)/√5 outward."""
    a, b = np.array([17.0, 12.5]), np.array([27.0, 7.5])
    length = float(np.linalg.norm(b - a))
    mid = 0.5 * (a + b)
    n_out = np.array([1.0, 2.0]) / np.sqrt(5.0)
    for load, force in (
        ({"traction": [3000.0, -5000.0]}, np.array([3000.0, -5000.0]) * length),
        ({"q": 7000.0}, -7000.0 * n_out * length),
    ):
        entry = {"from": a.tolist(), "to": b.tolist(), **load}
        model = model_from(without_gravity(case1(loads=[entry])))
        fx, fy, mz = resultant(model, model.ops.f)
        np.testing.assert_allclose([fx, fy], force, rtol=1e-12, atol=1e-9 * length * 7000)
        assert mz == pytest.approx(mid[0] * force[1] - mid[1] * force[0], rel=1e-11)
        # the load points are mesh nodes
        assert np.min(np.linalg.norm(model.mesh.nodes - a, axis=1)) < 1e-12


def test_stretch_is_the_shorter_way_round():
    poly = np.array([[0, 0], [45, 0], [45, 5], [32, 5], [12, 15], [0, 15]], float)
    line = stretch(poly, [0.0, 15.0], [20.0, 11.0])
    np.testing.assert_allclose(line, [[20, 11], [12, 15], [0, 15]])


def test_free_water_on_a_submerged_toe():
    """Water at y = 7 over the toe flat (y = 5, 32 ≤ x ≤ 45) and the face below y = 7 (x from 28 to 32):
    pressure ρw g (7 − y) on the flat pushes down with ρw g·2·13; on the face the triangle of pressure
    has the mean pressure ρw g·1 over its length √20, along the inward normal −(1, 2)/√5."""
    rho_w = 1000.0
    line = [[0, 7.0], [45, 7.0]]
    data = case1(water={"phreatic": line, "rho_w": rho_w})
    data["material"]["rho_sat"] = 2000.0
    model = model_from(data)
    dry = model_from(case1())
    fx, fy, _ = resultant(model, model.ops.f - dry.ops.f)  # the soil's weight is the same (rho_sat = rho)
    flat = rho_w * G * 2.0 * 13.0
    # face from (28, 7) to (32, 5): length √20, mean pressure ρw g·1, inward normal −(1, 2)/√5
    face = rho_w * G * 1.0 * np.sqrt(20.0) * np.array([-1.0, -2.0]) / np.sqrt(5.0)
    np.testing.assert_allclose([fx, fy], [face[0], -flat + face[1]], rtol=1e-4)


@pytest.mark.parametrize("kh,kv", [(0.1, 0.0), (0.2, 0.1), (0.15, -0.05)])
def test_seismic_rotates_gravity_resultant(kh, kv):
    dry = model_from(case1())
    quake = model_from(case1(seismic={"kh": kh, "kv": kv}))
    W = -dry.ops.f[1::2].sum()
    fx, fy, _ = resultant(quake, quake.ops.f)
    assert np.degrees(np.arctan2(fx, -fy)) == pytest.approx(np.degrees(np.arctan(kh / (1 + kv))), rel=1e-12)
    assert np.hypot(fx, fy) == pytest.approx(W * np.hypot(kh, 1 + kv), rel=1e-12)
    # the body force goes where the weight goes: its moment is kh·W times the centroid's height
    y = quake.mesh.nodes[:, 1]
    assert np.sum(y * (quake.ops.f[0::2])) == pytest.approx(-kh * np.sum(y * dry.ops.f[1::2]), rel=1e-12)


def test_saturated_weight_with_a_sloping_water_table():
    """rho_sat below the line from (0, 9) to (32, 4.5), then level to x = 45 (under the ground everywhere):
    the submerged area is that under the line, 9·32 − 4.5·16 + 4.5·13 = 274.5 m², and the weight adds
    (ρsat − ρ) g times it, to the accuracy of the sampled fraction of the elements the line crosses."""
    line = [[0, 9.0], [32, 4.5], [45, 4.5]]
    data = case1(water={"phreatic": line, "rho_w": 1000.0})
    data["material"]["rho_sat"] = 2200.0
    wet, dry = model_from(data), model_from(case1())
    extra = -(wet.ops.f[1::2].sum() - dry.ops.f[1::2].sum())
    area_below = 274.5
    assert extra == pytest.approx(200.0 * G * area_below, rel=2e-3)


@pytest.mark.parametrize(
    "sides,base", [("roller", "fixed"), ("fixed", "fixed"), ("roller", "roller"), ("fixed", "roller")]
)
def test_boundary_choices_fix_the_right_dofs(sides, base):
    mesh = triangulate_polygon(np.array([[0, 0], [4, 0], [4, 3], [0, 3]], float), 0.5)
    f = fixed_dofs(mesh, sides, base).reshape(-1, 2)
    x, y = mesh.nodes[:, 0], mesh.nodes[:, 1]
    side = (np.abs(x) < 1e-12) | (np.abs(x - 4) < 1e-12)
    bottom = np.abs(y) < 1e-12
    np.testing.assert_array_equal(f[:, 0], side | (bottom & (base == "fixed")))
    np.testing.assert_array_equal(f[:, 1], bottom | (side & (sides == "fixed")))
    model = model_from(case1(boundary={"sides": sides, "base": base}))
    np.testing.assert_array_equal(model.fixed, fixed_dofs(model.mesh, sides, base))


def test_boundary_edges_are_counter_clockwise():
    mesh = triangulate_polygon(np.array([[0, 0], [4, 0], [4, 3], [0, 3]], float), 0.5)
    e = boundary_edges(mesh)
    a, b = mesh.nodes[e[:, 0]], mesh.nodes[e[:, 1]]
    # Σ over the boundary of x dy = the enclosed area when it runs counter-clockwise
    assert np.sum(0.5 * (a[:, 0] + b[:, 0]) * (b[:, 1] - a[:, 1])) == pytest.approx(12.0, rel=1e-12)


def test_a_load_stays_with_the_particles_it_was_put_on():
    """Rotate and shift the whole mesh: the crest load acts on the same particles, normal to the
    rotated crest (a follower pressure), with the same magnitude 12 q."""
    from dataclasses import replace as dc_replace

    from pfemkit.fem.loads import surface_load

    q = 20000.0
    data = without_gravity(case1(loads=[{"from": [0.0, 15.0], "to": [12.0, 15.0], "q": q}]))
    model = model_from(data)
    scene = model.config
    th = np.radians(7.0)
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    moved = dc_replace(model.mesh, nodes=model.mesh.nodes @ R.T + np.array([0.4, -0.3]))
    initial = model.mesh.nodes[: model.mesh.n_corners]
    f = surface_load(moved, scene.loads[0], model.polygon, initial)
    np.testing.assert_allclose([f[0::2].sum(), f[1::2].sum()], R @ np.array([0.0, -12 * q]), rtol=1e-12, atol=1e-9 * q)
    # the particles that started elsewhere carry nothing
    loaded = np.flatnonzero(np.abs(f.reshape(-1, 2)).sum(axis=1) > 0)
    assert np.all(np.abs(model.mesh.nodes[loaded, 1] - 15.0) < 1e-9)
