"""The incremental Hellinger–Reissner problem as a conic program, in scaled units.

Shared by the conic backends. Variables are x = [σ̂ (n_s·ns), r̂ (n_w) if dynamic,
λ if limit analysis], with σ = S σ̂ (S the problem's stress scale). Rows: equilibrium
(zero cone), then one second-order cone per stress node and cone block, in the order
Clarabel wants (rows follow the cone list). With h̄ a typical element size and c̄ the
mean diagonal of C:

    static   min ½ (σ̂−σ̂₀)ᵀ Ĉ (σ̂−σ̂₀)            s.t. B̂ᵀσ̂ = f̂
    dynamic  min ½ r̂ᵀr̂ + ½ (σ̂−σ̂₀)ᵀ Ĉ (σ̂−σ̂₀)     s.t. R̂ᵀr̂ + B̂ᵀσ̂ = p̂
    limit    max λ                               s.t. B̂ᵀσ̂ = λ f̂

with Ĉ = C/c̄, B̂ = B/h̄, f̂ = f/(S h̄), and the displacement Δu = −U ẑ from the multipliers ẑ
of equilibrium, U = S c̄ / h̄ (an elastic displacement scale), in every kind.

Inertia: the backward-Euler problem is min ½ΔuᵀM̃Δu + ½(σ−σ₀)ᵀC(σ−σ₀) s.t. M̃Δu + Bᵀσ = p,
M̃ = M/Δt². With M = RᵀR element by element (`assembly.mass_root`), R̂ = R·√(U/(S h̄))/Δt:
stationarity in r̂ gives r̂ = −R̂ẑ, so R̂ᵀr̂ = M̃Δu/(S h̄) and the KKT point is the same. Written
with Δu as a variable instead, the KKT matrix holds M twice and its factorization fills in as
M M⁻¹ M, many times the static problem's cost per iteration (docs/formulation.md §3); with r̂
the inertia adds only the element cliques that equilibrium already has.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from pfemkit.plugin.contracts import Cone, Increment, Stability


@dataclass
class ConicProgram:
    P: sp.csc_matrix
    q: np.ndarray
    A: sp.csc_matrix
    b: np.ndarray
    n_eq: int
    cone_dims: list[int]  # one entry per stress node and cone block, in row order
    n_sigma: int
    n_w: int  # inertia variables r̂ (dynamic)
    has_lambda: bool
    S: float  # stress scale, Pa
    U: float  # displacement scale, m
    h_bar: float
    c_bar: float
    free: np.ndarray  # indices of the free dofs

    def sigma(self, x: np.ndarray, ns: int) -> np.ndarray:
        return (self.S * x[: self.n_sigma]).reshape(-1, ns)

    def displacement_from_dual(self, z: np.ndarray, n_dofs: int) -> np.ndarray:
        """Δu from the equilibrium multipliers (any kind; the mechanism of a limit analysis), m."""
        du = np.zeros(n_dofs)
        du[self.free] = -z[: self.n_eq] * self.U
        return du


def cone_runs(dims: list[int]) -> list[tuple[int, int]]:
    """(k, count) of each run of equal-size cones in row order (k = 1: half-spaces s ≥ 0)."""
    dims = np.asarray(dims)
    if dims.size == 0:
        return []
    starts = np.flatnonzero(np.r_[True, dims[1:] != dims[:-1]])
    ends = np.r_[starts[1:], dims.size]
    return [(int(dims[i]), int(j - i)) for i, j in zip(starts, ends)]


def cone_rows(cones: list[Cone], n_nodes: int, ns: int, S: float, row0: int, n_cols: int, lam_col: int | None = None):
    """A and b rows of s = ĥ − Ĝσ̂ ∈ Q for every node of every cone block, node-major per block. With
    `lam_col` (the column of a limit analysis' λ), a cone's `h_load` scales with λ: s = ĥ − ĥ_load + λ ĥ_load − Ĝσ̂."""
    rows, cols, vals, b, dims = [], [], [], [], []
    r = row0
    for cone in cones:
        k = cone.dim
        G = cone.G_per_node(n_nodes)  # (n, k, ns)
        node_rows = r + np.arange(n_nodes)[:, None, None] * k + np.arange(k)[None, :, None]
        node_cols = np.arange(n_nodes)[:, None, None] * ns + np.arange(ns)[None, None, :]
        R, Cc = np.broadcast_arrays(node_rows, node_cols)
        rows.append(R.ravel())
        cols.append(Cc.ravel())
        vals.append(np.ascontiguousarray(G).ravel())
        h = np.broadcast_to(cone.h, (n_nodes, k))
        if lam_col is not None and cone.h_load is not None:
            load = np.broadcast_to(cone.h_load, (n_nodes, k))
            h = h - load
            rows.append((r + np.arange(n_nodes * k)).ravel())
            cols.append(np.full(n_nodes * k, lam_col))
            vals.append(-(load / S).ravel())
        b.append((h / S).ravel())
        dims.extend([k] * n_nodes)
        r += n_nodes * k
    A = sp.csc_matrix(
        (np.concatenate(vals), (np.concatenate(rows) - row0, np.concatenate(cols))), shape=(r - row0, n_cols)
    )
    return A, np.concatenate(b), dims


def build(problem: Increment, cones: list[Cone], kind: str) -> ConicProgram:
    """kind: "static", "dynamic" or "limit"."""
    ops = problem.ops
    ns = ops.n_components
    n_nodes = ops.n_stress_nodes
    n_sigma = n_nodes * ns
    free = np.flatnonzero(problem.free)
    S = float(problem.stress_scale)
    h_bar = float(np.sqrt(np.mean(ops.areas)))
    c_bar = float(ops.C.diagonal().mean())
    U = S * c_bar / h_bar
    Bt = (ops.B.T.tocsr()[free] / h_bar).tocsc()  # (n_free, n_sigma)
    n_free = free.size
    n_w = 0
    if kind == "dynamic":
        R = ops.mass_root.tocsc()[:, free].tocsr()
        R = R[np.diff(R.indptr) > 0]  # rows of elements whose dofs are all fixed carry nothing
        R_hat = (R * (np.sqrt(U / (S * h_bar)) / problem.dt)).T.tocsc()  # (n_free, n_w)
        n_w = R_hat.shape[1]
    has_lambda = kind == "limit"
    n_cols = n_sigma + n_w + int(has_lambda)

    C_hat = (ops.C / c_bar).tocsc()
    sigma0_hat = problem.sigma0.ravel() / S
    if kind == "limit":
        P = sp.csc_matrix((n_cols, n_cols))
        q = np.zeros(n_cols)
        q[-1] = -1.0
        f_hat = problem.load[free] / (S * h_bar)
        A_eq = sp.hstack([Bt, sp.csc_matrix(-f_hat[:, None])], format="csc")
        b_eq = np.zeros(n_free)
    else:
        q_sigma = -(C_hat @ sigma0_hat)
        if kind == "dynamic":
            p = problem.load[free] + (ops.M @ problem.v0)[free] / problem.dt
            P = sp.block_diag([C_hat, sp.identity(n_w, format="csc")], format="csc")
            q = np.concatenate([q_sigma, np.zeros(n_w)])
            A_eq = sp.hstack([Bt, R_hat], format="csc")
            b_eq = p / (S * h_bar)
        else:
            P = C_hat
            q = q_sigma
            A_eq = Bt
            b_eq = problem.load[free] / (S * h_bar)
    A_cone, b_cone, dims = cone_rows(cones, n_nodes, ns, S, 0, n_cols, n_cols - 1 if has_lambda else None)
    A = sp.vstack([A_eq, A_cone], format="csc")
    b = np.concatenate([b_eq, b_cone])
    return ConicProgram(
        P=sp.triu(P, format="csc"),
        q=q,
        A=A,
        b=b,
        n_eq=n_free,
        cone_dims=dims,
        n_sigma=n_sigma,
        n_w=n_w,
        has_lambda=has_lambda,
        S=S,
        U=U,
        h_bar=h_bar,
        c_bar=c_bar,
        free=free,
    )


def limit_stability(lam: float | None, info: dict, sigma=None, mechanism=None, label: str = "") -> Stability:
    """The answer of a limit analysis: `lam` = λ, `np.inf` when unbounded, None when no stress field is admissible."""
    if lam is None:
        return Stability(False, margin=-1.0, detail="no admissible stress field at any load", info=info)
    if np.isinf(lam):
        return Stability(True, margin=np.inf, detail="load multiplier unbounded", info=info)
    info["load_multiplier"] = lam
    return Stability(
        lam >= 1.0,
        margin=lam - 1.0,
        detail=f"load multiplier {lam:.5f}{label}",
        sigma=sigma,
        mechanism=mechanism,
        info=info,
    )
