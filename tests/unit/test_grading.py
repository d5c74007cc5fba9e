"""Graded meshes (`[mesh.grading]`, `pfemkit.fem.grading`): the bound, the initial mesh, the remesher
keeping it, and the area-weighted run statistics."""

from dataclasses import replace

import numpy as np
import pytest

import pfemkit
from pfemkit.app.build import build_model
from pfemkit.engine.state import RunState, mean_displacement, mean_velocity, particle_areas
from pfemkit.errors import SceneError
from pfemkit.fem.boundary import default_fixed_dofs
from pfemkit.fem.grading import Grading, distance_to_segments, free_surface, mesh_free_surface
from pfemkit.fem.mesh import corner_boundary_edges, triangulate_polygon
from pfemkit.fem.regions import element_materials
from pfemkit_plugins.remesher.alpha_shape import AlphaShapeRemesher, coarsened, split_segments

GRADED = {"mesh.grading.depth": 1.0, "mesh.grading.transition": 3.0, "mesh.grading.deep_area": 2.0}


def test_bound_grows_linearly_in_element_size_with_depth():
    g = Grading(surface_area=1.0, depth=2.0, transition=4.0, deep_area=9.0)
    np.testing.assert_allclose(g.area_at([0.0, 2.0, 4.0, 6.0, 50.0]), [1.0, 1.0, 4.0, 9.0, 9.0])  # √a: 1, 1, 2, 3, 3
    step = Grading(surface_area=1.0, depth=2.0, transition=0.0, deep_area=9.0)
    np.testing.assert_allclose(step.area_at([1.9, 2.0, 2.1]), [1.0, 1.0, 9.0])
    assert np.all(g.areas(np.zeros((3, 2)), np.zeros((0, 2, 2))) == 1.0)  # no free surface: all at it


def test_distance_to_segments():
    seg = np.array([[[-1.0, 0.0], [1.0, 0.0]], [[5.0, 5.0], [5.0, 5.0]]])  # the second has no length
    p = np.array([[0.0, 1.0], [3.0, 0.0], [5.0, 6.0], [-4.0, -4.0]])
    np.testing.assert_allclose(distance_to_segments(p, seg), [1.0, 2.0, 1.0, 5.0])


def test_free_surface_is_the_boundary_off_the_supports():
    mesh = triangulate_polygon(np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 2.0]]), 0.2)
    surface = mesh_free_surface(mesh, default_fixed_dofs(mesh))
    assert len(surface) > 0 and np.all(surface[..., 1] == 2.0)  # the top only: base and walls are held
    np.testing.assert_allclose(np.abs(surface[:, 1, 0] - surface[:, 0, 0]).sum(), 4.0)
    nodes = mesh.nodes
    edges = corner_boundary_edges(mesh.corner_triangles)
    assert len(free_surface(nodes, edges, np.zeros(mesh.n_nodes, bool))) == len(edges)


def test_graded_mesh_meets_its_bound_with_fewer_triangles():
    loaded = pfemkit.load_scene("examples/case1.toml", {"mesh.max_area": 0.5, **GRADED})
    model = build_model(loaded)
    uniform = build_model(pfemkit.load_scene("examples/case1.toml", {"mesh.max_area": 0.5})).mesh
    mesh = model.mesh
    assert mesh.n_triangles < 0.8 * uniform.n_triangles
    np.testing.assert_allclose(mesh.area(), uniform.area(), rtol=1e-9)
    g = Grading(0.5, 1.0, 3.0, 2.0)
    centroids = mesh.nodes[mesh.corner_triangles].mean(axis=1)
    bound = g.areas(centroids, mesh_free_surface(mesh, model.fixed))
    assert np.all(mesh.areas() <= bound * (1 + 1e-9))
    assert mesh.areas().max() > 1.0  # coarse at depth
    top = mesh_free_surface(mesh, model.fixed)
    near = distance_to_segments(centroids, top) < 0.5
    assert np.all(mesh.areas()[near] <= 0.5 * (1 + 1e-9))


def test_graded_regions_keep_their_edges_and_areas():
    over = {"mesh.max_area": 0.5, "mesh.grading.depth": 0.5, "mesh.grading.transition": 2.0}
    uniform = build_model(pfemkit.load_scene("examples/layered_weak_foundation.toml", {"mesh.max_area": 0.5}))
    graded = build_model(
        pfemkit.load_scene("examples/layered_weak_foundation.toml", {**over, "mesh.grading.deep_area": 4.0})
    )
    assert graded.mesh.n_triangles < uniform.mesh.n_triangles
    for material in np.unique(uniform.element_material):
        a_u = uniform.mesh.areas()[uniform.element_material == material].sum()
        a_g = graded.mesh.areas()[graded.element_material == material].sum()
        np.testing.assert_allclose(a_g, a_u, rtol=1e-9)  # the region edges are mesh edges
    from pfemkit.fem.regions import clipped_regions

    loaded = pfemkit.load_scene("examples/layered_weak_foundation.toml")
    regions = clipped_regions(loaded.scene.geometry.vertices(), loaded.scene.regions, loaded.file)
    np.testing.assert_array_equal(element_materials(graded.mesh, regions), graded.element_material)


def test_deep_area_below_max_area_is_refused_with_its_key():
    with pytest.raises(SceneError) as info:
        pfemkit.load_scene("examples/case1.toml", {**GRADED, "mesh.grading.deep_area": 0.1})
    assert "mesh: grading.deep_area" in str(info.value) and "max_area" in str(info.value)
    with pytest.raises(SceneError) as info:
        pfemkit.load_scene("examples/case1.toml", {**GRADED, "mesh.grading.depth": -1.0})
    assert "mesh.grading.depth" in str(info.value)


