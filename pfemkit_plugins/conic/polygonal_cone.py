"""Q³ cones replaced by inscribed regular polygons: linear inequalities per stress node.

A cone s = h − Gσ ∈ Q³ (‖(s₁, s₂)‖ ≤ s₀; for Mohr–Coulomb the disc of radius
2c cosφ − (σx+σy) sinφ in the (σx−σy, 2τxy) plane) becomes the regular n-gon inscribed
in that disc, vertices at angles 2πj/n (so that doubling n nests the polygons and the
answer can only grow), facet normals at αⱼ = 2π(j + ½)/n:

    cos αⱼ s₁ + sin αⱼ s₂ ≤ cos(π/n) s₀,   j = 0 … n−1.

The polygon lies inside the disc, so a stress field admissible for it is admissible for
the cone: the factor of safety comes out on the safe side. It contains the disc of radius
s₀ cos(π/n), i.e. Mohr–Coulomb with c cos(π/n) and sinφ' = cos(π/n) sinφ, which is at
least as strong as the material reduced by 1/r, r = min(cos(π/n), tanφ'/tanφ); so
r·FOS ≤ FOS_n ≤ FOS (r = 0.989 for n = 24, φ = 30°). s₀ ≥ 0 follows from the facets (they sum to
0 ≤ n cos(π/n) s₀). Rows have unit 2-norm in scaled stresses, which an ADMM solver's
step-size and stopping rules want.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from pfemkit.plugin.contracts import Cone


def facet_angles(n_sides: int) -> np.ndarray:
    return 2 * np.pi * (np.arange(n_sides) + 0.5) / n_sides


def polygon_rows(cones: list[Cone], n_nodes: int, ns: int, S: float, n_sides: int, n_cols: int):
    """Rows a·σ̂ ≤ u of every polygon facet (σ̂ = σ/S in columns 0 … n_nodes·ns − 1).

    Returns (A (rows, n_cols) csc, u). Rows are node-major (all facets of a node together); every node
    block is stored dense (explicit zeros kept), so the sparsity pattern does not depend
    on the strength values and a solver can take new values in place.
    """
    alpha = facet_angles(n_sides)
    cos_half = np.cos(np.pi / n_sides)
    blocks, bounds = [], []
    for cone in cones:
        if cone.dim == 1:  # a half-space G₀σ ≤ h₀ is linear already
            G = cone.G_per_node(n_nodes)[:, :1, :]
            norm = np.maximum(np.linalg.norm(G, axis=2), 1e-300)
            blocks.append(G / norm[..., None])
            bounds.append(cone.h / S / norm)
            continue
        if cone.dim != 3:
            raise ValueError(f"polygonal cones need Q³ cones or half-spaces, got a Q^{cone.dim} cone")
        G = cone.G_per_node(n_nodes)  # (n, 3, ns)
        h = cone.h / S  # (n, 3)
        # (cos(π/n) G₀ − cos αⱼ G₁ − sin αⱼ G₂) σ̂ ≤ cos(π/n) ĥ₀ − cos αⱼ ĥ₁ − sin αⱼ ĥ₂
        coef = (
            cos_half * G[:, None, 0, :]
            - np.cos(alpha)[None, :, None] * G[:, None, 1, :]
            - np.sin(alpha)[None, :, None] * G[:, None, 2, :]
        )  # (n, n_sides, ns)
        rhs = cos_half * h[:, None, 0] - np.cos(alpha)[None, :] * h[:, None, 1] - np.sin(alpha)[None, :] * h[:, None, 2]
        norm = np.linalg.norm(coef, axis=2)
        blocks.append(coef / norm[..., None])
        bounds.append(rhs / norm)
    coef = np.concatenate(blocks, axis=1)  # (n, n_blocks·n_sides, ns)
    u = np.concatenate(bounds, axis=1)
    n_rows_node = coef.shape[1]
    rows = np.arange(n_nodes)[:, None, None] * n_rows_node + np.arange(n_rows_node)[None, :, None]
    cols = np.arange(n_nodes)[:, None, None] * ns + np.arange(ns)[None, None, :]
    R, C = np.broadcast_arrays(rows, cols)
    A = sp.csc_matrix((coef.ravel(), (R.ravel(), C.ravel())), shape=(n_nodes * n_rows_node, n_cols))
    return A, u.ravel()
