"""Build and bind the plugins a scene names, as a run would, so that validation catches contract
errors (a law that does not keep the material contract, a backend that cannot use the law, a
weakening law that cannot work with the material) before any solve."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pfemkit.app.materials import build_materials
from pfemkit.engine.dynamics import weakening
from pfemkit.engine.material_field import MaterialField
from pfemkit.errors import SceneError
from pfemkit.fem.regions import clipped_regions
from pfemkit.plugin.contracts import MaterialLaw
from pfemkit.plugin.derived_cones import contract_reason, law_nodes

if TYPE_CHECKING:
    from pfemkit.app.scene import LoadedScene


def material_instance(loaded: LoadedScene) -> MaterialLaw:
    """The scene's material law, built; a class that cannot be built (an abstract method left out)
    is a scene error naming `material.law`."""
    plugin = loaded.plugins["material"]
    try:
        return plugin.instance()
    except TypeError as exc:
        raise SceneError(
            f"material.law: plugin {plugin.cls.__name__} cannot be built: {exc}", key="material.law", file=loaded.file
        ) from None


def check_bindings(loaded: LoadedScene) -> None:
    """Every pair of resolved plugins that meets in a run, bound once here."""
    plugins = loaded.plugins
    if "material" not in plugins:
        return
    law = material_instance(loaded)
    reason = contract_reason(law)
    if reason:
        raise SceneError(f"material.law: {reason}", key="material.law", file=loaded.file)
    materials = build_materials(loaded)
    if materials is not None:
        for i, region_law in enumerate(materials.laws[1:]):
            reason = contract_reason(region_law)
            if reason:
                raise SceneError(
                    f"regions.{i}.material.law: {reason}", key=f"regions.{i}.material.law", file=loaded.file
                )
        clipped_regions(loaded.scene.geometry.vertices(), loaded.scene.regions, loaded.file)
        # the model's law: every material on one stress node each
        law = MaterialField(materials.laws, np.arange(len(materials.laws)))
    if "solver" in plugins:
        backend = plugins["solver"].instance()
        reason = backend.check_material(law)
        if reason:
            raise SceneError(f"solver.backend: {reason}", key="solver.backend", file=loaded.file)
        if materials is not None and backend.uniform_elasticity and not materials.uniform_elasticity:
            raise SceneError(
                f"solver.backend: backend {backend.name!r} needs one E and nu for the whole model; "
                "the regions' materials give others (use backend 'clarabel')",
                key="solver.backend",
                file=loaded.file,
            )
    if "weakening" in plugins:
        try:
            factors, _ = weakening(plugins["weakening"].instance(), loaded.scene, law)
            factors(0.0, np.zeros(law_nodes(law)))
        except SceneError as exc:
            exc.file = exc.file or loaded.file
            raise
