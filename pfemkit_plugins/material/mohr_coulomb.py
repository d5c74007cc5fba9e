"""Mohr–Coulomb in plane strain (σz the intermediate principal stress), associated or not.

Yield: sqrt((σx−σy)² + (2τxy)²) ≤ 2c cosφ − (σx+σy) sinφ, one cone Q³ per stress node.
The law declares this yield cone and the cone of its plastic potential (friction sinψ in place
of sinφ); the kernel (`pfemkit.plugin.derived_cones`) derives the rest. Non-associated flow (ψ < φ)
follows Krabbenhoft et al. (2012): with a frozen stress σ̃,

    sqrt((σx−σy)² + 4τxy²) + (σx+σy) sinψ ≤ 2c cosφ − (σ̃x+σ̃y)(sinφ − sinψ),

an associated cone of friction ψ whose apex moves with σ̃; at σ = σ̃ it is the true
yield condition, while the flow is normal to the ψ cone. The right side is clipped at
zero (no strength beyond the apex). That cone reaches past the true apex (for ψ = 0 it is a
cylinder: unlimited tension), so the substitute also carries the apex plane of the true cone,
(σx+σy) sinφ ≤ 2c cosφ, a half-space (`Cone` of dimension 1) whose flow is volumetric: the
tension cut-off that the Newton backend's return mapping has at the apex (`apex_flow`).
Without it, stress nodes pulled into tension can end beyond the true apex (docs/formulation.md §6).

Tension cut-off (`tension_cutoff` T): the largest principal stress σ1 ≤ T, a second cone per node of
the same form, sqrt((σx−σy)² + 4τxy²) ≤ 2T − (σx+σy), with associated flow (a crack opens normal to
σ1) and T reduced with c by RFC. It matters where T is below the apex c·cot φ; note that the apex
itself does not move under strength reduction (c/F over tan φ/F), so without a cut-off a body held
in isotropic tension never fails by reducing its strength.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from pfemkit.plugin.contracts import Cone
from pfemkit.plugin.hookspecs import hookimpl
from pfemkit_plugins.material.strength import FrictionalLaw, FrictionalSettings, reduced_strength


class MohrCoulombSettings(FrictionalSettings):
    c: float = Field(ge=0.0, description="cohesion, Pa")
    phi: float = Field(ge=0.0, lt=90.0, description="friction angle, degrees")
    psi: float = Field(0.0, ge=0.0, lt=90.0, description="dilation angle, degrees; psi == phi is associated flow")
    tension_cutoff: float | None = Field(
        None,
        ge=0.0,
        description="largest principal stress allowed (tension positive), Pa, reduced with c by RFC; "
        "default: none (the Mohr-Coulomb apex c·cot φ)",
    )


class MohrCoulomb(FrictionalLaw):
    name = "mohr-coulomb"
    Settings = MohrCoulombSettings
    n_components = 3
    forms = frozenset({"cone", "return_mapping"})

    def _reduced(self, rfc, rff):
        s = self.settings
        c, phi, psi = reduced_strength(self.node_cohesion, s.phi, s.psi, rfc, rff)
        n = np.broadcast_shapes(np.shape(c), np.shape(phi))
        return tuple(np.broadcast_to(a, n) for a in (c, phi, psi))

    @staticmethod
    def _cone(friction: np.ndarray, h0: np.ndarray) -> Cone:
        G = np.zeros(friction.shape + (3, 3))
        G[:, 0, 0] = friction
        G[:, 0, 1] = friction
        G[:, 1, 0] = -1.0
        G[:, 1, 1] = 1.0
        G[:, 2, 2] = -2.0
        h = np.zeros(friction.shape + (3,))
        h[:, 0] = h0
        return Cone(G=G, h=h)

    def _cutoff(self, rfc, n: int) -> list[Cone]:
        """σ1 ≤ T / RFC as a cone of unit friction (none without a `tension_cutoff`)."""
        t = self.settings.tension_cutoff
        if t is None:
            return []
        return [self._cone(np.ones(n), np.broadcast_to(2.0 * t / np.asarray(rfc, dtype=float), (n,)))]

    def yield_cones(self, rfc, rff):
        c, phi, _ = self._reduced(rfc, rff)
        return [self._cone(np.sin(phi), 2 * c * np.cos(phi))] + self._cutoff(rfc, phi.shape[0])

    def flow_cones(self, rfc, rff):
        """The plastic potential sqrt((σx−σy)² + 4τ²) + (σx+σy) sinψ (and the cut-off's own cone)."""
        if self.associated:
            return None
        c, phi, psi = self._reduced(rfc, rff)
        return [self._cone(np.sin(psi), 2 * c * np.cos(phi))] + self._cutoff(rfc, phi.shape[0])


@hookimpl
def pfemkit_material(name):
    if name == MohrCoulomb.name:
        return MohrCoulomb
