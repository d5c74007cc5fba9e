"""Drucker–Prager with σz as a fourth stress unknown, matched to Mohr–Coulomb.

Yield √J2 + α I1 ≤ k with √J2 = ‖((σx−σy)/√6, (σy−σz)/√6, (σz−σx)/√6, τxy)‖, one cone Q⁵
per stress node. Plastic potential √J2 + β I1.

`match = "plane-strain"` (default) makes the DP cone collapse exactly like MC (φ, c, ψ)
in plane strain (εz plastic = 0 at failure). With r = 1/√(1 − 3β²):

    β = sinψ / √(3(3 + sin²ψ)),  α = r sinφ / (3(1 + r β sinφ)),  k = 3 α c / tanφ

which gives α = tanφ/√(9 + 12 tan²φ), k = 3c/√(9 + 12 tan²φ) for ψ = φ and
α = sinφ/3, k = c cosφ for ψ = 0 (the pairs of the formulation notes); for φ = 0, k = c r.
`"compression"` / `"extension"` are the 3-D cones through the MC compression or extension
meridians. Non-associated flow uses the frozen-stress substitute of Krabbenhoft et al.:
√J2 + β I1 ≤ k − (α − β) Ĩ1, with the apex plane of the true cone α I1 ≤ k beside it (a
half-space; see mohr_coulomb.py).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from pfemkit.plugin.contracts import Cone, MaterialLaw, PluginSettings
from pfemkit.plugin.hookspecs import hookimpl

from pfemkit_plugins.material.strength import reduced_strength

_S6 = 1 / np.sqrt(6.0)
_G_DEV = np.array(
    [
        [-_S6, _S6, 0.0, 0.0],  # −(σx−σy)/√6
        [0.0, -_S6, 0.0, _S6],  # −(σy−σz)/√6
        [_S6, 0.0, 0.0, -_S6],  # −(σz−σx)/√6
        [0.0, 0.0, -1.0, 0.0],  # −τxy
    ]
)
_I1 = np.array([1.0, 1.0, 0.0, 1.0])
_S12 = 1 / np.sqrt(12.0)
_G_DEV_SQUARE = np.array(  # −(σx−σy)/2, −(σx+σy−2σz)/(2√3), −τxy: the same √J2 with 3 rows
    [
        [-0.5, 0.5, 0.0, 0.0],
        [-_S12, -_S12, 0.0, 2 * _S12],
        [0.0, 0.0, -1.0, 0.0],
    ]
)


class DruckerPragerSettings(PluginSettings):
    c: float = Field(ge=0.0, description="cohesion of the matched Mohr–Coulomb material, Pa")
    phi: float = Field(ge=0.0, lt=90.0, description="friction angle of the matched Mohr–Coulomb material, degrees")
    psi: float = Field(0.0, ge=0.0, lt=90.0, description="dilation angle, degrees; psi == phi is associated flow")
    match: Literal["plane-strain", "compression", "extension"] = Field(
        "plane-strain", description="how the DP cone is fitted to Mohr–Coulomb"
    )

    @model_validator(mode="after")
    def _psi_not_above_phi(self):
        if self.psi > self.phi:
            raise ValueError(f"psi ({self.psi}) must not exceed phi ({self.phi})")
        return self


def dp_parameters(c, phi, psi, match: str = "plane-strain"):
    """(α, k, β) of the DP cone matched to MC (c in Pa, angles in radians)."""
    sphi, spsi = np.sin(phi), np.sin(psi)
    if match == "plane-strain":
        beta = spsi / np.sqrt(3 * (3 + spsi**2))
        r = 1 / np.sqrt(1 - 3 * beta**2)
        alpha = r * sphi / (3 * (1 + r * beta * sphi))
        k = c * np.cos(phi) * r / (1 + r * beta * sphi)
        return alpha, k, beta
    sign = -1.0 if match == "compression" else 1.0
    denom = np.sqrt(3) * (3 + sign * sphi)
    alpha = 2 * sphi / denom
    k = 6 * c * np.cos(phi) / denom
    beta = 2 * spsi / (np.sqrt(3) * (3 + sign * spsi))
    return alpha, k, beta


class DruckerPrager(MaterialLaw):
    name = "drucker-prager"
    Settings = DruckerPragerSettings
    n_components = 4
    forms = frozenset({"cone", "return_mapping"})

    @property
    def associated(self) -> bool:
        return self.settings.psi == self.settings.phi

    def parameters(self, rfc, rff):
        s = self.settings
        c, phi, psi = reduced_strength(s.c, s.phi, s.psi, rfc, rff)
        return dp_parameters(c, phi, psi, s.match)

    def cones(self, rfc, rff, sigma_frozen=None):
        alpha, k, beta = (np.atleast_1d(a) for a in self.parameters(rfc, rff))
        n = np.broadcast_shapes(alpha.shape, k.shape)
        alpha, k, beta = (np.broadcast_to(a, n) for a in (alpha, k, beta))
        if sigma_frozen is None or self.associated:
            friction, h0 = alpha, k
        else:
            frozen_I1 = sigma_frozen @ _I1
            friction, h0 = beta, np.maximum(k - (alpha - beta) * frozen_I1, 0.0)
        G = np.zeros(n + (5, 4))
        G[:, 0, :] = friction[:, None] * _I1
        G[:, 1:, :] = _G_DEV
        h = np.zeros(n + (5,))
        h[:, 0] = h0
        if sigma_frozen is None or self.associated:
            return [Cone(G=G, h=h)]
        apex = (alpha[:, None] * _I1)[:, None, :]
        return [Cone(G=G, h=h), Cone(G=apex, h=np.asarray(k, float)[:, None])]

    def return_cones(self, rfc, rff):
        """(G_y (n, 4, 4), h (n, 4), G_f (n, 4, 4)) for return mapping: √J2 + αI1 ≤ k written
        with an orthonormal deviatoric basis, √J2 = ‖((σx−σy)/2, (σx+σy−2σz)/(2√3), τxy)‖,
        so that G is square; the flow cone has β in place of α."""
        alpha, k, beta = (np.atleast_1d(a) for a in self.parameters(rfc, rff))
        n = np.broadcast_shapes(alpha.shape, k.shape, beta.shape)
        alpha, k, beta = (np.broadcast_to(a, n) for a in (alpha, k, beta))
        Gy = np.zeros(n + (4, 4))
        Gy[:, 0, :] = alpha[:, None] * _I1
        Gy[:, 1:, :] = _G_DEV_SQUARE
        Gf = Gy.copy()
        Gf[:, 0, :] = beta[:, None] * _I1
        h = np.zeros(n + (4,))
        h[:, 0] = k
        return Gy, h, Gf

    def return_mapping(self, sigma_trial, compliance, rfc, rff):
        """Closest point in the D⁻¹ metric (β = α) or along the plastic potential √J2 + βI1,
        apex included: (σ (n, 4), consistent tangent dσ/dσ_trial (n, 4, 4), multiplier (n,))."""
        from pfemkit_plugins.newton.return_mapping import node_return

        return node_return(self, sigma_trial, compliance, rfc, rff)


@hookimpl
def pfemkit_material(name):
    if name == DruckerPrager.name:
        return DruckerPrager
