"""The Newton tangent by precomputed scatter equals Bᵀ blockdiag(G) B + m·M on the free dofs, and
its factorization in the fill-reducing numbering solves in free-dof order."""

from pathlib import Path

import numpy as np
import scipy.sparse as sp

from pfemkit.app.build import build_model
from pfemkit.app.scene import load_scene
from pfemkit_plugins.newton.tangent_assembly import TangentAssembler, element_blocks

CASE2 = Path(__file__).resolve().parents[2] / "examples" / "case2.toml"


def _model():
    return build_model(load_scene(CASE2, ["mesh.max_area=1.0"]))


def _sparse_tangent(ops, G, free, mass_factor):
    m, k = G.shape[:2]
    base = (np.arange(m) * k)[:, None, None]
    r, c = np.broadcast_arrays(base + np.arange(k)[None, :, None], base + np.arange(k)[None, None, :])
    Gs = sp.csr_matrix((G.ravel(), (r.ravel(), c.ravel())), shape=(m * k, m * k))
    K = (ops.B.T @ Gs @ ops.B).tocsr()[free][:, free]
    return (K + mass_factor * ops.M.tocsr()[free][:, free]).toarray()


def test_element_blocks_rebuild_B():
    ops = _model().ops
    Be, dofs = element_blocks(ops.B, 3 * ops.n_components)
    m, r, w = Be.shape
    rows = np.broadcast_to(np.arange(m * r).reshape(m, r)[:, :, None], Be.shape)
    cols = np.broadcast_to(dofs[:, None, :], Be.shape)
    B = sp.csr_matrix((Be.ravel(), (rows.ravel(), cols.ravel())), shape=ops.B.shape)
    assert abs(B - ops.B).max() == 0


def test_scatter_tangent_equals_sparse_products_and_its_lu_solves():
    model = _model()
    ops = model.ops
    free = np.flatnonzero(~model.fixed)
    k = 3 * ops.n_components
    rng = np.random.default_rng(0)
    # non-symmetric blocks near an SPD matrix (a non-associated tangent), in stiffness units
    G = (np.eye(k) + 0.2 * rng.normal(size=(ops.areas.size, k, k))) * 1e7 / ops.areas[:, None, None]
    M_ff = ops.M.tocsr()[free][:, free]
    asm = TangentAssembler(ops.B, k, free, ops.B.shape[1], M_ff)
    expected = _sparse_tangent(ops, G, free, 4.0)
    np.testing.assert_allclose(asm.matrix(G, 4.0).toarray(), expected, rtol=1e-12, atol=1e-9 * np.abs(expected).max())
    rhs = rng.normal(size=free.size)
    for _ in range(2):  # the first factorization fixes the ordering, the second uses it
        x = asm.factor(G, 4.0).solve(rhs)
        np.testing.assert_allclose(expected @ x, rhs, atol=1e-8 * np.abs(rhs).max())
    # in the reordered numbering the matrix is the permuted tangent
    P = asm.position
    np.testing.assert_allclose(
        asm.matrix(G, 4.0).toarray()[np.ix_(P, P)], expected, rtol=1e-12, atol=1e-9 * np.abs(expected).max()
    )
