"""Tresca (undrained) soil with a tension cut-off, as two second-order cones per stress node.

Plane strain, tension positive. With c the undrained strength and T the largest principal
stress allowed (σ1 ≤ T):

    Tresca      sqrt((σx−σy)² + 4τxy²) ≤ 2c               → (2c, σx−σy, 2τxy) ∈ Q³
    cut-off     sqrt((σx−σy)² + 4τxy²) ≤ 2T − (σx+σy)     → (2T − σx − σy, σx−σy, 2τxy) ∈ Q³

(σ1 = (σx+σy)/2 + sqrt(((σx−σy)/2)² + τxy²) ≤ T is the second line.) Strength reduction
divides both strengths by the cohesion factor: c/rfc and T/rfc; there is no friction, so
rff has no effect.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from pfemkit.plugin.contracts import Cone, MaterialLaw, PluginSettings, Strength
from pfemkit.plugin.hookspecs import hookimpl

# s = h − G σ with σ = (σx, σy, τxy): rows 1 and 2 give (σx − σy, 2τxy) in both cones.
_G_TRESCA = np.array([[0.0, 0.0, 0.0], [-1.0, 1.0, 0.0], [0.0, 0.0, -2.0]])
_G_CUTOFF = np.array([[1.0, 1.0, 0.0], [-1.0, 1.0, 0.0], [0.0, 0.0, -2.0]])


class TrescaTensionCutoffSettings(PluginSettings):
    c: float = Field(gt=0.0, description="undrained shear strength, Pa")
    tension_cutoff: float = Field(ge=0.0, description="largest principal stress allowed (tension positive), Pa")


class TrescaTensionCutoff(MaterialLaw):
    name = "tresca-tension-cutoff"
    Settings = TrescaTensionCutoffSettings
    n_components = 3
    # two cones per node: conic backends only (the Newton backend returns onto a single cone)

    def reference_strength(self):
        return Strength(cohesion=self.settings.c, friction=0.0)

    def yield_cones(self, rfc, rff):
        # associated flow (no flow_cones); rff is irrelevant without friction
        rfc = np.atleast_1d(np.asarray(rfc, dtype=float))
        c = self.settings.c / rfc
        t = self.settings.tension_cutoff / rfc
        h_tresca = np.zeros((rfc.size, 3))
        h_tresca[:, 0] = 2.0 * c
        h_cutoff = np.zeros((rfc.size, 3))
        h_cutoff[:, 0] = 2.0 * t
        return [Cone(G=_G_TRESCA, h=h_tresca), Cone(G=_G_CUTOFF, h=h_cutoff)]


@hookimpl
def pfemkit_material(name):
    if name == TrescaTensionCutoff.name:
        return TrescaTensionCutoff
