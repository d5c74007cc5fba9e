"""Isotropic linear elasticity in the stress components the kernel uses.

Stress vectors are (σx, σy, τxy) with ε = (εx, εy, γxy), plane strain (σz eliminated),
or (σx, σy, τxy, σz) when a material keeps σz as an unknown (Drucker–Prager): then
the full compliance is used and εz = 0 is imposed by the equilibrium operator, whose
σz row is zero.
"""

from __future__ import annotations

import numpy as np


def compliance(E: float, nu: float, n_components: int) -> np.ndarray:
    """Compliance D⁻¹ (ε = D⁻¹σ) for 3 (plane strain) or 4 (with σz) stress components."""
    G = E / (2 * (1 + nu))
    if n_components == 3:
        a = (1 - nu**2) / E
        b = -nu * (1 + nu) / E
        return np.array([[a, b, 0.0], [b, a, 0.0], [0.0, 0.0, 1 / G]])
    if n_components == 4:
        d = 1 / E
        o = -nu / E
        return np.array([[d, o, 0, o], [o, d, 0, o], [0, 0, 1 / G, 0], [o, o, 0, d]], dtype=float)
    raise ValueError(f"n_components must be 3 or 4, got {n_components}")
