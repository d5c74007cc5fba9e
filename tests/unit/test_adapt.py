"""Mesh adaptivity of the static FOS: the indicator, the marking, the refinement and the cycle loop."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import pfemkit
from pfemkit.app.build import build_model
from pfemkit.app.scene import load_scene
from pfemkit.engine.strength_reduction import factor_of_safety as engine_fos
from pfemkit.errors import SceneError
from pfemkit.fem import adapt
from pfemkit.fem.assembly import assemble
from pfemkit.fem.elasticity import compliance
from pfemkit.fem.frame import MeshingFrame
from pfemkit.fem.mesh import corner_boundary_edges
from pfemkit.fem.point_location import locate
from pfemkit.fem.regions import clipped_regions, element_materials, triangulate_regions

CASE1 = Path(__file__).resolve().parents[2] / "examples" / "case1.toml"
FOUNDATION = [[0, 0], [45, 0], [45, 5], [0, 5]]


def _band_mesh(y0=0.45, y1=0.55):
    """A 2 m × 1 m block meshed so that the lines y = y0 and y = y1 are element edges."""
    domain = np.array([[0, 0], [2, 0], [2, 1], [0, 1]], float)
    band = SimpleNamespace(name="band", polygon=[[0, y0], [2, y0], [2, y1], [0, y1]])
    mesh, material = triangulate_regions(domain, clipped_regions(domain, [band]), 0.01)
    return mesh, material


def test_a_rigid_block_sliding_on_a_band_dissipates_on_the_band_only():
    # the block above y1 slides at unit speed over the fixed one below y0: simple shear γ̇ = 1/h in
    # the band, rigid outside; at Tresca yield (τ = c) the band dissipates c·L·|Δu̇| whatever h is
    y0, y1, c, L = 0.45, 0.55, 3.0e4, 2.0
    mesh, material = _band_mesh(y0, y1)
    ops = assemble(mesh, compliance(1e7, 0.3, 3), 2000.0, 9.81)
    y = mesh.nodes[:, 1]
    rate = np.zeros(2 * mesh.n_nodes)
    rate[0::2] = np.clip((y - y0) / (y1 - y0), 0.0, 1.0)  # P2 holds the piecewise-linear field exactly
    sigma = np.zeros((3 * mesh.n_triangles, 3))
    sigma[:, 2] = c  # pure shear at yield in the band
    sigma[:, :2] = -5e4  # any hydrostatic stress outside it does no work on a rigid motion
    in_band = material == 1
    eta = adapt.element_dissipation(ops, sigma, rate)
    assert eta.sum() == pytest.approx(c * L * 1.0, rel=1e-12)
    assert np.all(eta[~in_band] <= 1e-12 * eta.sum())
    assert eta[in_band] == pytest.approx(c / (y1 - y0) * ops.areas[in_band], rel=1e-12)
    # either sign of the mechanism gives the same indicator
    assert np.array_equal(adapt.element_dissipation(ops, sigma, -rate), eta)
    # the strain-rate measure: ε̇_eq = √(2/3·γ̇²/2) = γ̇/√3 in the band, zero outside
    rate_eta = adapt.element_strain_rate(ops, rate)
    assert rate_eta[in_band] == pytest.approx(ops.areas[in_band] / (y1 - y0) / np.sqrt(3), rel=1e-12)
    assert np.all(rate_eta[~in_band] <= 1e-12 * rate_eta.sum())
    # Dörfler marking of the whole dissipation marks the band and nothing else
    assert np.array_equal(adapt.dorfler_marking(eta, 0.999), in_band)


def test_dorfler_marks_the_fewest_largest_elements():
    eta = np.array([1.0, 5.0, 2.0, 2.0])
    assert adapt.dorfler_marking(eta, 0.6).tolist() == [False, True, True, False]  # 5 + 2 >= 6
    assert adapt.dorfler_marking(eta, 0.5).tolist() == [False, True, False, False]  # 5 alone is half
    assert adapt.dorfler_marking(eta, 1.0).all()
    assert not adapt.dorfler_marking(np.zeros(4), 0.5).any()


def test_refined_areas_respect_the_floor():
    bounds = adapt.refined_areas(np.array([1.0, 1.0, 0.1, 0.4]), np.array([True, False, True, True]), 0.25, 0.2)
    assert bounds.tolist() == [0.25, -1.0, -1.0, 0.2]


def test_dissipation_of_a_limit_analysis_is_its_external_work():
    m = build_model(load_scene(CASE1, ["mesh.max_area=4.0", "material.psi=20"]))
    st = m.backend.load_multiplier(m.increment(1.3, 1.3))
    lam = st.info["load_multiplier"]
    eta = adapt.element_dissipation(m.ops, st.sigma, st.mechanism)
    assert eta.sum() == pytest.approx(abs(lam * m.ops.f @ st.mechanism), rel=1e-5)
    assert np.count_nonzero(adapt.dorfler_marking(eta, 0.5)) < 0.2 * m.mesh.n_triangles  # it concentrates


def _angles(p):
    """(m, 3) angles of triangles (m, 3, 2), degrees."""
    a = p - np.roll(p, 1, axis=1)
    b = np.roll(p, -1, axis=1) - p
    cos = -np.sum(a * b, axis=2) / (np.linalg.norm(a, axis=2) * np.linalg.norm(b, axis=2))
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def _distance_to_boundary(points, polygon):
    a, b = polygon, np.roll(polygon, -1, axis=0)
    d = b - a
    t = np.clip(np.einsum("pkj,kj->pk", points[:, None, :] - a[None], d) / np.sum(d * d, axis=1), 0, 1)
    nearest = a[None] + t[..., None] * d[None]
    return np.min(np.linalg.norm(points[:, None, :] - nearest, axis=2), axis=1)


def test_refinement_keeps_vertices_boundary_and_region_edges_and_shrinks_the_marked():
    loaded = load_scene(CASE1, ["mesh.max_area=4.0"])
    domain = loaded.scene.geometry.vertices()
    clipped = clipped_regions(domain, [SimpleNamespace(name="foundation", polygon=FOUNDATION)])
    mesh, material = triangulate_regions(domain, clipped, 4.0)
    areas = mesh.areas()
    centroid = mesh.nodes[mesh.corner_triangles].mean(axis=1)
    marked = np.abs(centroid[:, 1] - 5.0) < 2.0  # the elements along the region edge y = 5 m
    bounds = adapt.refined_areas(areas, marked, 0.25)
    edges = adapt.constraint_edges(mesh, material)
    new = adapt.refine(mesh, bounds, edges, 30.0, MeshingFrame.of(domain))

    assert new.n_triangles > mesh.n_triangles + 2 * np.count_nonzero(marked)
    assert np.array_equal(new.nodes[: mesh.n_corners], mesh.nodes[: mesh.n_corners])  # bit for bit
    assert new.area() == pytest.approx(mesh.area(), rel=1e-12)
    # Triangle's 30° holds except in the wedge where the region edge meets the slope face at the toe
    # (26.57°): no more such triangles than before, and only there
    assert new.min_angle_deg() >= mesh.min_angle_deg() - 1e-9
    bad = [
        m.nodes[m.corner_triangles][_angles(m.nodes[m.corner_triangles]).min(axis=1) < 30 - 1e-9] for m in (mesh, new)
    ]
    assert len(bad[1]) <= len(bad[0])
    assert np.all(np.linalg.norm(bad[1].mean(axis=1) - [32.0, 5.0], axis=1) < 3.0)
    boundary = np.unique(corner_boundary_edges(new.corner_triangles))
    assert np.max(_distance_to_boundary(new.nodes[boundary], domain)) < 1e-12
    # no element crosses the region edge: each lies wholly on one side of y = 5 m
    new_material = element_materials(new, clipped)
    y = new.nodes[new.corner_triangles][:, :, 1]
    assert np.all(y[new_material == 1] <= 5.0 + 1e-12) and np.all(y[new_material == 0] >= 5.0 - 1e-12)
    assert abs(new.areas()[new_material == 1].sum() - 45 * 5) < 1e-9
    # every triangle inside a marked one is within its bound; the unmarked ones far away are kept
    owner, _, inside = locate(mesh, new.nodes[new.corner_triangles].mean(axis=1))
    assert inside.all()
    in_marked = marked[owner]
    assert np.all(new.areas()[in_marked] <= bounds[owner[in_marked]] * (1 + 1e-9))
    assert np.max(new.areas()[in_marked]) < 0.5 * np.max(areas[marked])
    far = np.abs(centroid[:, 1] - 5.0) > 6.0
    kept = {tuple(sorted(t)) for t in new.corner_triangles.tolist()}
    assert all(tuple(sorted(t)) in kept for t in mesh.corner_triangles[far].tolist())


def test_adapt_cycles_zero_is_the_uniform_search():
    scene = {"mesh.max_area": 8.0, "material.psi": 20.0}
    plain = pfemkit.factor_of_safety(CASE1, scene)
    off = pfemkit.factor_of_safety(CASE1, {**scene, "mesh.adapt.cycles": 0})
    direct = engine_fos(build_model(load_scene(CASE1, ["mesh.max_area=8.0", "material.psi=20.0"])))
    for r in (plain, off):
        assert "adapt" not in r.summary() and r.adapt is None
        assert (r.fos, r.bracket, r.solves, r.trials) == (direct.fos, direct.bracket, direct.solves, direct.trials)
    assert np.array_equal(off.mesh.nodes, plain.mesh.nodes) and np.array_equal(off.mesh.triangles, plain.mesh.triangles)
    assert np.array_equal(off.mechanism, plain.mechanism)


def test_adaptive_fos_reports_every_mesh_and_counts_every_solve():
    r = pfemkit.factor_of_safety(CASE1, {"mesh.max_area": 16.0, "material.psi": 20.0, "mesh.adapt.cycles": 2})
    rows = r.adapt["cycles"]
    assert [row["cycle"] for row in rows] == [0, 1, 2]
    assert rows[0]["n_triangles"] < rows[1]["n_triangles"] < rows[2]["n_triangles"] == r.n_triangles
    assert r.mesh.n_triangles == r.n_triangles and r.mechanism.shape == (r.mesh.n_nodes, 2)
    assert r.solves == r.adapt["solves"] == sum(row["solves"] for row in rows)
    assert rows[-1]["fos"] == r.fos and rows[-1]["bracket"] == list(r.bracket)
    assert all(row["indicator"] == "dissipation" and row["marked"] > 0 for row in rows[:-1])
    assert r.fos < rows[0]["fos"] - 0.01  # the coarse mesh's error is mostly where it refined
    s = r.summary()
    assert s["adapt"]["cycles"] == rows and s["n_triangles"] == r.n_triangles and s["solves"] == r.solves


def test_refinement_stops_before_exceeding_max_triangles():
    scene = {"mesh.max_area": 8.0, "material.psi": 20.0, "mesh.adapt.cycles": 3, "mesh.max_triangles": 100}
    r = pfemkit.factor_of_safety(CASE1, scene)
    uniform = pfemkit.factor_of_safety(CASE1, {"mesh.max_area": 8.0, "material.psi": 20.0})
    assert uniform.n_triangles < 100 and "mesh.max_triangles = 100" in r.adapt["detail"]
    # the associated search of that mesh is the final one: not run twice
    assert len(r.adapt["cycles"]) == 1 and (r.fos, r.solves) == (uniform.fos, uniform.solves)
    assert r.n_triangles == uniform.n_triangles


def test_refinement_stops_once_the_fos_settles_in_two_cycles_in_a_row():
    # Case 1 from 16 m² (associated): the FOS changes by 0.09 %, 1.7 %, 1.1 %, 0.62 %, 0.28 % cycle by
    # cycle; a single small change (the first) is no sign of a converged mesh, two in a row below 1.3 % are
    scene = {"mesh.max_area": 16.0, "material.psi": 20.0, "mesh.adapt.cycles": 5, "mesh.adapt.fos_change": 0.013}
    r = pfemkit.factor_of_safety(CASE1, scene)
    rows = r.adapt["cycles"]
    changes = [abs(b["fos"] - a["fos"]) / b["fos"] for a, b in zip(rows, rows[1:])]
    assert changes[0] < 0.013 < changes[1], f"not the sequence this test is about: {changes}"
    assert max(changes[-2:]) < 0.013 and not any(max(p) < 0.013 for p in zip(changes[:-2], changes[1:-1]))
    assert len(rows) < 6 and "less than mesh.adapt.fos_change" in r.adapt["detail"]
    # the final search is the last cycle's (associated), on its mesh: not run twice
    assert (r.fos, r.n_triangles) == (rows[-1]["fos"], rows[-1]["n_triangles"])
    assert r.solves == sum(row["solves"] for row in rows)


def test_a_soil_without_cohesion_has_no_mechanism_to_refine_on():
    # λ = ∞ at every stable RF: the FOS is tan φ / tan β = 1.4004 on the coarse mesh, as without adapt
    scene = {"mesh.max_area": 16.0, "material.c": 0.0, "material.phi": 35.0, "material.psi": 35.0}
    r = pfemkit.factor_of_safety(CASE1, {**scene, "mesh.adapt.cycles": 2})
    uniform = pfemkit.factor_of_safety(CASE1, scene)
    assert "no collapse mechanism" in r.adapt["detail"] and "unbounded" in r.adapt["detail"]
    assert (r.fos, r.n_triangles, r.solves) == (uniform.fos, uniform.n_triangles, uniform.solves)


@pytest.mark.parametrize(
    "override, message",
    [
        ("mesh.adapt.fraction=1.5", "mesh.adapt.fraction must be in (0, 1] (got 1.5)"),
        ("mesh.adapt.cycles=-1", "mesh.adapt.cycles must be in [0, 20] (got -1)"),
        ("mesh.adapt.cycles=1.5", "mesh.adapt.cycles must be an integer (got 1.5)"),
        ("mesh.adapt.area_ratio=1", "mesh.adapt.area_ratio must be in (0, 1) (got 1)"),
        ("mesh.adapt.cycle=2", "unknown key mesh.adapt.cycle"),
        ("mesh.adapt.indicator=energy", "mesh.adapt.indicator"),
        ("mesh.adapt.fos_change=0", "mesh.adapt.fos_change must be in (0, 1) (got 0)"),
    ],
)
def test_adapt_keys_are_validated_naming_the_key(override, message):
    with pytest.raises(SceneError) as info:
        load_scene(CASE1, [override])
    assert message in str(info.value) and info.value.key.startswith("mesh.adapt.")


@pytest.mark.slow
def test_adaptive_nonassociated_fos_refines_on_the_associated_mechanism():
    r = pfemkit.factor_of_safety(CASE1, {"mesh.max_area": 8.0, "mesh.adapt.cycles": 1})
    rows = r.adapt["cycles"]
    assert [row["associated"] for row in rows] == [True, False]
    assert r.associated is False and r.associated_fos is not None and r.fos < r.associated_fos
    assert r.solves == rows[0]["solves"] + rows[1]["solves"]


@pytest.mark.slow
def test_adaptive_case1_reaches_the_fine_uniform_fos_with_a_quarter_of_the_triangles():
    # associated flow (one limit analysis a trial); Case 1 as shipped meshes at 0.25 m²
    fine = pfemkit.factor_of_safety(CASE1, {"material.psi": 20.0})
    r = pfemkit.factor_of_safety(CASE1, {"mesh.max_area": 8.0, "material.psi": 20.0, "mesh.adapt.cycles": 2})
    assert r.n_triangles <= fine.n_triangles / 4
    assert abs(r.fos - fine.fos) <= 0.005 * fine.fos


def test_adaptive_fos_with_regions_keeps_every_element_in_one_region():
    scene = Path(__file__).resolve().parents[2] / "examples" / "layered_weak_foundation.toml"
    r = pfemkit.factor_of_safety(scene, {"mesh.max_area": 32.0, "mesh.adapt.cycles": 1})
    rows = r.adapt["cycles"]
    assert rows[0]["n_triangles"] < rows[-1]["n_triangles"] == r.n_triangles
    critical = r.search.critical  # the last mesh's critical trial: a mechanism on that mesh
    assert critical is not None and critical.mechanism.shape == (2 * r.mesh.n_nodes,)
    y = r.mesh.nodes[r.mesh.corner_triangles][:, :, 1]
    foundation = r.mesh.nodes[r.mesh.corner_triangles].mean(axis=1)[:, 1] < 10.0
    assert np.all(y[foundation] <= 10.0 + 1e-12) and np.all(y[~foundation] >= 10.0 - 1e-12)
    assert r.fos < rows[0]["fos"]
