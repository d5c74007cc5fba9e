"""Derived fields: strains and plastic strains at the stress nodes, PEEQ increments."""

from __future__ import annotations

import numpy as np

from pfemkit.fem.assembly import LINEAR_MASS, Operators

_LINEAR_MASS_INV = np.linalg.inv(LINEAR_MASS)


def strain_at_stress_nodes(ops: Operators, du: np.ndarray) -> np.ndarray:
    """(εx, εy, γxy[, εz=0]) at every stress node (n_s, ns): the L2 projection of ε(Δu) onto
    the linear stress space, which is exact for P2 displacements."""
    ns = ops.n_components
    weighted = (ops.B @ du).reshape(-1, 3, ns)  # ∫ L_j ε dA per element and node
    eps = np.einsum("ij,mjk->mik", _LINEAR_MASS_INV, weighted) / ops.areas[:, None, None]
    return eps.reshape(-1, ns)


def plastic_strain(ops: Operators, du: np.ndarray, dsigma: np.ndarray | None, compliance: np.ndarray) -> np.ndarray:
    """Plastic strain increment at the stress nodes: ε(Δu) − D⁻¹Δσ (rigid-plastic if dsigma is None);
    `compliance` (ns, ns) or (m, ns, ns) per element."""
    eps = strain_at_stress_nodes(ops, du)
    if dsigma is not None and compliance.ndim == 3:
        eps = eps - np.einsum("nij,nj->ni", np.repeat(compliance, 3, axis=0), dsigma)
    elif dsigma is not None:
        eps = eps - dsigma @ compliance.T
    return eps


def equivalent_strain(eps: np.ndarray) -> np.ndarray:
    """sqrt(2/3 ε:ε) of (εx, εy, γxy[, εz]) strains (εz = 0 when absent)."""
    ex, ey, g = eps[:, 0], eps[:, 1], eps[:, 2]
    ez = eps[:, 3] if eps.shape[1] > 3 else 0.0
    return np.sqrt(2.0 / 3.0 * (ex**2 + ey**2 + ez**2 + 0.5 * g**2))


def nodal_average(mesh, values: np.ndarray) -> np.ndarray:
    """Stress-node values (3m, d) or (3m,) averaged to every mesh node, mid-side nodes from their edge."""
    v = values.reshape(mesh.n_triangles * 3, -1)
    acc = np.zeros((mesh.n_nodes, v.shape[1]))
    cnt = np.zeros(mesh.n_nodes)
    idx = mesh.corner_triangles.ravel()
    np.add.at(acc, idx, v)
    np.add.at(cnt, idx, 1.0)
    acc[cnt > 0] /= cnt[cnt > 0, None]
    t = mesh.triangles
    for m, (i, j) in enumerate([(0, 1), (1, 2), (2, 0)]):
        acc[t[:, 3 + m]] = 0.5 * (acc[t[:, i]] + acc[t[:, j]])
    return acc if values.ndim > 1 else acc[:, 0]
