"""[[regions]]: meshes that follow region edges, per-element materials, FOS with several
materials, bad input, and materials carried through a dynamic run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, run_pfemkit, write_scene

from pfemkit.app.scene import load_data
from pfemkit.errors import SceneError
from pfemkit.fem.geometry import normalize_polygon, seed_slope
from pfemkit.plugin.registry import KINDS

CASE2_SLOPE = {"La": 7.0, "Lb": 20.0, "Lc": 2.0, "Ld": 5.0, "Le": 5.0}


def _data(regions, backend="clarabel", max_area=0.5, **material):
    return {
        "geometry": {"slope": dict(CASE2_SLOPE)},
        "mesh": {"max_area": max_area},
        "material": {
            "law": "mohr-coulomb",
            "E": 3.0e7,
            "nu": 0.2,
            "rho": 1850.0,
            "c": 5.0e3,
            "phi": 30.0,
            "psi": 30.0,
            **material,
        },
        "solver": {"backend": backend},
        "strength_reduction": {"tolerance": 0.01},
        "regions": regions,
    }


def _loaded(data):
    return load_data(data, "<test>", Path.cwd(), kinds=KINDS)


def _model(data):
    from pfemkit.app.build import build_model

    return build_model(_loaded(data))


# ------------------------------------------------------------------ meshing


def _interface_edges(mesh, element_material):
    """Corner pairs (e, 2) of inner edges between elements of different materials."""
    from pfemkit.fem.element import EDGES

    edges = np.sort(mesh.corner_triangles[:, EDGES].reshape(-1, 2), axis=1)
    owner = np.repeat(element_material, 3)
    order = np.lexsort((edges[:, 1], edges[:, 0]))
    e, o = edges[order], owner[order]
    pair = np.all(e[1:] == e[:-1], axis=1)
    assert not np.any(pair[1:] & pair[:-1])  # an edge has at most two elements
    return e[1:][pair & (o[1:] != o[:-1])]


def test_region_boundary_is_a_mesh_edge():
    """An oblique lens crossing the slope face: its clipped area is the area of its elements to
    round-off, every edge between materials lies on the lens boundary, and their length is the
    length of the lens boundary inside the domain."""
    from shapely.geometry import LineString, Polygon

    lens = [[2.0, 3.1], [17.0, 1.3], [18.5, 2.6], [4.0, 5.2]]  # crosses the face and the toe flat
    model = _model(_data([{"name": "lens", "polygon": lens, "material": {"c": 2.0e3}}]))
    mesh, em = model.mesh, model.element_material
    domain = Polygon(normalize_polygon(seed_slope(**CASE2_SLOPE)))
    clipped = Polygon(lens).intersection(domain)
    assert set(np.unique(em)) == {0, 1}
    assert mesh.areas()[em == 1].sum() == pytest.approx(clipped.area, rel=1e-12)
    edges = _interface_edges(mesh, em)
    inner = clipped.boundary.difference(domain.exterior.buffer(1e-9))
    lengths = np.linalg.norm(mesh.nodes[edges[:, 0]] - mesh.nodes[edges[:, 1]], axis=1)
    assert lengths.sum() == pytest.approx(inner.length, rel=1e-9)
    for a, b in mesh.nodes[edges]:
        assert clipped.boundary.distance(LineString([a, b]).interpolate(0.5, normalized=True)) < 1e-9
    # the per-element operators carry each material's density: gravity sums to the weight
    W = -model.ops.f[1::2].sum()
    rho = model.materials.rho[em]
    assert W == pytest.approx(9.81 * np.sum(rho * mesh.areas()), rel=1e-12)


def test_per_element_compliance_and_density_reach_the_operators():
    from pfemkit.fem.assembly import assemble
    from pfemkit.fem.elasticity import compliance

    model = _model(
        _data(
            [{"name": "stiff", "polygon": [[0, 0], [20, 0], [20, 2], [0, 2]], "material": {"E": 9.0e7, "rho": 2100.0}}]
        )
    )
    em = model.element_material
    assert model.compliance.shape == (em.size, 3, 3)
    np.testing.assert_array_equal(model.compliance[em == 1][0], compliance(9.0e7, 0.2, 3))
    np.testing.assert_array_equal(model.compliance[em == 0][0], compliance(3.0e7, 0.2, 3))
    # one element's C block is the element's own A·LINEAR_MASS ⊗ D⁻¹; the mass its own ρ
    ops = model.ops
    for e in (int(np.flatnonzero(em == 0)[0]), int(np.flatnonzero(em == 1)[0])):
        single = assemble(model.mesh, model.compliance[e], model.materials.rho[em[e]], 9.81)
        sl = slice(9 * e, 9 * e + 9)
        np.testing.assert_allclose(ops.C[sl, sl].toarray(), single.C[sl, sl].toarray(), rtol=1e-14)


# ------------------------------------------------------------------ strength reduction


def test_a_region_covering_the_domain_scales_an_undrained_fos_exactly():
    """φ = 0: FOS ∝ c at fixed weight. A region over the whole domain (clipped to it: the same mesh as
    without regions) with twice the cohesion doubles the homogeneous FOS."""
    from pfemkit.app.build import build_model
    from pfemkit.engine.strength_reduction import factor_of_safety

    undrained = {"c": 1.0e4, "phi": 0.0, "psi": 0.0}
    base = _data([], max_area=1.0, **undrained)
    del base["regions"]
    everywhere = _data(
        [{"name": "all", "polygon": [[-5, -5], [30, -5], [30, 20], [-5, 20]], "material": {"c": 2.0e4}}],
        max_area=1.0,
        **undrained,
    )
    plain = build_model(_loaded(base))
    a = factor_of_safety(plain)
    model = build_model(_loaded(everywhere))
    assert np.all(model.element_material == 1)
    # both meshed in the domain's canonical frame: the same corners, in another order (points on a
    # segment to rounding: the region graph may list its ends the other way round)
    corners = lambda m: np.unique(m.mesh.nodes[: m.mesh.n_corners], axis=0)  # noqa: E731
    assert model.mesh.n_triangles == plain.mesh.n_triangles
    assert np.allclose(corners(model), corners(plain), rtol=0, atol=1e-12)
    b = factor_of_safety(model)
    assert a.found and b.found
    assert b.fos == pytest.approx(2 * a.fos, abs=2 * 0.01)
    assert b.bracket[0] <= 2 * a.bracket[1] and 2 * a.bracket[0] <= b.bracket[1]


def test_two_region_fos_lies_between_the_homogeneous_ones():
    """A weak foundation under the Case 2 slope (c/2, φ 20°): the FOS falls below the homogeneous
    one and stays above that of the slope made entirely of the weak soil."""
    from pfemkit.app.build import build_model
    from pfemkit.engine.strength_reduction import factor_of_safety

    weak = {"c": 2.5e3, "phi": 20.0, "psi": 20.0}
    foundation = [[0, 0], [20, 0], [20, 2.0], [0, 2.0]]

    def fos(regions, **material):
        data = _data(regions, max_area=1.0, **material)
        return factor_of_safety(build_model(_loaded(data)))

    strong = fos([{"name": "same", "polygon": foundation, "material": {}}])
    layered = fos([{"name": "weak", "polygon": foundation, "material": weak}])
    all_weak = fos([{"name": "same", "polygon": foundation, "material": {}}], **weak)
    assert all_weak.fos + 0.01 < layered.fos < strong.fos - 0.01


@pytest.mark.slow
@pytest.mark.parametrize("lam, max_area, lo, hi", [(1.0, 0.5, 1.40, 1.51), (2.0, 0.25, 2.03 * 0.97, 2.03 * 1.03)])
def test_griffiths_lane_example_2_undrained_slope_on_a_foundation(lam, max_area, lo, hi):
    """G&L (1999) Example 2 type, φ = 0: c_u2 = λ c_u1 in the foundation. λ = 1 → 1.40–1.51 (FE 1.45,
    Taylor/Bishop 1.50), λ = 2 → within 3 % of 2.03 (the mechanism stays above the foundation)."""
    proc = run_pfemkit(
        "fos",
        REPO / "examples" / "layered_weak_foundation.toml",
        "--json",
        "--no-files",
        "--set",
        f"regions.0.material.c={49050.0 * lam}",
        "--set",
        f"mesh.max_area={max_area}",
        timeout=1800,
    )
    assert proc.returncode == 0, proc.stderr
    from conftest import last_json

    out = last_json(proc.stdout)
    assert lo <= out["fos"] <= hi, out["fos"]


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    "region, key, words",
    [
        ({"name": "far", "polygon": [[100, 0], [110, 0], [110, 5]]}, "regions.0.polygon", ["outside the domain"]),
        ({"name": "bowtie", "polygon": [[0, 0], [5, 5], [5, 0], [0, 5]]}, "regions.0.polygon", ["not simple"]),
        (
            {"name": "typo", "polygon": [[0, 0], [20, 0], [20, 2], [0, 2]], "material": {"cohesion": 1e3}},
            "regions.0.material.cohesion",
            ["unknown key regions.0.material.cohesion"],
        ),
        (
            {"name": "bad-law", "polygon": [[0, 0], [20, 0], [20, 2], [0, 2]], "material": {"law": "granite"}},
            "regions.0.material.law",
            ["unknown material plugin 'granite'"],
        ),
        (
            {
                "name": "other-law",
                "polygon": [[0, 0], [20, 0], [20, 2], [0, 2]],
                "material": {"law": "drucker-prager", "c": 1e3, "phi": 10.0},
            },
            "regions.0.material.law",
            ["stress components"],
        ),
    ],
)
def test_bad_region_input_exits_2_naming_the_key(tmp_path, region, key, words):
    data = _data([region])
    with pytest.raises(SceneError) as info:
        _loaded(data)
    assert info.value.key == key, info.value
    for w in words:
        assert w in str(info.value)
    # and from the command line: exit 2 with the key in the message
    scene = tmp_path / "s.toml"
    body = {k: v for k, v in data.items() if k != "regions"}
    write_scene(scene, body)
    text = scene.read_text() + _regions_toml([region])
    scene.write_text(text)
    proc = run_pfemkit("validate", scene)
    assert proc.returncode == 2, proc.stderr
    assert key.split(".")[-1] in proc.stderr and "s.toml" in proc.stderr


def _regions_toml(regions) -> str:
    from conftest import toml_value

    out = []
    for r in regions:
        out.append("\n[[regions]]")
        out.append(f"name = {toml_value(r['name'])}")
        out.append(f"polygon = {toml_value(r['polygon'])}")
        if r.get("material"):
            out.append("[regions.material]")
            out += [f"{k} = {toml_value(v)}" for k, v in r["material"].items()]
    return "\n".join(out) + "\n"


def test_newton_refuses_regions_that_change_the_elasticity():
    with pytest.raises(SceneError) as info:
        _loaded(
            _data(
                [{"name": "stiff", "polygon": [[0, 0], [20, 0], [20, 2], [0, 2]], "material": {"E": 9e7}}],
                backend="newton",
            )
        )
    assert info.value.key == "solver.backend" and "one E and nu" in str(info.value)
    _loaded(
        _data(
            [{"name": "weak", "polygon": [[0, 0], [20, 0], [20, 2], [0, 2]], "material": {"c": 2e3}}], backend="newton"
        )
    )


def test_set_reaches_a_region_entry_by_index():
    from pfemkit.app.scene import apply_overrides

    data = {"regions": [{"name": "a", "material": {"c": 1.0}}, {"name": "b"}]}
    apply_overrides(data, ["regions.1.material.c=5.0", "regions.0.material.c=2.0"])
    assert data["regions"][0]["material"]["c"] == 2.0 and data["regions"][1]["material"]["c"] == 5.0
    with pytest.raises(SceneError, match="not an index"):
        apply_overrides(data, ["regions.2.material.c=1"])


# ------------------------------------------------------------------ dynamic runs


def _run(data, steps=None):
    from pfemkit.app.build import build_loop
    from pfemkit.engine.dynamics import gravity_balance, run

    loop = build_loop(_loaded(data))
    state, _ = gravity_balance(loop)
    states = [state]
    for state, _ in run(loop, state):  # noqa: B020 - the gravity state seeds the run
        states.append(state)
        if steps and len(states) > steps:
            break
    return loop, states


def test_particle_materials_survive_a_remesh_and_reach_the_frames(tmp_path):
    from pfemkit.engine.particle_materials import material_areas

    data = _data(
        [{"name": "weak", "polygon": [[0, 2.0], [20, 2.0], [20, 3.0], [0, 3.0]], "material": {"c": 3.0e3}}],
        max_area=0.5,
    )
    data["material"]["psi"] = 0.0
    data["reduction"] = {"rfc": 1.953, "rff": 1.953}
    data["time"] = {"dt": 0.5, "t_end": 1.0}
    _, states = _run(data)
    first, last = states[0], states[-1]
    assert last.step == 2 and last.element_material.size == last.mesh.n_triangles
    assert last.material.size == last.mesh.n_corners
    a0 = material_areas(first.mesh.areas(), first.element_material, 2)
    a1 = material_areas(last.mesh.areas(), last.element_material, 2)
    np.testing.assert_allclose(a1, a0, rtol=0.01)


@pytest.mark.slow
def test_case2_with_a_weak_layer_conserves_each_material_area():
    """Case 2 at its critical strength (ψ = 0) with a 1 m weak layer (c = 3 kPa) over the toe level:
    the run moves (max displacement > 0.5 m), stops, and each material's area at the end is its initial
    area within 2 %."""
    from pfemkit.engine.particle_materials import material_areas

    data = _data(
        [{"name": "weak-layer", "polygon": [[0, 2.0], [20, 2.0], [20, 3.0], [0, 3.0]], "material": {"c": 3.0e3}}],
        max_area=0.16,
    )
    data["material"]["psi"] = 0.0
    data["reduction"] = {"rfc": 1.953, "rff": 1.953}
    data["time"] = {"dt": 0.5, "t_end": 60.0, "stop_velocity": 1e-4}
    _, states = _run(data)
    first, last = states[0], states[-1]
    assert last.stop_reason == "velocity"
    assert float(np.max(np.linalg.norm(last.displacement, axis=1))) > 0.5
    a0 = material_areas(first.mesh.areas(), first.element_material, 2)
    a1 = material_areas(last.mesh.areas(), last.element_material, 2)
    np.testing.assert_allclose(a1, a0, rtol=0.02)


@pytest.mark.slow
def test_a_resumed_regions_run_equals_the_uninterrupted_one(tmp_path):
    """The element and particle materials are part of the checkpointed state."""
    from pfemkit.app.cli import main
    from pfemkit.engine import checkpoint

    scene = tmp_path / "weak.toml"
    body = _data([], max_area=1.0)
    del body["regions"]
    body["material"]["psi"] = 0.0
    body["reduction"] = {"rfc": 3.0, "rff": 3.0}
    body["time"] = {"dt": 0.5, "t_end": 2.0}
    body["output"] = {"plots": False, "vtu": False}
    write_scene(scene, body)
    scene.write_text(
        scene.read_text()
        + _regions_toml(
            [{"name": "weak", "polygon": [[0, 2.0], [20, 2.0], [20, 3.0], [0, 3.0]], "material": {"c": 3.0e3}}]
        )
    )
    straight, split = tmp_path / "straight", tmp_path / "split"
    assert main(["run", str(scene), "--out", str(straight)]) == 0
    assert main(["run", str(scene), "--out", str(split), "--set", "time.t_end=1.0"]) == 0
    assert main(["run", "--resume", str(split), "--set", "time.t_end=2.0"]) == 0
    a, b = np.load(straight / checkpoint.FILE), np.load(split / checkpoint.FILE)
    assert int(a["step"]) == int(b["step"]) == 4
    np.testing.assert_array_equal(a["element_material"], b["element_material"])
    np.testing.assert_array_equal(a["material"], b["material"])
    assert np.any(a["element_material"] == 1) and a["element_material"].size == a["triangles"].shape[0]
    for k in ("nodes", "sigma", "displacement"):
        np.testing.assert_allclose(b[k], a[k], rtol=0, atol=1e-8 * np.max(np.abs(a[k])))


def test_strain_softening_is_bound_to_each_material():
    """An absolute residual cohesion reaches every material through its own reference strength:
    fully softened, c/rfc_node = c_residual in both materials."""
    from pfemkit.app.build import build_loop

    data = _data(
        [{"name": "weak", "polygon": [[0, 0], [20, 0], [20, 2.0], [0, 2.0]], "material": {"c": 3.0e3}}], max_area=1.0
    )
    data["time"] = {"dt": 0.5, "t_end": 1.0}
    data["weakening"] = {"law": "strain-softening", "peeq_end": 0.1, "c_residual": 1.0e3}
    loop = build_loop(_loaded(data))
    law = loop.model.law
    peeq = np.full(law.bound_nodes, 1.0)
    rfc, _ = loop.factors(1.0, peeq, law)
    c = law.reference_strength().cohesion
    np.testing.assert_allclose(c / rfc, 1.0e3, rtol=1e-12)
    assert set(np.unique(c)) == {3.0e3, 5.0e3}


@pytest.mark.slow
def test_every_conic_backend_takes_a_regions_model():
    """osqp's inscribed polygons give a FOS a little below clarabel's exact cones (safe side)."""
    from conftest import require_backend

    from pfemkit.app.build import build_model
    from pfemkit.engine.strength_reduction import factor_of_safety

    require_backend("osqp")
    regions = [{"name": "weak", "polygon": [[0, 0], [20, 0], [20, 2.0], [0, 2.0]], "material": {"c": 2.0e3}}]
    exact = factor_of_safety(build_model(_loaded(_data(regions, max_area=1.0))))
    poly = factor_of_safety(build_model(_loaded(_data(regions, backend="osqp", max_area=1.0))))
    assert exact.found and poly.found
    assert 0.97 * exact.fos < poly.fos < exact.fos + 0.01


def test_a_later_region_wins_where_two_overlap():
    from shapely.geometry import Polygon

    from pfemkit.app.scene import RegionSection
    from pfemkit.fem.regions import clipped_regions, triangulate_regions

    domain = normalize_polygon(seed_slope(**CASE2_SLOPE))
    first = [[0, 0], [12, 0], [12, 4], [0, 4]]
    second = [[8, 1], [30, 1], [30, 3], [8, 3]]  # overlaps the first, leaves the domain on the right
    regions = [RegionSection(name="a", polygon=first), RegionSection(name="b", polygon=second)]
    mesh, em = triangulate_regions(domain, clipped_regions(domain, regions), 0.5)
    dom = Polygon(domain)
    A, B = Polygon(first).intersection(dom), Polygon(second).intersection(dom)
    areas = np.bincount(em, weights=mesh.areas(), minlength=3)
    np.testing.assert_allclose(areas, [dom.area - A.union(B).area, A.difference(B).area, B.area], rtol=1e-12)


@pytest.mark.slow
def test_newton_and_clarabel_agree_on_a_two_region_fos():
    """Per-node cones reach the Newton backend's return through the kernel (one E and ν)."""
    from pfemkit.app.build import build_model
    from pfemkit.engine.strength_reduction import factor_of_safety

    regions = [
        {
            "name": "weak",
            "polygon": [[0, 0], [20, 0], [20, 2.0], [0, 2.0]],
            "material": {"c": 2.0e3, "phi": 25.0, "psi": 25.0},
        }
    ]
    a, b = (
        factor_of_safety(build_model(_loaded(_data(regions, backend=k, max_area=1.0)))) for k in ("clarabel", "newton")
    )
    assert a.found and b.found
    assert b.bracket[0] <= a.bracket[1] and a.bracket[0] <= b.bracket[1]  # the brackets overlap
