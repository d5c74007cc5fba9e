"""Vectorized assembly of the T6/3 operators over all elements at once.

- `B`  (n_stress_dofs, n_u_dofs): B = Σ_e ∫ N_σᵀ B_u dA, internal force Bᵀσ.
- `C`  (n_stress_dofs, n_stress_dofs): block-diagonal compliance Σ_e ∫ N_σᵀ D⁻¹ N_σ dA.
- `M`  (n_u_dofs, n_u_dofs): consistent mass ∫ ρ Nᵀ N dA (a row-sum lumped P2 mass has
  zero corner entries, which is why it is not offered).
- `mass_root` (12·n_elements, n_u_dofs): R with RᵀR = M, element by element (R_e = √(ρA) Lᵀ with
  L the Cholesky factor of the reference P2 mass, once per displacement direction). It lets a
  conic program carry inertia as ½‖r‖² with Rᵀr in equilibrium, whose KKT system fills in no more
  than the static one (formulation.md §1).
- `f`  (n_u_dofs,): gravity load ∫ ρ Nᵀ (0, −g) dA.

Stress dof (e, j, k) is at index (3e + j)·ns + k; displacement dof (node, d) at 2·node + d.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from pfemkit.fem.element import (
    QUAD2_POINTS,
    QUAD2_WEIGHTS,
    QUAD4_POINTS,
    QUAD4_WEIGHTS,
    geometry,
    p2_gradients,
    p2_shape,
    strain_operator,
)
from pfemkit.fem.mesh import Mesh

# ∫ L_i L_j dA / A on a triangle.
LINEAR_MASS = (np.ones((3, 3)) + np.eye(3)) / 12.0


@dataclass(frozen=True)
class Operators:
    B: sp.csr_matrix
    C: sp.csr_matrix
    M: sp.csr_matrix
    f: np.ndarray
    mass_root: sp.csr_matrix
    areas: np.ndarray  # (m,)
    n_components: int

    @property
    def n_stress_nodes(self) -> int:
        return self.areas.shape[0] * 3

    @property
    def stress_node_weights(self) -> np.ndarray:
        """∫ L_j dA for every stress node (m*3,): the area each stress node stands for."""
        return np.repeat(self.areas / 3.0, 3)


def element_dofs(mesh: Mesh) -> np.ndarray:
    """Displacement dofs of each element (m, 12) in (ux0, uy0, ..., ux5, uy5) order."""
    t = mesh.triangles
    return np.stack([2 * t, 2 * t + 1], axis=2).reshape(t.shape[0], 12)


def equilibrium_operator(mesh: Mesh, n_components: int) -> tuple[sp.csr_matrix, np.ndarray]:
    corners = mesh.nodes[mesh.corner_triangles]
    area, gradL = geometry(corners)
    if np.any(area <= 0):
        bad = np.flatnonzero(area <= 0)[:5]
        raise ValueError(f"mesh has {np.sum(area <= 0)} inverted or degenerate triangles (first: {bad.tolist()})")
    dN = p2_gradients(gradL, QUAD2_POINTS)  # (m, q, 6, 2)
    Bu = strain_operator(dN)  # (m, q, 3, 12)
    # Be[e, j, k, a] = Σ_q w_q A L_j(q) Bu[e, q, k, a]
    Be3 = np.einsum("q,qj,mqka->mjka", QUAD2_WEIGHTS, QUAD2_POINTS, Bu) * area[:, None, None, None]
    m = mesh.n_triangles
    Be = np.zeros((m, 3, n_components, 12))
    Be[:, :, :3, :] = Be3
    rows = np.arange(m * 3 * n_components).reshape(m, 3 * n_components)
    dofs = element_dofs(mesh)
    R = np.broadcast_to(rows[:, :, None], (m, 3 * n_components, 12))
    Cc = np.broadcast_to(dofs[:, None, :], (m, 3 * n_components, 12))
    B = sp.csr_matrix(
        (Be.reshape(m, 3 * n_components, 12).ravel(), (R.ravel(), Cc.ravel())),
        shape=(m * 3 * n_components, 2 * mesh.n_nodes),
    )
    return B, area


def compliance_operator(areas: np.ndarray, compliance: np.ndarray) -> sp.csr_matrix:
    """Block-diagonal C: one (3·ns × 3·ns) block per element, A_e · LINEAR_MASS ⊗ D⁻¹; `compliance`
    (ns, ns) for one material or (m, ns, ns) per element."""
    if compliance.ndim == 2:
        block = np.kron(LINEAR_MASS, compliance)  # (3ns, 3ns)
        return _block_diag(areas[:, None, None] * block[None])
    m, ns, _ = compliance.shape
    blocks = np.einsum("ij,mkl->mikjl", LINEAR_MASS, compliance).reshape(m, 3 * ns, 3 * ns)
    return _block_diag(areas[:, None, None] * blocks)


def _block_diag(blocks: np.ndarray) -> sp.csr_matrix:
    m, k, _ = blocks.shape
    base = (np.arange(m) * k)[:, None, None]
    r = base + np.arange(k)[None, :, None]
    c = base + np.arange(k)[None, None, :]
    r, c = np.broadcast_arrays(r, c)
    return sp.csr_matrix((blocks.ravel(), (r.ravel(), c.ravel())), shape=(m * k, m * k))


# ∫ N_a N_b dA / A of the P2 shape functions (exact with the degree-4 rule), and its Cholesky factor.
_N4 = p2_shape(QUAD4_POINTS)
P2_MASS = np.einsum("q,qa,qb->ab", QUAD4_WEIGHTS, _N4, _N4)
P2_MASS_CHOLESKY = np.linalg.cholesky(P2_MASS)  # lower: P2_MASS = L Lᵀ


def mass_root(mesh: Mesh, rho) -> sp.csr_matrix:
    """R (12 m, 2 n) with RᵀR = M: rows (e, direction d, k) hold √(ρ_e A_e) (Lᵀ)_kj at dof 2·t[e, j] + d."""
    area, _ = geometry(mesh.nodes[mesh.corner_triangles])
    rho_e = np.broadcast_to(np.asarray(rho, dtype=float), area.shape)
    m = mesh.n_triangles
    Lt = P2_MASS_CHOLESKY.T  # (k, j), upper triangular
    k_idx, j_idx = np.nonzero(Lt)
    vals = np.sqrt(rho_e * area)[:, None] * Lt[k_idx, j_idx][None, :]  # (m, nnz)
    t = mesh.triangles
    rows, cols, data = [], [], []
    for d in (0, 1):
        rows.append((np.arange(m)[:, None] * 12 + 6 * d + k_idx[None, :]).ravel())
        cols.append((2 * t[:, j_idx] + d).ravel())
        data.append(vals.ravel())
    return sp.csr_matrix(
        (np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))), shape=(12 * m, 2 * mesh.n_nodes)
    )


def mass_and_gravity(mesh: Mesh, rho, g: float) -> tuple[sp.csr_matrix, np.ndarray]:
    corners = mesh.nodes[mesh.corner_triangles]
    area, _ = geometry(corners)
    rho_e = np.broadcast_to(np.asarray(rho, dtype=float), area.shape)
    Me = P2_MASS[None] * (rho_e * area)[:, None, None]
    t = mesh.triangles
    m = mesh.n_triangles
    rows = np.broadcast_to(t[:, :, None], (m, 6, 6))
    cols = np.broadcast_to(t[:, None, :], (m, 6, 6))
    Ms = sp.csr_matrix((Me.ravel(), (rows.ravel(), cols.ravel())), shape=(mesh.n_nodes, mesh.n_nodes))
    M = sp.kron(Ms, sp.eye(2), format="csr")
    N2 = p2_shape(QUAD2_POINTS)
    integral_N = np.einsum("q,qa->a", QUAD2_WEIGHTS, N2)[None] * area[:, None]  # (m, 6)
    fy = np.zeros(mesh.n_nodes)
    np.add.at(fy, t.ravel(), (-g * rho_e[:, None] * integral_N).ravel())
    f = np.zeros(2 * mesh.n_nodes)
    f[1::2] = fy
    return M, f


def assemble(mesh: Mesh, compliance: np.ndarray, rho, g: float) -> Operators:
    """`compliance` (ns, ns) or (m, ns, ns) per element; `rho` (kg/m³) a scalar or (m,) per element."""
    ns = compliance.shape[-1]
    B, area = equilibrium_operator(mesh, ns)
    C = compliance_operator(area, compliance)
    M, f = mass_and_gravity(mesh, rho, g)
    return Operators(B=B, C=C, M=M, f=f, mass_root=mass_root(mesh, rho), areas=area, n_components=ns)
