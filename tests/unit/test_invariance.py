"""The mesh and the FOS do not depend on where the slope is or on the unit of length.

Translating a scene (offsets up to 1e7 m: UTM coordinates, elevations) or scaling it by k (all
lengths ×k, max_area ×k², and c and E ×k so that c/(ρgH) and E/(ρgH) stay the same at the same ρ
and g) gives Triangle bit-identical input (`pfemkit.fem.frame`: the canonical polygon, snapped to
a grid of 2^-24 of the extent), hence the same triangles, nodes at k·x + t and the same FOS to
1e-6 relative. Case 2 coarse (max_area 1 m², 143 triangles) keeps this tier fast.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import model_from

from pfemkit.engine.strength_reduction import factor_of_safety
from pfemkit.fem.frame import GRID_BITS, MeshingFrame, snap, snap_mantissa
from pfemkit.fem.mesh import MeshError, corner_boundary_edges, triangulate_polygon

CASE2_POLYGON = np.array([[0, 0], [20, 0], [20, 2], [15, 2], [5, 7], [0, 7]], dtype=float)

OFFSETS = [
    (3.7, 0.0),  # near the origin, a shift that rounds (it was not made before the canonical frame)
    (0.1, -2.3),
    (3.7, 1.1),
    (-15.0, 6.5),
    (25.0, -3.0),
    (0.0, 1e6),
    (1e7 + 0.3, -5e6 + 0.7),
    (-1e7, 1e7),
    (123456.789, 4321.5),
    (-7.3e6, -2.5e6),
]
# powers of two (exact before), and the ones that are not: ×10, m -> ft, ft -> m, 1/3, km -> m
SCALES = [2.0**-10, 2.0**-3, 8.0, 2.0**17, 10.0, 3.28084, 0.3048, 1 / 3, 1e3]
TOGETHER = [
    (3.28084, (1e7 + 0.3, -5e6 + 0.7)),
    (0.3048, (3.7, 0.0)),
    (1 / 3, (0.1, -2.3)),
    (1e3, (-7.3e6, -2.5e6)),
    (2.0**10, (6.5e6, 1e7)),
]
TRANSFORMS = [(1.0, o) for o in OFFSETS] + [(k, (0.0, 0.0)) for k in SCALES] + TOGETHER
# the FOS on a subset (a solve each): the meshes above are all the same already
FOS_OFFSETS = [(3.7, 0.0), (0.1, -2.3), (1e7 + 0.3, -5e6 + 0.7), (-1e7, 1e7), (123456.789, 4321.5)]
FOS_SCALES = [2.0**-10, 2.0**17, 10.0, 3.28084, 0.3048, 1 / 3, 1e3]
FOS_TOGETHER = [TOGETHER[0], TOGETHER[1], TOGETHER[4]]


def case2(offset=(0.0, 0.0), k: float = 1.0, psi: float = 30.0, max_area: float = 1.0) -> dict:
    poly = CASE2_POLYGON * k + np.asarray(offset, dtype=float)
    return {
        "geometry": {"polygon": poly.tolist()},
        "mesh": {"max_area": max_area * k * k},
        "material": {
            "law": "mohr-coulomb",
            "E": 3.0e7 * k,
            "nu": 0.2,
            "rho": 1850.0,
            "c": 5.0e3 * k,
            "phi": 30.0,
            "psi": psi,
        },
    }


def fos(data: dict) -> tuple[float, int]:
    model = model_from(data)
    r = factor_of_safety(model)
    assert r.found
    return r.fos, model.mesh.n_triangles


def assert_image(mesh, ref, k: float, offset) -> None:
    """`mesh` is `ref` moved by x -> k·x + offset: the same triangles, nodes where they should be.

    To 1e-12 of the extent, plus two units in the last place of the coordinates: at 1e7 m they are
    stored to 1.9e-9 m only, whatever the mesh."""
    t = np.asarray(offset, dtype=float)
    expected = ref.nodes * k + t
    assert mesh.n_corners == ref.n_corners and np.array_equal(mesh.triangles, ref.triangles)
    tol = 1e-12 * 20.0 * k + 2 * np.spacing(np.max(np.abs(expected)))
    assert np.max(np.abs(mesh.nodes - expected)) <= tol


@pytest.fixture(scope="module")
def reference():
    return fos(case2())


@pytest.fixture(scope="module")
def reference_mesh():
    return triangulate_polygon(CASE2_POLYGON, 1.0)


# ------------------------------------------------------------------ the frame


def test_snapping_is_idempotent_and_exact():
    u = np.random.default_rng(0).random((1000, 2))
    s = snap(u)
    assert np.array_equal(snap(s), s)
    assert np.max(np.abs(s - u)) <= 2.0 ** -(GRID_BITS + 1)
    assert np.array_equal(s * 2.0**GRID_BITS, np.round(s * 2.0**GRID_BITS))  # on the grid
    for a in (4e-4, 1 / 400, 1e-12, 3.0, 1e16):
        once = snap_mantissa(a)
        assert snap_mantissa(once) == once and once == pytest.approx(a, rel=2.0**-20)
    # the canonical polygon is its own canonical polygon
    frame = MeshingFrame.of(CASE2_POLYGON + 3.7)
    canon = frame.canonical(CASE2_POLYGON + 3.7)
    again = MeshingFrame.of(canon)
    assert again.origin.tolist() == [0.0, 0.0] and again.length == 1.0
    assert np.array_equal(again.canonical(canon), canon)


@pytest.mark.parametrize("k, offset", TRANSFORMS)
def test_moved_polygons_give_triangle_the_same_numbers(k, offset):
    poly = CASE2_POLYGON * k + np.asarray(offset, dtype=float)
    ref, moved = MeshingFrame.of(CASE2_POLYGON), MeshingFrame.of(poly)
    assert np.array_equal(moved.canonical(poly), ref.canonical(CASE2_POLYGON))
    assert moved.canonical_area(k * k) == ref.canonical_area(1.0)


@pytest.mark.parametrize("k, offset", TRANSFORMS)
def test_moved_polygons_mesh_alike(reference_mesh, k, offset):
    mesh = triangulate_polygon(CASE2_POLYGON * k + np.asarray(offset, dtype=float), k * k)
    assert_image(mesh, reference_mesh, k, offset)


@pytest.mark.parametrize("offset", [(0.0, 0.0), (3.7, 1.1), (1e7 + 0.3, -5e6 + 0.7)])
def test_the_mesh_boundary_is_the_users_polygon(offset):
    poly = CASE2_POLYGON * 0.3048 + np.asarray(offset)
    mesh = triangulate_polygon(poly, 0.3048**2)
    assert np.array_equal(mesh.nodes[: len(poly)], poly)  # input vertices first, bit for bit
    # Triangle's points on the boundary: on the user's segments (exactly on the axis-parallel ones)
    on_boundary = np.unique(corner_boundary_edges(mesh.corner_triangles))
    p = mesh.nodes[on_boundary]
    a, b = poly, np.roll(poly, -1, axis=0)
    d = b - a
    cross = np.abs(d[None, :, 0] * (p[:, None, 1] - a[None, :, 1]) - d[None, :, 1] * (p[:, None, 0] - a[None, :, 0]))
    distance = (cross / np.linalg.norm(d, axis=1)).min(axis=1)
    assert np.max(distance) <= 1e-12 * 20 * 0.3048 + 4 * np.spacing(np.max(np.abs(poly)))
    sides = np.isclose(p[:, 0], poly[1, 0], rtol=0, atol=1e-9) | np.isclose(p[:, 0], poly[0, 0], rtol=0, atol=1e-9)
    assert np.all((p[sides, 0] == poly[1, 0]) | (p[sides, 0] == poly[0, 0]))
    base = np.isclose(p[:, 1], poly[0, 1], rtol=0, atol=1e-9)
    assert base.sum() > 2 and np.all(p[base, 1] == poly[0, 1])


def test_vertices_that_snap_together_are_refused_by_name():
    # 1e-8 m apart on a 20 m polygon: distinct (above 1e-12 of the extent), but one grid point
    poly = np.insert(CASE2_POLYGON, 3, [20.0, 2.0 + 1e-8], axis=0)
    with pytest.raises(
        MeshError, match=r"vertices 2 \(20.0, 2.0\) and 3 \(20.0, 2.00000001\) are 1e-08 m apart.*2\^-24"
    ):
        triangulate_polygon(poly, 1.0)


def test_a_scene_with_vertices_that_snap_together_names_the_key():
    from pfemkit.app.scene import load_data
    from pfemkit.errors import SceneError

    data = case2()
    data["geometry"]["polygon"].insert(3, [20.0, 2.0 + 1e-8])
    with pytest.raises(SceneError, match="closer than the meshing grid") as info:
        load_data(data, "<test>")
    assert info.value.key == "geometry.polygon"


def test_regions_mesh_in_the_same_frame():
    from types import SimpleNamespace

    from pfemkit.fem.regions import clipped_regions, triangulate_regions

    def mesh(k, offset):
        t = np.asarray(offset, dtype=float)
        foundation = SimpleNamespace(name="f", polygon=(np.array([[0, 0], [20, 0], [20, 3], [0, 3]]) * k + t).tolist())
        domain = CASE2_POLYGON * k + t
        return triangulate_regions(domain, clipped_regions(domain, [foundation]), k * k)

    ref, ref_material = mesh(1.0, (0.0, 0.0))
    for k, offset in [(3.28084, (1e7 + 0.3, -5e6 + 0.7)), (1 / 3, (3.7, 1.1))]:
        moved, material = mesh(k, offset)
        assert_image(moved, ref, k, offset)
        assert np.array_equal(material, ref_material)


# ------------------------------------------------------------------ the FOS


@pytest.mark.parametrize("offset", FOS_OFFSETS)
def test_translation_leaves_the_fos_unchanged(reference, offset):
    f, n = fos(case2(offset=offset))
    assert n == reference[1]
    assert f == pytest.approx(reference[0], rel=1e-6)


@pytest.mark.parametrize("k", FOS_SCALES)
def test_scaling_leaves_the_fos_unchanged(reference, k):
    f, n = fos(case2(k=k))
    assert n == reference[1]
    assert f == pytest.approx(reference[0], rel=1e-6)


@pytest.mark.parametrize("k, offset", FOS_TOGETHER)
def test_scaled_and_translated_together(reference, k, offset):
    f, n = fos(case2(offset=offset, k=k))
    assert n == reference[1]
    assert f == pytest.approx(reference[0], rel=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("k, offset", [(1.0, (5e6 + 0.3, 1e7 + 0.7)), (3.28084, (3.7, 1.1))])
def test_moving_the_shipped_case2_leaves_the_nonassociated_fos_unchanged(k, offset):
    # the shipped Case 2 (psi = 0, fine mesh): FOS 1.929 at the origin
    f0, n0 = fos(case2(psi=0.0, max_area=0.16))
    f, n = fos(case2(offset=offset, k=k, psi=0.0, max_area=0.16))
    assert n == n0 == 893
    assert f0 == pytest.approx(1.929, abs=5e-4)
    assert f == pytest.approx(f0, rel=1e-6)


# ------------------------------------------------------------------ adaptive refinement


@pytest.fixture(scope="module")
def adapted_reference():
    return _adapted(1.0, (0.0, 0.0))


def _adapted(k: float, offset):
    from pfemkit.app import api

    data = case2(offset=offset, k=k, max_area=8.0)
    data["mesh"]["adapt"] = {"cycles": 3}
    return api.factor_of_safety(data)


@pytest.mark.parametrize(
    "k, offset",
    [
        (3.28084, (1e7 + 0.3, -5e6 + 0.7)),
        pytest.param(1.0, (3.7, 0.0), marks=pytest.mark.slow),
        pytest.param(1 / 3, (0.1, -2.3), marks=pytest.mark.slow),
        pytest.param(1e3, (0.0, 0.0), marks=pytest.mark.slow),
    ],
)
def test_adaptive_refinement_is_the_same_wherever_the_slope_is(adapted_reference, k, offset):
    # the refinement works in the canonical frame too (`fem.adapt`): the same cycles mark the same
    # elements, so the last mesh (687 triangles after 3 cycles from 22) is the image of the reference's
    res = _adapted(k, offset)
    ref = adapted_reference
    assert [c["n_triangles"] for c in res.adapt["cycles"]] == [c["n_triangles"] for c in ref.adapt["cycles"]]
    assert_image(res.mesh, ref.mesh, k, offset)
    assert res.fos == pytest.approx(ref.fos, rel=1e-6)
