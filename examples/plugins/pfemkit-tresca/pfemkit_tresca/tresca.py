"""Tresca (undrained, φ = 0) soil in plane strain: one class declaring its cone and its strength.

    sqrt((σx−σy)² + 4τxy²) ≤ 2c/rfc   →   (2c/rfc, σx−σy, 2τxy) ∈ Q³

Associated flow, so no flow cones. The kernel derives everything else (yield function,
projection, the Newton backend's return), so this law runs with every backend and with strain
softening, which reduces c through rfc (its `rfc_residual` or `c_residual`).
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from pfemkit.plugin.contracts import Cone, MaterialLaw, PluginSettings, Strength
from pfemkit.plugin.hookspecs import hookimpl

_G = np.array([[0.0, 0.0, 0.0], [-1.0, 1.0, 0.0], [0.0, 0.0, -2.0]])  # s = h − Gσ = (2c, σx−σy, 2τxy)


class TrescaSettings(PluginSettings):
    c: float = Field(gt=0.0, description="undrained shear strength, Pa")


class Tresca(MaterialLaw):
    name = "tresca"
    Settings = TrescaSettings

    def yield_cones(self, rfc, rff):
        h = np.zeros((np.shape(rfc)[0], 3))
        h[:, 0] = 2.0 * self.settings.c / np.asarray(rfc, dtype=float)
        return [Cone(G=_G, h=h)]

    def reference_strength(self):
        return Strength(cohesion=self.settings.c, friction=0.0)


@hookimpl
def pfemkit_material(name):
    if name == Tresca.name:
        return Tresca
