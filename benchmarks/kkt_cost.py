"""What one interior-point iteration of a dynamic increment costs, and what a condensed one would.

    python benchmarks/kkt_cost.py [--scene examples/case2.toml] [--repeat 5] [--out DIR]

Takes the first dynamic increment of the scene's run (the README run by default) as the conic
program Clarabel is given (`conic_program.build`) and times, in one process:

  clarabel_iteration   one interior-point iteration of Clarabel on it, with the backend's settings
                       at its full tolerance (the mean over a solve, from its termination
                       callback's timestamps; the run's early passes stop looser, without refinement)
  kkt_refactor         a numeric LDLᵀ refactorization (qdldl, the library Clarabel uses) of the
                       quasi-definite KKT matrix [P + εI, Aᵀ; A, −I] of the same pattern
  condensed_*          what a structure-exploiting interior-point backend would do instead: the
                       Hessian blocks H_e = Ĉ_e + G_eᵀ W_e⁻² G_e of each element's 9 stress unknowns
                       (block diagonal: the T6/3 stress is discontinuous), their batched inverse,
                       the Schur complement S = B̂ᵀ H⁻¹ B̂ + R̂ R̂ᵀ on the free dofs assembled element
                       by element into a fixed pattern, and its qdldl refactorization

  condensed_*_cholmod  the same condensed system refactorized by CHOLMOD's supernodal Cholesky
                       (S is positive definite), through kvxopt's wheel, which bundles SuiteSparse
                       (`pip install kvxopt`; scikit-sparse has no wheel here): skipped without it

W⁻² is a stand-in (a positive diagonal on the cone rows): the pattern and so the cost are those of
any iterate. The condensed figures are a lower bound on such a backend's iteration (no cone algebra,
line search or right-hand sides); Clarabel's include everything. Needs `qdldl` (installed with the
`osqp` extra). Writes DIR/kkt_cost.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

import pfemkit
from pfemkit_plugins.conic import clarabel_backend, conic_program

ROOT = Path(__file__).resolve().parents[1]


def first_dynamic_program(scene: Path) -> conic_program.ConicProgram:
    """The conic program of the run's first dynamic increment (the run stops after one step)."""
    captured: list[conic_program.ConicProgram] = []
    build = clarabel_backend.ClarabelBackend._program

    def keep(self, problem, cones, kind):
        prog = build(self, problem, cones, kind)
        if kind == "dynamic" and not captured:
            captured.append(prog)
        return prog

    clarabel_backend.ClarabelBackend._program = keep
    try:
        dt = pfemkit.load_scene(scene).scene.time.dt
        pfemkit.run(scene, [f"time.t_end={dt}"], out=None)
    finally:
        clarabel_backend.ClarabelBackend._program = build
    if not captured:
        raise SystemExit(f"{scene}: the run solved no dynamic increment with clarabel")
    return captured[0]


def clarabel_iteration(prog: conic_program.ConicProgram) -> tuple[float, int]:
    import clarabel

    cones = [clarabel.ZeroConeT(prog.n_eq)]
    for k, count in conic_program.cone_runs(prog.cone_dims):
        cones += [clarabel.NonnegativeConeT(count)] if k == 1 else [clarabel.SecondOrderConeT(k)] * count
    # the backend's own settings for a pass at its full tolerance (iterative refinement included)
    st = clarabel_backend.ClarabelBackend(clarabel_backend.ClarabelSettings())._settings()
    st.presolve_enable = False
    solver = clarabel.DefaultSolver(prog.P, prog.q, prog.A, prog.b, cones, st)
    stamps: list[float] = []
    solver.set_termination_callback(lambda info: stamps.append(time.perf_counter()) or False)
    sol = solver.solve()
    return float(np.mean(np.diff(stamps))), int(sol.iterations)


