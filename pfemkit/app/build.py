"""From a loaded scene to the engine's objects: the plugins it names, instantiated and bound."""

from __future__ import annotations

from pfemkit.app.scene import LoadedScene
from pfemkit.engine.dynamics import Loop, make_loop
from pfemkit.engine.model import Model
from pfemkit.engine.model import build_model as _engine_model
from pfemkit.errors import SceneError
from pfemkit.fem.mesh import Mesh


def build_model(loaded: LoadedScene, mesh: Mesh | None = None) -> Model:
    """The static model of a scene: its mesh (or `mesh`), material law and solver backend."""
    scene = loaded.scene
    return _engine_model(scene, loaded.plugin("material").instance(), loaded.plugin("solver").instance(),
                         scene.geometry.vertices(), mesh)


def build_loop(loaded: LoadedScene, mesh: Mesh | None = None) -> Loop:
    """The dynamic run of a scene: its model, weakening law and (unless `remesh.enabled` is false)
    remesher and mapper; `mesh` replaces the scene's initial mesh (a resumed run's)."""
    scene = loaded.scene
    if scene.time is None:
        raise SceneError("a dynamic run needs a [time] section (dt, t_end, stop_velocity)", key="time",
                         file=loaded.file)
    model = build_model(loaded, mesh)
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
