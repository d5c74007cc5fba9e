"""Drucker–Prager with σz as a fourth stress unknown, matched to Mohr–Coulomb.

Yield √J2 + α I1 ≤ k with √J2 = ‖((σx−σy)/2, (σx+σy−2σz)/(2√3), τxy)‖, one cone Q⁴
per stress node. Plastic potential √J2 + β I1.

`match = "plane-strain"` (default) makes the DP cone collapse exactly like MC (φ, c, ψ)
in plane strain (εz plastic = 0 at failure). With r = 1/√(1 − 3β²):

    β = sinψ / √(3(3 + sin²ψ)),  α = r sinφ / (3(1 + r β sinφ)),  k = 3 α c / tanφ

which gives α = tanφ/√(9 + 12 tan²φ), k = 3c/√(9 + 12 tan²φ) for ψ = φ and
α = sinφ/3, k = c cosφ for ψ = 0 (the pairs of the formulation notes); for φ = 0, k = c r.
`"compression"` / `"extension"` are the 3-D cones through the MC compression or extension
meridians. The law declares the yield cone and the flow cone (β in place of α); the kernel
derives the frozen-stress substitute of Krabbenhoft et al. for non-associated flow,
√J2 + β I1 ≤ k − (α − β) Ĩ1, with the apex plane of the true cone α I1 ≤ k beside it (a
half-space; see mohr_coulomb.py).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from pfemkit.plugin.contracts import Cone
from pfemkit.plugin.hookspecs import hookimpl
from pfemkit_plugins.material.strength import FrictionalLaw, FrictionalSettings, reduced_strength

_I1 = np.array([1.0, 1.0, 0.0, 1.0])
_S12 = 1 / np.sqrt(12.0)
_G_DEV_SQUARE = np.array(  # −(σx−σy)/2, −(σx+σy−2σz)/(2√3), −τxy: the same √J2 with 3 rows
    [
        [-0.5, 0.5, 0.0, 0.0],
        [-_S12, -_S12, 0.0, 2 * _S12],
        [0.0, 0.0, -1.0, 0.0],
    ]
)


class DruckerPragerSettings(FrictionalSettings):
    c: float = Field(ge=0.0, description="cohesion of the matched Mohr–Coulomb material, Pa")
    phi: float = Field(ge=0.0, lt=90.0, description="friction angle of the matched Mohr–Coulomb material, degrees")
    psi: float = Field(0.0, ge=0.0, lt=90.0, description="dilation angle, degrees; psi == phi is associated flow")
    match: Literal["plane-strain", "compression", "extension"] = Field(
        "plane-strain", description="how the DP cone is fitted to Mohr–Coulomb"
    )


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


class DruckerPrager(FrictionalLaw):
    name = "drucker-prager"
    Settings = DruckerPragerSettings
    n_components = 4
    forms = frozenset({"cone", "return_mapping"})

    def parameters(self, rfc, rff):
        s = self.settings
        c, phi, psi = reduced_strength(self.node_cohesion, s.phi, s.psi, rfc, rff)
        alpha, k, beta = (np.atleast_1d(a) for a in dp_parameters(c, phi, psi, s.match))
        n = np.broadcast_shapes(alpha.shape, k.shape, beta.shape)
        return tuple(np.broadcast_to(a, n) for a in (alpha, k, beta))

    @staticmethod
    def _cone(friction: np.ndarray, k: np.ndarray) -> Cone:
        # √J2 with an orthonormal deviatoric basis: G square (4 × 4), one cone Q⁴ per node
        G = np.zeros(friction.shape + (4, 4))
        G[:, 0, :] = friction[:, None] * _I1
        G[:, 1:, :] = _G_DEV_SQUARE
        h = np.zeros(friction.shape + (4,))
        h[:, 0] = k
        return Cone(G=G, h=h)

    def yield_cones(self, rfc, rff):
        alpha, k, _ = self.parameters(rfc, rff)
        return [self._cone(alpha, k)]

    def flow_cones(self, rfc, rff):
        """The plastic potential √J2 + β I1."""
        if self.associated:
            return None
        _, k, beta = self.parameters(rfc, rff)
        return [self._cone(beta, k)]


@hookimpl
def pfemkit_material(name):
    if name == DruckerPrager.name:
        return DruckerPrager