def best(f, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return min(times)


def cholmod_refactor_s(S: sp.csc_matrix, repeat: int) -> float | None:
    """CHOLMOD's supernodal numeric Cholesky of S on its symbolic analysis (None without kvxopt)."""
    try:
        from kvxopt import cholmod, spmatrix
    except ImportError:
        print("kvxopt is not installed: no CHOLMOD figures (pip install kvxopt)")
        return None
    lower = sp.tril(S).tocoo()
    A = spmatrix(lower.data.tolist(), lower.row.tolist(), lower.col.tolist(), size=S.shape)
    cholmod.options["supernodal"] = 2  # supernodal always: what a backend would choose at these sizes
    factor = cholmod.symbolic(A)
    return best(lambda: cholmod.numeric(A, factor), repeat)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", type=Path, default=ROOT / "examples" / "case2.toml")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", type=Path, default=Path("bench-kkt-cost"))
    a = ap.parse_args()
    try:
        import qdldl
    except ImportError:
        raise SystemExit('kkt_cost.py needs qdldl: pip install -e ".[osqp]" (or pip install qdldl)') from None

    prog = first_dynamic_program(a.scene)
    n, n_eq, n_sigma = prog.P.shape[0], prog.n_eq, prog.n_sigma
    per_element = 9  # T6/3: three stress nodes of three components, not shared between elements
    m = n_sigma // per_element
    P = (prog.P + sp.triu(prog.P, 1).T).tocsr()
    A = prog.A.tocsr()
    Bt, R = A[:n_eq, :n_sigma].tocsc(), A[:n_eq, n_sigma:].tocsr()
    G = A[n_eq:, :n_sigma].tocsr()
    W2 = sp.diags(np.random.default_rng(0).uniform(0.5, 2.0, G.shape[0]))
    H = (P[:n_sigma, :n_sigma] + G.T @ W2 @ G).tocoo()
    if not np.array_equal(H.row // per_element, H.col // per_element):
        raise SystemExit("the stress Hessian is not block diagonal by element: not a T6/3 program")

    kkt = sp.bmat([[P + 1e-8 * sp.identity(n), A.T], [A, -sp.identity(A.shape[0])]], format="csc")
    ldl = qdldl.Solver(kkt)
    kkt_refactor = best(lambda: ldl.update(kkt), a.repeat)
    clarabel_s, iterations = clarabel_iteration(prog)

    # element blocks of B̂ᵀ (the free dofs each element's 9 stress unknowns load) and their slots in S
    dofs = np.full((m, 12), -1)
    Be = np.zeros((m, 12, per_element))
    for e in range(m):
        block = Bt[:, per_element * e : per_element * (e + 1)]
        rows = np.unique(block.indices)
        dofs[e, : rows.size] = rows
        Be[e, : rows.size] = block[rows].toarray()
    used = dofs >= 0
    pairs = used[:, :, None] & used[:, None, :]
    I = np.broadcast_to(dofs[:, :, None], pairs.shape)[pairs]
    J = np.broadcast_to(dofs[:, None, :], pairs.shape)[pairs]
    RRt = (R @ R.T).tocoo()
    pattern = sp.csr_matrix((np.ones(I.size + RRt.nnz), (np.r_[I, RRt.row], np.r_[J, RRt.col])), shape=(n_eq, n_eq))
    pattern.sum_duplicates()
    pattern.sort_indices()
    # each stored entry of S as row·n + column, sorted as CSR stores them: where an element entry adds in
    flat = np.repeat(np.arange(n_eq), np.diff(pattern.indptr)).astype(np.int64) * n_eq + pattern.indices
    slot = np.searchsorted(flat, I.astype(np.int64) * n_eq + J)
    rr_slot = np.searchsorted(flat, RRt.row.astype(np.int64) * n_eq + RRt.col)
    rr_data = np.bincount(rr_slot, weights=RRt.data, minlength=flat.size)
    BeT = np.ascontiguousarray(Be.transpose(0, 2, 1))
    Hb = np.zeros((m, per_element, per_element))
    Hb[H.row // per_element, H.row % per_element, H.col % per_element] = H.data

    def hessian_blocks() -> sp.csr_matrix:
        return (P[:n_sigma, :n_sigma] + G.T @ W2 @ G).tocsr()

    def schur() -> np.ndarray:
        blocks = Be @ (np.linalg.inv(Hb) @ BeT)
        return rr_data + np.bincount(slot, weights=blocks[pairs], minlength=flat.size)

    S = sp.csc_matrix((schur(), pattern.indices, pattern.indptr), shape=pattern.shape).T.tocsc()
    reference = (Bt @ sp.csr_matrix(sp.block_diag(list(np.linalg.inv(Hb)))) @ Bt.T + R @ R.T).tocsc()
    assert abs(S - reference).max() <= 1e-10 * abs(reference).max()
    sldl = qdldl.Solver(S)
    res = {
        "scene": str(a.scene),
        "variables": n,
        "rows": A.shape[0],
        "kkt_size": kkt.shape[0],
        "kkt_nnz": kkt.nnz,
        "free_dofs": n_eq,
        "schur_nnz": S.nnz,
        "clarabel_iterations": iterations,
        "clarabel_iteration_s": clarabel_s,
        "kkt_refactor_s": kkt_refactor,
        "condensed_hessian_s": best(hessian_blocks, a.repeat),
        "condensed_inverse_s": best(lambda: np.linalg.inv(Hb), a.repeat),
        "condensed_schur_s": best(schur, a.repeat),
        "condensed_refactor_s": best(lambda: sldl.update(S), a.repeat),
    }
    res["condensed_total_s"] = sum(res[k] for k in ("condensed_hessian_s", "condensed_schur_s", "condensed_refactor_s"))
    res["ratio_clarabel_to_condensed"] = res["clarabel_iteration_s"] / res["condensed_total_s"]
    cholmod_refactor = cholmod_refactor_s(S, a.repeat)
    if cholmod_refactor is not None:
        res["condensed_refactor_cholmod_s"] = cholmod_refactor
        res["condensed_total_cholmod_s"] = res["condensed_total_s"] - res["condensed_refactor_s"] + cholmod_refactor
        res["ratio_clarabel_to_condensed_cholmod"] = res["clarabel_iteration_s"] / res["condensed_total_cholmod_s"]
    for k, v in res.items():
        print(f"{k:28s} {v:.4g}" if isinstance(v, float) else f"{k:28s} {v}")
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "kkt_cost.json").write_text(json.dumps(res, indent=1))
    print(f"wrote {a.out / 'kkt_cost.json'} (each part the best of {a.repeat})")


if __name__ == "__main__":
    main()
