"""From a loaded scene to the engine's objects: the plugins it names, instantiated and bound."""

from __future__ import annotations

import numpy as np

from pfemkit.app.binding import material_instance
from pfemkit.app.materials import build_materials
from pfemkit.app.scene import LoadedScene
from pfemkit.engine.dynamics import Loop, make_loop
from pfemkit.engine.model import Model
from pfemkit.engine.model import build_model as _engine_model
from pfemkit.errors import SceneError
from pfemkit.fem.mesh import Mesh
from pfemkit.fem.regions import clipped_regions


def build_model(loaded: LoadedScene, mesh: Mesh | None = None, element_material: np.ndarray | None = None) -> Model:
    """The static model of a scene: its mesh (or `mesh`, whose elements' materials are
    `element_material` with regions), material laws and solver backend."""
    scene = loaded.scene
    vertices = scene.geometry.vertices()
    materials = build_materials(loaded)
    regions = None if materials is None else clipped_regions(vertices, scene.regions, loaded.file)
    return _engine_model(
        scene,
        material_instance(loaded),
        loaded.plugin("solver").instance(),
        vertices,
        mesh,
        materials=materials,
        regions=regions,
        element_material=element_material,
    )


def build_loop(loaded: LoadedScene, mesh: Mesh | None = None, element_material: np.ndarray | None = None) -> Loop:
    """The dynamic run of a scene: its model, weakening law and (unless `remesh.enabled` is false)
    remesher and mapper; `mesh` (and with regions `element_material`) replaces the scene's initial
    mesh (a resumed run's)."""
    scene = loaded.scene
    if scene.time is None:
        raise SceneError(
            "a dynamic run needs a [time] section (dt, t_end, stop_velocity)", key="time", file=loaded.file
        )
    model = build_model(loaded, mesh, element_material)
    weakening = loaded.plugin("weakening").instance()  # invalid keys are scene errors, "sudden" included
    remesher = mapper = None
    if scene.remesh.enabled:
        try:
            remesher = loaded.plugin("remesher").instance()
            mapper = loaded.plugin("mapper").instance()
        except SceneError as exc:
            exc.message += " (set remesh.enabled=false to run without remeshing)"
            raise
    try:
        return make_loop(scene, model, weakening, scene.geometry.vertices(), remesher, mapper)
    except SceneError as exc:
        exc.file = loaded.file
        raise
