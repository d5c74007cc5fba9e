"""Strength reduction shared by the frictional laws: c / RFC, tan φ / RFF.

Dilatancy follows the reduced friction: associated laws (ψ = φ) stay associated, and a
non-associated ψ is capped at the reduced φ (ψ_r = min(ψ, φ_r)), as in the usual SSR.
"""

from __future__ import annotations

import numpy as np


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
