"""Mohr–Coulomb in plane strain (σz the intermediate principal stress), associated or not.

Yield: sqrt((σx−σy)² + (2τxy)²) ≤ 2c cosφ − (σx+σy) sinφ, one cone Q³ per stress node.
Non-associated flow (ψ < φ) follows Krabbenhoft et al. (2012): with a frozen stress σ̃,

    sqrt((σx−σy)² + 4τxy²) + (σx+σy) sinψ ≤ 2c cosφ − (σ̃x+σ̃y)(sinφ − sinψ),

an associated cone of friction ψ whose apex moves with σ̃; at σ = σ̃ it is the true
yield condition, while the flow is normal to the ψ cone. The right side is clipped at
zero (no strength beyond the apex). That cone reaches past the true apex (for ψ = 0 it is a
cylinder: unlimited tension), so the substitute also carries the apex plane of the true cone,
(σx+σy) sinφ ≤ 2c cosφ, a half-space (`Cone` of dimension 1) whose flow is volumetric: the
tension cut-off that the Newton backend's return mapping has at the apex (`apex_flow`).
Without it, a dynamic step of Case 2 (ψ = 0) ended with two surface nodes in tension 3 % of
ρgH beyond the apex.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field, model_validator

from pfemkit.plugin.contracts import Cone, MaterialLaw, PluginSettings
from pfemkit.plugin.hookspecs import hookimpl

from pfemkit_plugins.material.strength import reduced_strength


class MohrCoulombSettings(PluginSettings):
    c: float = Field(ge=0.0, description="cohesion, Pa")
    phi: float = Field(ge=0.0, lt=90.0, description="friction angle, degrees")
    psi: float = Field(0.0, ge=0.0, lt=90.0, description="dilation angle, degrees; psi == phi is associated flow")

    @model_validator(mode="after")
    def _psi_not_above_phi(self):
        if self.psi > self.phi:
            raise ValueError(f"psi ({self.psi}) must not exceed phi ({self.phi})")
        return self


class MohrCoulomb(MaterialLaw):
    name = "mohr-coulomb"
    Settings = MohrCoulombSettings
    n_components = 3
    forms = frozenset({"cone", "return_mapping"})

    @property
    def associated(self) -> bool:
        return self.settings.psi == self.settings.phi

    def strength(self, rfc, rff):
        s = self.settings
        return reduced_strength(s.c, s.phi, s.psi, rfc, rff)

    def cones(self, rfc, rff, sigma_frozen=None):
        c, phi, psi = self.strength(rfc, rff)
        n = np.broadcast_shapes(np.shape(c), np.shape(phi))
        c, phi, psi = (np.broadcast_to(a, n) for a in (c, phi, psi))
        if sigma_frozen is None or self.associated:
            friction = np.sin(phi)
            h0 = 2 * c * np.cos(phi)
        else:
            friction = np.sin(psi)
            frozen_sum = sigma_frozen[:, 0] + sigma_frozen[:, 1]
            h0 = np.maximum(2 * c * np.cos(phi) - frozen_sum * (np.sin(phi) - np.sin(psi)), 0.0)
        G = np.zeros(n + (3, 3))
        G[:, 0, 0] = friction
        G[:, 0, 1] = friction
        G[:, 1, 0] = -1.0
        G[:, 1, 1] = 1.0
        G[:, 2, 2] = -2.0
        h = np.zeros(n + (3,))
        h[:, 0] = h0
        if sigma_frozen is None or self.associated:
            return [Cone(G=G, h=h)]
        apex = np.zeros(n + (1, 3))
        apex[:, 0, 0] = apex[:, 0, 1] = np.sin(phi)
        return [Cone(G=G, h=h), Cone(G=apex, h=(2 * c * np.cos(phi))[:, None])]

    def return_cones(self, rfc, rff):
        """(G_y (n, 3, 3), h (n, 3), G_f (n, 3, 3)) for return mapping: the yield cone and the cone
        of the plastic potential sqrt((σx−σy)² + 4τ²) + (σx+σy) sinψ (flow direction G_fᵀ z)."""
        cone = self.cones(rfc, rff)[0]
        Gy, h = np.array(cone.G), np.array(cone.h)
        _, _, psi = self.strength(rfc, rff)
        Gf = Gy.copy()
        Gf[:, 0, 0] = Gf[:, 0, 1] = np.broadcast_to(np.sin(psi), Gy.shape[:1])
        return Gy, h, Gf

    def return_mapping(self, sigma_trial, compliance, rfc, rff):
        """Closest point in the D⁻¹ metric (associated) or along the plastic potential (ψ < φ),
        apex included: (σ (n, 3), consistent tangent dσ/dσ_trial (n, 3, 3), multiplier (n,))."""
        from pfemkit_plugins.newton.return_mapping import node_return

        return node_return(self, sigma_trial, compliance, rfc, rff)


@hookimpl
def pfemkit_material(name):
    if name == MohrCoulomb.name:
        return MohrCoulomb
