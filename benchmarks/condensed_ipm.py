"""Would a condensed interior-point backend pay? A prototype, measured against Clarabel on the same programs.

    pip install -e ".[bench]"        # kvxopt (CHOLMOD)
    python benchmarks/condensed_ipm.py [--scene examples/case1.toml] [--rf 1.35] [--programs 6]

Takes the static programs of one non-associated stability check (the passes of the fixed point at
RF = rfc = rff, `conic_program.build`) and solves each with Clarabel (the shipped backend's
factorization, qdldl) and with a prototype written here: a primal-dual interior-point method
(Mehrotra's predictor-corrector, Nesterov-Todd scaling of the second-order cones and half-spaces)
whose KKT system is condensed onto the free dofs, S = B̂ᵀ H⁻¹ B̂ with H = Ĉ + GᵀW⁻²G block diagonal
per element (the T6/3 stress is discontinuous), S refactorized by CHOLMOD (supernodal) each
iteration and the steps refined on the full KKT residual. At two tolerances: 1e-8 (Clarabel's
default) and 1e-5 (about the passes' loose gap, Clarabel without iterative refinement). Prints
iterations, seconds and the objective of each; the prototype has no infeasibility detection (the
backend would need a homogeneous embedding for the unstable trials) and no limit analysis (P = 0,
rank-deficient H for φ = 0). docs/benchmarks.md, "Would a structure-exploiting interior-point
backend pay?".
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from kvxopt import cholmod, matrix, spmatrix  # the bench extra

ROOT = Path(__file__).resolve().parents[1]

NS = 3  # stress components per node
PER_EL = 9  # stress unknowns per element


class Structure:
    def __init__(self, P, q, A, b, n_eq, dims):
        self.q = np.asarray(q, float)
        n = P.shape[0]
        self.n = n
        P = (P + sp.triu(P, 1).T).tocsr()
        A = A.tocsr()
        self.n_eq = n_eq
        self.Aeq = A[:n_eq].tocsr()
        self.AeqT = self.Aeq.T.tocsr()
        self.beq = np.asarray(b[:n_eq], float)
        G = A[n_eq:].tocsr()
        self.G = G
        self.GT = G.T.tocsr()
        self.h = np.asarray(b[n_eq:], float)
        dims = np.asarray(dims)
        starts = np.concatenate([[0], np.cumsum(dims)[:-1]])
        self.q_rows = starts[dims == 3][:, None] + np.arange(3)[None, :]  # (nq, 3)
        self.r_rows = starts[dims == 1]  # (nr,)
        assert np.all((dims == 1) | (dims == 3))
        self.nq, self.nr = self.q_rows.shape[0], self.r_rows.size
        self.nu = self.nq + self.nr  # barrier degree
        m = n // PER_EL
        self.m = m
        # per-node blocks of G: each cone row touches the 3 columns of one stress node
        Gc = G.tocsr()
        # Q rows: node = column // 3 of any nonzero; build (nq, 3, 3)
        GQ = Gc[self.q_rows.ravel()].tocsr()
        self.q_node = np.zeros(self.nq, int)
        self.GQ = np.zeros((self.nq, 3, 3))
        coo = GQ.tocoo()
        cone = coo.row // 3
        self.q_node[cone] = coo.col // 3
        self.GQ[cone, coo.row % 3, coo.col % 3] = coo.data
        GR = Gc[self.r_rows].tocoo()
        self.r_node = np.zeros(self.nr, int)
        self.GR = np.zeros((self.nr, 3))
        self.r_node[GR.row] = GR.col // 3
        self.GR[GR.row, GR.col % 3] = GR.data
        # P blocks per element
        Pc = P.tocoo()
        assert np.array_equal(Pc.row // PER_EL, Pc.col // PER_EL)
        self.Pb = np.zeros((m, PER_EL, PER_EL))
        self.Pb[Pc.row // PER_EL, Pc.row % PER_EL, Pc.col % PER_EL] = Pc.data
        self.P = P
        self.q_unique = np.unique(self.q_node).size == self.q_node.size
        # element blocks of Aeq (the free dofs each element's 9 unknowns load) and their slots in S
        Bt = self.Aeq.tocsc()
        dofs = np.full((m, 12), -1)
        Be = np.zeros((m, 12, PER_EL))
        indptr, indices, data = Bt.indptr, Bt.indices, Bt.data
        for e in range(m):
            lo, hi = indptr[PER_EL * e], indptr[PER_EL * (e + 1)]
            rows = np.unique(indices[lo:hi])
            dofs[e, : rows.size] = rows
            for j in range(PER_EL):
                a, bb = indptr[PER_EL * e + j], indptr[PER_EL * e + j + 1]
                Be[e, np.searchsorted(rows, indices[a:bb]), j] = data[a:bb]
        used = dofs >= 0
        self.pairs = used[:, :, None] & used[:, None, :]
        I = np.broadcast_to(dofs[:, :, None], self.pairs.shape)[self.pairs]
        J = np.broadcast_to(dofs[:, None, :], self.pairs.shape)[self.pairs]
        lower = I >= J
        self.pattern = sp.csc_matrix((np.ones(lower.sum()), (I[lower], J[lower])), shape=(n_eq, n_eq))
        self.pattern.sum_duplicates()
        self.pattern.sort_indices()
        # slot of each (element pair entry) in the CSC data of the lower pattern
        flat = np.repeat(np.arange(n_eq), np.diff(self.pattern.indptr)).astype(np.int64) * n_eq + self.pattern.indices
        key = J[lower].astype(np.int64) * n_eq + I[lower]
        self.slot = np.searchsorted(flat, key)
        self.lower = lower
        self.Be = Be
        self.BeT = np.ascontiguousarray(Be.transpose(0, 2, 1))
        pc = self.pattern.tocoo()
        self.S = spmatrix(np.ones(self.pattern.nnz).tolist(), pc.row.tolist(), pc.col.tolist(), size=(n_eq, n_eq))
        # kvxopt's column-major order equals the CSC order of the sorted pattern
        cholmod.options["supernodal"] = 2
        self.F = cholmod.symbolic(self.S)


def nt_scaling(st, s, z):
    """W (nq,3,3), W^-1, lambda for the Q cones; w, lambda for R+ rows."""
    sq, zq = s[st.q_rows], z[st.q_rows]
    ns1 = np.linalg.norm(sq[:, 1:], axis=1)
    nz1 = np.linalg.norm(zq[:, 1:], axis=1)
    sn = np.sqrt((sq[:, 0] - ns1) * (sq[:, 0] + ns1))
    zn = np.sqrt((zq[:, 0] - nz1) * (zq[:, 0] + nz1))
    sb, zb = sq / sn[:, None], zq / zn[:, None]
    gamma = np.sqrt(0.5 * (1.0 + np.einsum("ij,ij->i", sb, zb)))
    Jz = zb * np.array([1.0, -1.0, -1.0])
    wb = (sb + Jz) / (2.0 * gamma[:, None])
    eta = np.sqrt(sn / zn)
    w0, w1 = wb[:, 0], wb[:, 1:]
    outer = w1[:, :, None] * w1[:, None, :] / (1.0 + w0)[:, None, None]
    W = np.zeros((st.nq, 3, 3))
    W[:, 0, 0] = w0
    W[:, 0, 1:] = w1
    W[:, 1:, 0] = w1
    W[:, 1:, 1:] = np.eye(2) + outer
    Winv = W.copy()
    Winv[:, 0, 1:] *= -1
    Winv[:, 1:, 0] *= -1
    W *= eta[:, None, None]
    Winv /= eta[:, None, None]
    lam_q = np.einsum("nij,nj->ni", W, zq)
    sr, zr = s[st.r_rows], z[st.r_rows]
    wr = np.sqrt(sr / zr)
    lam_r = np.sqrt(sr * zr)
    return W, Winv, lam_q, wr, lam_r


def jprod_q(u, v):
    return np.column_stack([np.einsum("ij,ij->i", u, v), u[:, :1] * v[:, 1:] + v[:, :1] * u[:, 1:]])


def jdiv_q(lam, r):
    det = lam[:, 0] ** 2 - np.sum(lam[:, 1:] ** 2, axis=1)
    x0 = (lam[:, 0] * r[:, 0] - np.einsum("ij,ij->i", lam[:, 1:], r[:, 1:])) / det
    x1 = (r[:, 1:] - x0[:, None] * lam[:, 1:]) / lam[:, :1]
    return np.column_stack([x0, x1])


def max_step_q(u, d):
    a = d[:, 0] ** 2 - np.sum(d[:, 1:] ** 2, axis=1)
    b = 2 * (u[:, 0] * d[:, 0] - np.einsum("ij,ij->i", u[:, 1:], d[:, 1:]))
    c = u[:, 0] ** 2 - np.sum(u[:, 1:] ** 2, axis=1)
    disc = b * b - 4 * a * c
    alpha = np.full(u.shape[0], np.inf)
    sq = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = (-b - sq) / (2 * a)
        r2 = (-b + sq) / (2 * a)
    for r in (r1, r2):
        ok = (disc >= 0) & np.isfinite(r) & (r > 0)
        alpha = np.where(ok, np.minimum(alpha, r), alpha)
    lin = np.abs(a) < 1e-14 * (np.abs(b) + np.abs(c))
    with np.errstate(divide="ignore", invalid="ignore"):
        alin = np.where(b < 0, -c / b, np.inf)
    alpha = np.where(lin, alin, alpha)
    # the negative half of the cone: also keep u0 + alpha d0 > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        a0 = np.where(d[:, 0] < 0, -u[:, 0] / d[:, 0], np.inf)
    return float(np.min(np.minimum(alpha, a0))) if alpha.size else np.inf


def max_step_r(u, d):
    neg = d < 0
    return float(np.min(-u[neg] / d[neg])) if np.any(neg) else np.inf


class Factor:
    def __init__(self, st, W, Winv, wr, reg=1e-9):
        self.st = st
        # W^-2 for Q cones: (W^-1)(W^-1); for R+: 1/w^2
        Wi2 = Winv @ Winv
        GtWG = st.GQ.transpose(0, 2, 1) @ Wi2 @ st.GQ  # (nq,3,3) per node
        H = st.Pb.copy()
        Hn = np.zeros((st.n // NS, 3, 3))
        if st.q_unique:
            Hn[st.q_node] = GtWG
        else:
            np.add.at(Hn, st.q_node, GtWG)
        wr2 = 1.0 / wr**2
        np.add.at(Hn, st.r_node, wr2[:, None, None] * st.GR[:, :, None] * st.GR[:, None, :])
        Hn = Hn.reshape(st.m, 3, 3, 3)
        for k in range(3):
            H[:, 3 * k : 3 * k + 3, 3 * k : 3 * k + 3] += Hn[:, k]
        H += reg * np.eye(PER_EL)
        self.Hinv = np.linalg.inv(H)
        self.Wi2, self.wr2 = Wi2, wr2
        self.W2 = W @ W
        self.wrsq = wr**2
        blocks = st.Be @ (self.Hinv @ st.BeT)
        vals = np.bincount(st.slot, weights=blocks[st.pairs][st.lower], minlength=st.pattern.nnz)
        st.S.V = matrix(vals)
        cholmod.numeric(st.S, st.F)

    def apply_W2inv(self, r):
        return apply_W(self.st, self.Wi2, self.wr2, r)

    def hinv(self, v):
        return np.einsum("eij,ej->ei", self.Hinv, v.reshape(-1, PER_EL)).ravel()

    def apply_W2(self, r):
        return apply_W(self.st, self.W2, self.wrsq, r)

    def solve(self, r1, r2, r3, refine=3, rtol=1e-12):
        """The condensed solve, refined on the full KKT residual until it is below rtol of the right side."""
        st = self.st
        dx, dy, dz = self._solve(r1, r2, r3)
        scale = max(np.abs(r1).max(), np.abs(r2).max(), np.abs(r3).max(), 1e-300)
        for _ in range(refine):
            e1 = r1 - (st.P @ dx + st.AeqT @ dy + st.GT @ dz)
            e2 = r2 - st.Aeq @ dx
            e3 = r3 - (st.G @ dx - self.apply_W2(dz))
            if max(np.abs(e1).max(), np.abs(e2).max(), np.abs(e3).max()) <= rtol * scale:
                break
            cx, cy, cz = self._solve(e1, e2, e3)
            dx, dy, dz = dx + cx, dy + cy, dz + cz
        return dx, dy, dz

    def _solve(self, r1, r2, r3):
        st = self.st
        t = r1 + st.GT @ self.apply_W2inv(r3)
        ht = self.hinv(t)
        rhs = matrix(st.Aeq @ ht - r2)
        cholmod.solve(st.F, rhs)
        dy = np.array(rhs).ravel()
        dx = self.hinv(t - st.AeqT @ dy)
        dz = self.apply_W2inv(st.G @ dx - r3)
        return dx, dy, dz


def apply_W(st, W, wr, v):
    """A block-diagonal scaling of the cone rows: W (nq, 3, 3) on the second-order cones, wr on the half-spaces."""
    out = np.zeros_like(v)
    out[st.q_rows] = np.einsum("nij,nj->ni", W, v[st.q_rows])
    out[st.r_rows] = wr * v[st.r_rows]
    return out


def e_vec(st):
    e = np.zeros(st.G.shape[0])
    e[st.q_rows[:, 0]] = 1.0
    e[st.r_rows] = 1.0
    return e


def violation(st, u):
    vq = np.sqrt(np.sum(u[st.q_rows][:, 1:] ** 2, axis=1)) - u[st.q_rows][:, 0]
    vr = -u[st.r_rows]
    return max(vq.max(initial=-np.inf), vr.max(initial=-np.inf))


def lam_prod(st, u, v):
    """The Jordan product u ∘ v, cone by cone."""
    out = np.zeros_like(u)
    out[st.q_rows] = jprod_q(u[st.q_rows], v[st.q_rows])
    out[st.r_rows] = u[st.r_rows] * v[st.r_rows]
    return out


def direction(st, f, scaling, residuals, rc):
    """The Newton direction (dx, dy, dz, ds) with λ ∘ (W dz + W⁻ᵀ ds) = rc."""
    W, _, lam_q, wr, lam_r = scaling
    rd, rp1, rp2 = residuals
    ld = np.zeros_like(rc)  # λ \ rc
    ld[st.q_rows] = jdiv_q(lam_q, rc[st.q_rows])
    ld[st.r_rows] = rc[st.r_rows] / lam_r
    dx, dy, dz = f.solve(-rd, -rp1, -rp2 - apply_W(st, W, wr, ld))
    ds = apply_W(st, W, wr, ld - apply_W(st, W, wr, dz))
    return dx, dy, dz, ds


def solve(st, tol=1e-8, max_iter=100, verbose=False):
    """(x, y, z, s, iterations, seconds): iterations negative where the steps lost accuracy before tol
    and the best iterate is returned."""
    t0 = time.perf_counter()
    e = e_vec(st)
    eye = np.broadcast_to(np.eye(3), (st.nq, 3, 3)).copy()
    x, y, z = Factor(st, eye, eye.copy(), np.ones(st.nr)).solve(-st.q, st.beq, st.h)  # W = I
    s = -z.copy()
    for u in (s, z):
        shift = violation(st, u)
        if shift >= -1e-8:
            u += (1 + max(shift, 0.0)) * e
    best = None
    for it in range(max_iter):
        rd = st.P @ x + st.q + st.AeqT @ y + st.GT @ z
        rp1 = st.Aeq @ x - st.beq
        rp2 = st.G @ x + s - st.h
        gap = float(s @ z)
        pobj = 0.5 * x @ (st.P @ x) + st.q @ x
        scale_p = max(1.0, np.linalg.norm(st.h, np.inf), np.linalg.norm(st.beq, np.inf))
        res_p = max(np.linalg.norm(rp1, np.inf), np.linalg.norm(rp2, np.inf)) / scale_p
        res_d = np.linalg.norm(rd, np.inf) / max(1.0, np.linalg.norm(st.q, np.inf))
        rel_gap = gap / max(1.0, abs(pobj))
        if verbose:
            print(f"{it:3d} pobj {pobj:.8e} gap {gap:.2e} rp {res_p:.2e} rd {res_d:.2e}")
        if res_p <= tol and res_d <= tol and min(gap, rel_gap) <= tol:
            return x, y, z, s, it, time.perf_counter() - t0
        if best is not None and (not np.isfinite(res_p) or res_p > 100 * best[0]):
            return best[1], best[2], best[3], best[4], -it, time.perf_counter() - t0
        if best is None or res_p + res_d + rel_gap < best[0] + best[5]:
            best = (res_p, x, y, z, s, res_d + rel_gap)
        scaling = nt_scaling(st, s, z)
        W, Winv, lam_q, wr, lam_r = scaling
        lam = np.zeros_like(s)
        lam[st.q_rows] = lam_q
        lam[st.r_rows] = lam_r
        f = Factor(st, W, Winv, wr)
        residuals = (rd, rp1, rp2)
        dxa, _, dza, dsa = direction(st, f, scaling, residuals, -lam_prod(st, lam, lam))
        alpha = min(1.0, step(st, s, dsa), step(st, z, dza))
        mu = gap / st.nu
        sigma = (float((s + alpha * dsa) @ (z + alpha * dza)) / st.nu / mu) ** 3
        corrector = lam_prod(st, apply_W(st, Winv, 1.0 / wr, dsa), apply_W(st, W, wr, dza))  # W⁻ᵀds ∘ W dz
        rc = -lam_prod(st, lam, lam) - corrector + sigma * mu * e
        dx, dy, dz, ds = direction(st, f, scaling, residuals, rc)
        alpha = min(1.0, 0.99 * min(step(st, s, ds), step(st, z, dz)))
        x, y, z, s = x + alpha * dx, y + alpha * dy, z + alpha * dz, s + alpha * ds
    return x, y, z, s, max_iter, time.perf_counter() - t0


def step(st, u, d):
    return min(max_step_q(u[st.q_rows], d[st.q_rows]), max_step_r(u[st.r_rows], d[st.r_rows]))


def captured_programs(scene: Path, rf: float, count: int) -> list:
    """The first `count` static programs of the stability check at RF = rf."""
    import pfemkit
    from pfemkit.app.build import build_model
    from pfemkit_plugins.conic import clarabel_backend

    captured: list = []
    build = clarabel_backend.ClarabelBackend._program

    def keep(self, problem, cones, kind):
        prog = build(self, problem, cones, kind)
        if kind == "static" and len(captured) < count:
            captured.append(prog)
        return prog

    clarabel_backend.ClarabelBackend._program = keep
    try:
        model = build_model(pfemkit.load_scene(scene))
        verdict = model.backend.stability(model.increment(rf, rf))
    finally:
        clarabel_backend.ClarabelBackend._program = build
    print(f"{scene.name} at RF {rf:g}: {model.mesh.n_triangles} triangles, {verdict.detail}")
    return captured


def clarabel_solve(prog, tol: float):
    import clarabel

    from pfemkit_plugins.conic import conic_program

    cones = [clarabel.ZeroConeT(prog.n_eq)]
    for k, count in conic_program.cone_runs(prog.cone_dims):
        cones += [clarabel.NonnegativeConeT(count)] if k == 1 else [clarabel.SecondOrderConeT(k)] * count
    st = clarabel.DefaultSettings()
    st.verbose = False
    st.direct_solve_method = "qdldl"
    st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = tol
    st.iterative_refinement_enable = tol <= 1e-8
    t0 = time.perf_counter()
    sol = clarabel.DefaultSolver(prog.P, prog.q, prog.A, prog.b, cones, st).solve()
    return sol, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", type=Path, default=ROOT / "examples" / "case1.toml")
    ap.add_argument("--rf", type=float, default=1.35)
    ap.add_argument("--programs", type=int, default=6)
    a = ap.parse_args()
    progs = captured_programs(a.scene, a.rf, a.programs)
    print(
        "| tol | program | prototype: iterations, s, ms/iteration | Clarabel: iterations, s, ms/iteration | objective difference |"
    )
    print("|---|---|---|---|---|")
    for tol in (1e-8, 1e-5):
        for k, p in enumerate(progs):
            st = Structure(p.P, p.q, p.A, p.b, p.n_eq, p.cone_dims)
            x, _, _, _, it, wall = solve(st, tol=tol)
            obj = 0.5 * x @ (st.P @ x) + st.q @ x
            sol, tc = clarabel_solve(p, tol)
            note = "" if it > 0 else " (stopped at its best iterate: the steps lost accuracy)"
            print(
                f"| {tol:g} | {k} | {abs(it)}, {wall:.3f}, {1e3 * wall / max(abs(it), 1):.0f}{note} | "
                f"{sol.iterations}, {tc:.3f}, {1e3 * tc / sol.iterations:.0f} | "
                f"{(obj - sol.obj_val) / abs(sol.obj_val):+.1e} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
