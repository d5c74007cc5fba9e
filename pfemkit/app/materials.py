"""The materials of a scene, built from its sections: `[material]` (index 0) and one per `[[regions]]` entry (index i + 1).

Each material is a law instance with its elastic constants and density. A model with regions
holds the element material index (m,) and derives from it, for its current mesh, the per-node
law (`MaterialField`), the per-element compliance (m, ns, ns) and the per-element density (m,).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from pydantic import ValidationError

from pfemkit.engine.materials import Materials
from pfemkit.errors import SceneError
from pfemkit.plugin.contracts import MaterialLaw

if TYPE_CHECKING:
    from pfemkit.app.scene import LoadedScene


def build_materials(loaded: LoadedScene) -> Materials | None:
    """The scene's materials, or None without `[[regions]]`. Region material keys are validated by
    the region's law (a key it does not know is a scene error naming `regions.i.material.key`)."""
    from pfemkit.app.scene import _raise
    from pfemkit.plugin import registry

    scene = loaded.scene
    if not scene.regions:
        return None
    base = scene.material
    base_law = loaded.plugin("material")
    names, laws = ["material"], [_built(base_law.cls, base_law.settings, "material.law", loaded.file)]
    E, nu, rho = [base.E], [base.nu], [base.rho]
    rho_sat = [base.rho if base.rho_sat is None else base.rho_sat]
    for i, region in enumerate(scene.regions):
        m = region.material
        key = f"regions.{i}.material"
        if m.law is None or m.law == base.law:
            cls, keys = base_law.cls, {**base.plugin_keys(), **m.plugin_keys()}
        else:
            try:
                cls = registry.load("material", m.law, key=f"{key}.law")
            except SceneError as exc:
                exc.file = loaded.file
                raise
            keys = m.plugin_keys()
        try:
            settings = cls.Settings.model_validate(keys)
        except ValidationError as exc:
            _raise(exc, cls.Settings, loaded.file, prefix=("regions", str(i), "material"))
        law = _built(cls, settings, f"{key}.law", loaded.file)
        if law.n_components != laws[0].n_components:
            raise SceneError(
                f"{key}.law: material {law.name!r} has {law.n_components} stress components, "
                f"[material] {laws[0].name!r} {laws[0].n_components}: the laws of one model must agree",
                key=f"{key}.law",
                file=loaded.file,
            )
        names.append(region.name)
        laws.append(law)
        E.append(base.E if m.E is None else m.E)
        nu.append(base.nu if m.nu is None else m.nu)
        rho.append(base.rho if m.rho is None else m.rho)
        # below the water: the region's own rho_sat, else [material]'s where the region keeps its rho
        rho_sat.append(m.rho_sat if m.rho_sat is not None else (rho_sat[0] if m.rho is None else m.rho))
    return Materials(
        names, laws, np.array(E, float), np.array(nu, float), np.array(rho, float), np.array(rho_sat, float)
    )


def _built(cls, settings, key: str, file: str | None) -> MaterialLaw:
    try:
        return cls(settings)
    except TypeError as exc:
        raise SceneError(f"{key}: plugin {cls.__name__} cannot be built: {exc}", key=key, file=file) from None
