"""What the frictional laws (Mohr–Coulomb, Drucker–Prager) share: their c, φ, ψ and strength reduction, c / RFC, tan φ / RFF.

Dilatancy follows the reduced friction: associated laws (ψ = φ) stay associated, and a
non-associated ψ is capped at the reduced φ (ψ_r = min(ψ, φ_r)), as in the usual SSR.
"""

from __future__ import annotations

import numpy as np
from pydantic import model_validator

from pfemkit.plugin.contracts import MaterialLaw, PluginSettings, Strength


class FrictionalSettings(PluginSettings):
    """Settings of a law with cohesion `c` (Pa), friction `phi` and dilation `psi` (degrees): the
    subclass declares the three fields; this checks that the flow does not dilate more than friction."""

    @model_validator(mode="after")
    def _psi_not_above_phi(self):
        if self.psi > self.phi:
            raise ValueError(f"psi ({self.psi}) must not exceed phi ({self.phi})")
        return self


class FrictionalLaw(MaterialLaw):
    """A law on `FrictionalSettings`: associated exactly when ψ = φ, reference strength (c, φ)."""

    @property
    def associated(self) -> bool:
        return self.settings.psi == self.settings.phi

    def reference_strength(self) -> Strength:
        return Strength(cohesion=self.settings.c, friction=self.settings.phi)


def reduced_strength(c: float, phi_deg: float, psi_deg: float, rfc, rff):
    """(c_r, φ_r, ψ_r) per node, angles in radians."""
    rfc = np.asarray(rfc, dtype=float)
    rff = np.asarray(rff, dtype=float)
    phi = np.radians(phi_deg)
    c_r = c / rfc
    phi_r = np.arctan(np.tan(phi) / rff)
    if psi_deg == phi_deg:
        psi_r = phi_r
    else:
        psi_r = np.minimum(np.radians(psi_deg), phi_r)
    return c_r, phi_r, psi_r
