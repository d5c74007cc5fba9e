"""The Newton tangent Bᵀ blockdiag(G_e) B + m·M on the free dofs, assembled by a precomputed scatter.

The sparsity pattern of the tangent is that of the element cliques and does not change while
the mesh does not, so it is found once per set of operators: each element's 12×12 block
Bₑᵀ Gₑ Bₑ is added into the CSC data through one `np.bincount` over a fixed index map,
instead of two sparse matrix products and a free-dof slice per Newton iteration. The dofs are
numbered in a fill-reducing order found once (SuperLU's minimum degree on Kᵀ + K of the first
tangent), so each factorization takes that order as given (`permc_spec="NATURAL"`) and skips
the ordering, with `SUPERLU_OPTIONS`.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

# Threshold partial pivoting (the tangent is non-symmetric for ψ < φ but diagonally strong), and
# small supernodes: SuperLU's default relaxation is slower on these 2-D tangents (several times
# at large sizes), for the same fill.
SUPERLU_OPTIONS = dict(diag_pivot_thresh=0.1, relax=1, panel_size=8)


def minimum_degree_lu(K: sp.csc_matrix):
    """Sparse LU of a structurally symmetric tangent: minimum degree on Kᵀ + K (faster than SuperLU's
    default COLAMD here) with `SUPERLU_OPTIONS`."""
    return spla.splu(K, permc_spec="MMD_AT_PLUS_A", **SUPERLU_OPTIONS)


def element_blocks(B: sp.csr_matrix, rows_per_element: int):
    """(B_e (m, r, 12), dofs (m, 12)) from the element-major rows of B, or None if B does not
    have exactly one 12-dof clique per element (then the caller assembles with sparse products)."""
    B = B.tocsr()
    m = B.shape[0] // rows_per_element
    counts = np.diff(B.indptr)
    if m * rows_per_element != B.shape[0] or not np.all(counts == counts[0]) or counts[0] == 0:
        return None
    width = int(counts[0])
    cols = B.indices.reshape(m, rows_per_element, width)
    vals = B.data.reshape(m, rows_per_element, width)
    order = np.argsort(cols, axis=2, kind="stable")
    cols = np.take_along_axis(cols, order, axis=2)
    vals = np.take_along_axis(vals, order, axis=2)
    if not np.all(cols == cols[:, :1, :]):
        return None
    return vals, cols[:, 0, :]


class TangentAssembler:
    """Assembles and factors tangents of one set of operators on the free dofs `free` (indices)."""

    def __init__(self, B: sp.csr_matrix, rows_per_element: int, free: np.ndarray, n_dofs: int, M_ff: sp.csr_matrix):
        blocks = element_blocks(B, rows_per_element)
        if blocks is None:
            raise ValueError("B has no uniform element cliques")
        self.Be, dofs = blocks
        self.n = free.size
        local = np.full(n_dofs, -1)
        local[free] = np.arange(self.n)
        self._local = local[dofs]  # (m, w) free index or −1
        self.M_ff = M_ff.tocoo()
        self._order(np.arange(self.n))
        # the first tangent fixes the ordering (see `factor`)
        self._ordered = False

    def _order(self, position: np.ndarray) -> None:
        """Build the scatter for dof numbering `position` (free index -> row/column of the matrix)."""
        self.position = position
        loc = self._local
        m, w = loc.shape
        r = np.broadcast_to(loc[:, :, None], (m, w, w)).ravel()
        c = np.broadcast_to(loc[:, None, :], (m, w, w)).ravel()
        keep = (r >= 0) & (c >= 0)
        self._keep = np.flatnonzero(keep)
        pr, pc = position[r[keep]], position[c[keep]]
        key = pc.astype(np.int64) * self.n + pr  # column-major: CSC order
        uniq, self._target = np.unique(key, return_inverse=True)
        self.indices = (uniq % self.n).astype(np.int32)
        cols = uniq // self.n
        self.indptr = np.searchsorted(cols, np.arange(self.n + 1)).astype(np.int32)
        mkey = position[self.M_ff.col].astype(np.int64) * self.n + position[self.M_ff.row]
        at = np.searchsorted(uniq, mkey)
        if np.any(at >= uniq.size) or np.any(uniq[np.minimum(at, uniq.size - 1)] != mkey):
            raise ValueError("the mass matrix reaches outside the element cliques")
        self._mass_target = at
        self.nnz = uniq.size

    def matrix(self, G: np.ndarray, mass_factor: float | None = None) -> sp.csc_matrix:
        """Σₑ Bₑᵀ Gₑ Bₑ (+ mass_factor·M) in the current dof numbering; G (m, r, r)."""
        Ke = np.einsum("eia,eij,ejb->eab", self.Be, G, self.Be, optimize=True)
        data = np.bincount(self._target, weights=Ke.ravel()[self._keep], minlength=self.nnz)
        if mass_factor is not None:
            data += np.bincount(self._mass_target, weights=mass_factor * self.M_ff.data, minlength=self.nnz)
        return sp.csc_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))

    def factor(self, G: np.ndarray, mass_factor: float | None = None) -> Factorization:
        K = self.matrix(G, mass_factor)
        if self._ordered:
            return Factorization(spla.splu(K, permc_spec="NATURAL", **SUPERLU_OPTIONS), self.position)
        # minimum degree on Kᵀ + K once; later tangents share the pattern and take its order
        lu = minimum_degree_lu(K)
        old = self.position
        self._order(_renumber(old, lu.perm_c))
        self._ordered = True
        return Factorization(lu, old)


def _renumber(position: np.ndarray, perm_c: np.ndarray) -> np.ndarray:
    """Positions after reordering the matrix (in numbering `position`) as K[ip][:, ip], ip = argsort(perm_c),
    the symmetric form of SuperLU's column order that gives the same fill."""
    ip = np.argsort(perm_c)
    new_of_old = np.empty_like(ip)
    new_of_old[ip] = np.arange(ip.size)
    return new_of_old[position]


class Factorization:
    """An LU of the tangent in a permuted numbering that solves in free-dof order."""

    def __init__(self, lu, position: np.ndarray):
        self.lu = lu
        self.position = position

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        b = np.empty_like(rhs)
        b[self.position] = rhs
        return self.lu.solve(b)[self.position]
