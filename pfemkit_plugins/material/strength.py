"""What the frictional laws (Mohr–Coulomb, Drucker–Prager) share: their c, φ, ψ and strength reduction, c / RFC, tan φ / RFF.

Dilatancy follows the reduced friction: associated laws (ψ = φ) stay associated, and a
non-associated ψ is capped at the reduced φ (ψ_r = min(ψ, φ_r)), as in the usual SSR.

A cohesion that grows with depth (an undrained strength c_u = c + k·z, the usual profile of a
normally or lightly over-consolidated clay): `c_gradient` k (Pa/m) below the elevation `c_datum`,
c(y) = c + k·max(c_datum − y, 0), constant c above it. The law is then bound to its stress nodes
(`at_points`), the elevation being where each node's soil started.
"""

from __future__ import annotations

import copy

import numpy as np
from pydantic import Field, model_validator

from pfemkit.plugin.contracts import MaterialLaw, PluginSettings, Strength


class FrictionalSettings(PluginSettings):
    """Settings of a law with cohesion `c` (Pa), friction `phi` and dilation `psi` (degrees): the
    subclass declares the three fields; this checks that the flow does not dilate more than friction,
    and adds the cohesion's growth with depth."""

    c_gradient: float = Field(
        0.0, ge=0.0, description="increase of the cohesion with depth below c_datum, Pa/m (0: the same c everywhere)"
    )
    c_datum: float | None = Field(
        None, description="elevation y (m) at and above which the cohesion is c; needed with c_gradient"
    )

    @model_validator(mode="after")
    def _psi_not_above_phi(self):
        if self.psi > self.phi:
            raise ValueError(f"psi ({self.psi}) must not exceed phi ({self.phi})")
        if self.c_gradient > 0.0 and self.c_datum is None:
            raise ValueError("c_gradient needs c_datum, the elevation (m) below which the cohesion grows")
        return self


class FrictionalLaw(MaterialLaw):
    """A law on `FrictionalSettings`: associated exactly when ψ = φ, reference strength (c, φ)."""

    _node_cohesion: np.ndarray | None = None  # (n,) Pa, when bound to its stress nodes (`at_points`)

    @property
    def associated(self) -> bool:
        return self.settings.psi == self.settings.phi

    @property
    def node_cohesion(self) -> float | np.ndarray:
        """c (Pa): one value, or one per bound stress node with a `c_gradient`."""
        return self.settings.c if self._node_cohesion is None else self._node_cohesion

    @property
    def bound_nodes(self) -> int | None:
        return None if self._node_cohesion is None else self._node_cohesion.size

    def at_points(self, points: np.ndarray) -> MaterialLaw:
        s = self.settings
        if s.c_gradient == 0.0:
            return self
        bound = copy.copy(self)
        depth = np.maximum(s.c_datum - np.asarray(points, dtype=float)[:, 1], 0.0)
        bound._node_cohesion = s.c + s.c_gradient * depth
        return bound

    def reference_strength(self) -> Strength:
        return Strength(cohesion=self.node_cohesion, friction=self.settings.phi)


def reduced_strength(c: float | np.ndarray, phi_deg: float, psi_deg: float, rfc, rff):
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