def test_coarsening_and_splitting_with_local_sizes():
    x = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    movable = np.ones(3, bool)
    # 0-1 is close only within the smaller reach of the two (0.5): not; 1-2 within 2: one of them goes
    np.testing.assert_array_equal(coarsened(x, np.arange(3), movable, np.array([0.5, 2.0, 2.0])), [2])
    np.testing.assert_array_equal(coarsened(x, np.arange(3), movable, 0.5), [])
    v = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 3.0]])
    points, segs = split_segments(v, np.array([[0, 1], [1, 2]]), np.array([1.0, 10.0]))
    assert len(points) == 4 and len(segs) == 6  # the first in 5 pieces of 0.6, the second whole
    np.testing.assert_allclose(points[:, 0], [0.6, 1.2, 1.8, 2.4])


def test_remeshing_keeps_a_graded_mesh_graded():
    loaded = pfemkit.load_scene("examples/case1.toml", {"mesh.max_area": 0.5, **GRADED})
    model = build_model(loaded)
    mesh, g = model.mesh, Grading(0.5, 1.0, 3.0, 2.0)
    remesher = AlphaShapeRemesher(AlphaShapeRemesher.Settings())
    counts = [mesh.n_triangles]
    for _ in range(3):
        fixed = default_fixed_dofs(mesh)
        result = remesher.remesh(mesh.nodes[: mesh.n_corners], mesh, g, fixed)
        from pfemkit.fem.mesh import compact

        mesh, _ = compact(result.mesh)
        counts.append(mesh.n_triangles)
        np.testing.assert_allclose(mesh.area(), model.mesh.area(), rtol=1e-9)
        centroids = mesh.nodes[mesh.corner_triangles].mean(axis=1)
        bound = g.areas(centroids, mesh_free_surface(mesh, default_fixed_dofs(mesh)))
        assert np.all(mesh.areas() <= bound * (1 + 1e-9))
    assert max(counts[1:]) <= 1.05 * min(counts[1:])  # no accumulation of points from remesh to remesh
    assert (
        counts[-1]
        < 0.8 * build_model(pfemkit.load_scene("examples/case1.toml", {"mesh.max_area": 0.5})).mesh.n_triangles
    )


def test_area_weighted_statistics():
    # two triangles of areas 1 and 3 sharing an edge: particle areas (a third of each triangle's)
    from pfemkit.fem.mesh import quadratic_mesh

    mesh = quadratic_mesh(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0], [3.0, 2.0]]), np.array([[0, 1, 2], [1, 3, 2]]))
    areas = particle_areas(mesh)
    np.testing.assert_allclose(areas.sum(), mesh.area())
    np.testing.assert_allclose(areas, [1 / 3, 1 / 3 + 1, 1 / 3 + 1, 1])
    n = mesh.n_nodes
    d = np.zeros((n, 2))
    d[:4, 0] = [1.0, 2.0, 3.0, 0.0]  # particle 3 did not move
    state = RunState(
        mesh=mesh,
        sigma=np.zeros((6, 3)),
        velocity=d.copy(),
        displacement=d,
        peeq=np.zeros(6),
        t=0.0,
        step=0,
        initial_polygon=mesh.nodes[:4],
        bounds=np.zeros(3),
        area_initial=mesh.area(),
        stress_scale=1.0,
    )
    assert mean_displacement(state) == pytest.approx(2.0)  # the seed's plain mean of the moved ones
    weighted = replace(state, area_weighted=True)
    expected = (1 * (1 / 3) + 2 * (4 / 3) + 3 * (4 / 3)) / (1 / 3 + 8 / 3)  # 7/3
    assert mean_displacement(weighted) == pytest.approx(expected)
    assert mean_velocity(weighted) == pytest.approx(expected)
    assert RunState.from_arrays(weighted.to_arrays()).area_weighted is True  # a checkpoint keeps it


def test_graded_run_weights_its_statistics(tmp_path):
    over = {"mesh.max_area": 0.5, "mesh.grading.depth": 1.0, "mesh.grading.transition": 2.0}
    run = pfemkit.run("examples/case2.toml", {**over, "mesh.grading.deep_area": 2.0, "time.t_end": 1.0}, out=tmp_path)
    assert run.state.area_weighted and run.summary["steps"] == 2
    assert run.summary["mean_displacement"] == run.summary["mean_displacement_area_weighted"]
    resumed = pfemkit.resume(tmp_path, {"time.t_end": 1.5})
    assert resumed.state.area_weighted and resumed.summary["steps"] == 3


def test_graded_increments_weigh_the_nonassociated_change_by_area():
    from pfemkit.engine.nonassociated import relative_change

    graded = build_model(pfemkit.load_scene("examples/case1.toml", {"mesh.max_area": 0.5, **GRADED}))
    np.testing.assert_array_equal(graded.increment(1.0, 1.0).stress_weights, graded.ops.stress_node_weights)
    assert (
        build_model(pfemkit.load_scene("examples/case1.toml", {"mesh.max_area": 0.5}))
        .increment(1.0, 1.0)
        .stress_weights
        is None
    )  # uniform: every node alike, as before
    # two nodes of one component, areas 3 and 1: the change of the field, not of its nodes
    sigma, residual = np.array([1.0, 1.0]), np.array([0.0, 0.5])
    assert relative_change(residual, sigma) == pytest.approx(0.5 / np.sqrt(2))
    assert relative_change(residual, sigma, np.array([3.0, 1.0])) == pytest.approx(np.sqrt(0.25 / 4))
