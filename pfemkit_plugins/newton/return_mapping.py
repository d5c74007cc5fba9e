"""Return mapping onto second-order cones, node by node or coupled over an element.

The yield set at a stress node is K = {σ : s = h − G_y σ ∈ Q} (Q the second-order cone
‖s[1:]‖ ≤ s[0]), the flow direction is G_fᵀ z with z ∈ Q (G_f = G_y for associated flow;
the cone of the plastic potential otherwise). For a group of p stress nodes sharing one
metric (p = 1: a single node; p = 3: the stress nodes of a T6/3 element) the return is

    σ_j = σ_trial,j − D Σ_k L_jk G_f,kᵀ z_k,     s_j ∈ Q, z_j ∈ Q, s_jᵀ z_j = 0,

with L = 1 (p = 1: the classic closest point in the D⁻¹ metric for associated flow) or
L = LINEAR_MASS⁻¹ (p = 3: the stationarity of the Hellinger–Reissner functional, whose
compliance term A·LINEAR_MASS ⊗ D⁻¹ couples the three stress nodes of an element; this
is the local condition of the conic backends' discrete problem). σ is eliminated, so the
unknowns are z; complementarity is written with the natural residual
Φ(z) = z − P_Q(z − s(z)) = 0, piecewise linear in z, solved by semismooth Newton
(elastic, smooth-surface and apex states all fall out of P_Q, no case enumeration) with
a Levenberg–Marquardt term (the apex of a ψ = 0 cone leaves z[0] undetermined) and
backtracking on ‖Φ‖. Units are scaled (stress by `S`, D by its largest entry).
"""

from __future__ import annotations

import numpy as np

from pfemkit.errors import NumericalFailure
from pfemkit.plugin.derived_cones import return_cones


def soc_projection(w: np.ndarray):
    """Projection onto Q of w (..., k) and its (generalized) Jacobian (..., k, k)."""
    t = w[..., 0]
    x = w[..., 1:]
    r = np.linalg.norm(x, axis=-1)
    k = w.shape[-1]
    inside = r <= t
    polar = r <= -t
    mid = ~(inside | polar)
    P = np.where(inside[..., None], w, 0.0)
    dP = np.where(inside[..., None, None], np.eye(k), 0.0)
    if np.any(mid):
        tm, xm, rm = t[mid], x[mid], r[mid]
        xh = xm / rm[:, None]
        a = 0.5 * (1.0 + tm / rm)
        Pm = np.empty((tm.size, k))
        Pm[:, 0] = a * rm
        Pm[:, 1:] = a[:, None] * xm
        J = np.empty((tm.size, k, k))
        J[:, 0, 0] = 0.5
        J[:, 0, 1:] = 0.5 * xh
        J[:, 1:, 0] = 0.5 * xh
        J[:, 1:, 1:] = a[:, None, None] * np.eye(k - 1) - 0.5 * (tm / rm)[:, None, None] * np.einsum(
            "ni,nj->nij", xh, xh
        )
        P[mid] = Pm
        dP[mid] = J
    return P, dP


def _projection(w: np.ndarray, k: int):
    """Projection onto Q^k (× R₊ for an extra last entry, the apex flow) and its Jacobian."""
    if w.shape[-1] == k:
        return soc_projection(w)
    P, dP = soc_projection(w[..., :k])
    Pa = np.concatenate([P, np.maximum(w[..., k:], 0.0)], axis=-1)
    dPa = np.zeros(w.shape + (w.shape[-1],))
    dPa[..., :k, :k] = dP
    dPa[..., k, k] = w[..., k] > 0
    return Pa, dPa


def _block_diag_batch(G: np.ndarray) -> np.ndarray:
    """(g, p, a, b) -> (g, p·a, p·b) block diagonal."""
    g, p, a, b = G.shape
    out = np.zeros((g, p, a, p, b))
    idx = np.arange(p)
    out[:, idx, :, idx, :] = G.transpose(1, 0, 2, 3)
    return out.reshape(g, p * a, p * b)


def return_map(
    sigma_trial,
    D,
    L,
    Gy,
    h,
    Gf,
    S=1.0,
    z0=None,
    tol=1e-12,
    max_iter=60,
    tangent=True,
    apex_flow=False,
    prepared=None,
    sensitivity=False,
    half_space=None,
):
    """Coupled return of groups of p stress nodes.

    Groups whose trial stresses are all admissible and whose warm start is zero are elastic
    (Φ(0) = −P_Q(−s_tr) = 0 exactly): σ = σ_trial, tangent I, z = 0, without the local solve.

    `apex_flow` (non-associated flow): the cone of the plastic potential has no direction
    that reduces the mean stress when ψ = 0, so a trial stress beyond the apex could not be
    returned at all. An extra multiplier y ≥ 0, complementary to s[0] ≥ 0, adds the flow
    y·G_y[0]ᵀ; s[0] = 0 only at the apex, so elsewhere the flow is the plastic potential's.

    `half_space = (G_a (g, p, 1, ns), h_a (g, p, 1))`: a second, linear, yield condition
    h_a − G_a σ ≥ 0 with its own (associated) flow G_aᵀ y, y ≥ 0: the apex plane of the true cone
    that a non-associated substitute cone carries (`MaterialLaw.cones(..., sigma_frozen)`).

    sigma_trial (g, p, ns) Pa; D (ns, ns) stiffness; L (p, p); Gy, Gf (g, p, k, ns); h (g, p, k) Pa;
    S a stress scale (Pa); z0 (g, p, k) warm start in scaled units. `prepared`: `prepare(D, L, Gy, h,
    Gf, S, apex_flow)` of these same arguments, for repeated returns with one set of cones.
    Returns sigma (g, p, ns), dsigma/dsigma_trial (g, p·ns, p·ns) or None, z (g, p, k) (scaled:
    the plastic strain is D̄⁻¹·S·Σ_k L_jk G_fᵀ z_k with D̄ = max|D|), iterations, and with
    `sensitivity` (and `tangent`) dz/dσ̂_trial (g, p·k, p·ns), σ̂ = σ/S: a first-order warm start
    for the next return, z + dz·Δσ̂_trial.
    """
    g, p, ns = sigma_trial.shape
    if apex_flow and half_space is not None:
        raise ValueError("return_map: apex_flow and half_space are exclusive (both add the last multiplier)")
    k = h.shape[-1] + int(apex_flow or half_space is not None)
    s_tr = h - np.einsum("gpkn,gpn->gpk", Gy, sigma_trial)
    outside = np.linalg.norm(s_tr[..., 1:], axis=-1) > s_tr[..., 0]
    if half_space is not None:
        Ga, ha = half_space
        outside |= (ha - np.einsum("gpkn,gpn->gpk", Ga, sigma_trial))[..., 0] < 0
    active = np.any(outside, axis=1)
    if z0 is not None:
        active |= np.any(z0.reshape(g, -1) != 0, axis=1)
    if np.all(active):
        prep = prepared if prepared is not None else prepare(D, L, Gy, h, Gf, S, apex_flow, half_space)
        out = _return_groups(sigma_trial / S, prep, S, z0, tol, max_iter, tangent)
        return out if sensitivity else out[:4]
    sigma = sigma_trial.copy()
    z = np.zeros((g, p, k))
    T = np.broadcast_to(np.eye(p * ns), (g, p * ns, p * ns)).copy() if tangent else None
    it = 0
    a = np.flatnonzero(active)
    if a.size:
        sub_half = None if half_space is None else (half_space[0][a], half_space[1][a])
        prep = prepared.subset(a) if prepared is not None else prepare(D, L, Gy[a], h[a], Gf[a], S, apex_flow, sub_half)
        sub = _return_groups(
            sigma_trial[a] / S, prep, S, None if z0 is None else z0.reshape(g, p, k)[a], tol, max_iter, tangent
        )
        sigma[a], z[a], it = sub[0], sub[2], sub[3]
        if tangent:
            T[a] = sub[1]
    if not sensitivity:
        return sigma, T, z, it
    dz = np.zeros((g, p * k, p * ns)) if tangent else None
    if tangent and a.size:
        dz[a] = sub[4]
    return sigma, T, z, it, dz


class Prepared:
    """What a return needs of its cones and metric, independent of the trial stress: the scaled
    cones (with the apex-flow row), A (σ̂ = σ̂_tr − A z) and H (s = s_tr + H z) per group."""

    def __init__(self, Gy, hh, A, H, k_cone):
        self.Gy, self.hh, self.A, self.H, self.k_cone = Gy, hh, A, H, k_cone

    def subset(self, idx) -> Prepared:
        return Prepared(self.Gy[idx], self.hh[idx], self.A[idx], self.H[idx], self.k_cone)


def prepare(D, L, Gy, h, Gf, S=1.0, apex_flow=False, half_space=None) -> Prepared:
    g, p, k_cone, ns = Gy.shape
    if apex_flow:
        half_space = (Gy[:, :, :1], h[:, :, :1])
    if half_space is not None:
        Ga, ha = half_space
        Gy = np.concatenate([Gy, Ga], axis=2)
        Gf = np.concatenate([Gf, Ga], axis=2)
        h = np.concatenate([h, ha], axis=2)
    k = h.shape[-1]
    Dh = D / float(np.max(np.abs(D)))
    # A maps z (g, p·k) to the stress correction: σ̂ = σ̂_tr − A z; A_(j,k) = L_jk D̂ G_f,kᵀ
    DGf = np.einsum("ab,gpkb->gpak", Dh, Gf)  # (g, p, ns, k): D̂ G_fᵀ per node
    # A[g, j, a, kk, c] = L[j, kk] · DGf[g, kk, a, c]
    A = (L[None, :, None, :, None] * DGf.transpose(0, 2, 1, 3)[:, None]).reshape(g, p * ns, p * k)
    # H = blockdiag(G_y) A, node block by node block
    H = np.einsum("gpkn,gpnm->gpkm", Gy, A.reshape(g, p, ns, p * k)).reshape(g, p * k, p * k)
    return Prepared(Gy, h / S, A, H, k_cone)


def _return_groups(st, prep: Prepared, S, z0, tol, max_iter, tangent):
    g, p, ns = st.shape
    k_cone = prep.k_cone
    Gy, hh, A, H = prep.Gy, prep.hh, prep.A, prep.H
    k = hh.shape[-1]
    s_tr = (hh - np.einsum("gpkn,gpn->gpk", Gy, st)).reshape(g, p * k)
    z = np.zeros((g, p * k)) if z0 is None else z0.reshape(g, p * k).copy()
    eye = np.eye(p * k)
    eye_minus_H = (eye - H).reshape(g, p, k, p * k)

    def residual(z):
        w = (z - s_tr - np.einsum("gij,gj->gi", H, z)).reshape(g, p, k)
        P, dP = _projection(w, k_cone)
        return z - P.reshape(g, p * k), dP

    scale = np.maximum(1.0, np.linalg.norm(s_tr, axis=1))
    Phi, dP = residual(z)
    norm = np.linalg.norm(Phi, axis=1)
    # a warm start can sit in the wrong piece of Φ and cycle: those groups restart from z = 0
    attempts = [min(max_iter, 15), max_iter] if z0 is not None else [max_iter]
    it_total = 0
    for attempt, n_iter in enumerate(attempts):
        if attempt:
            bad = norm > tol * scale
            if not np.any(bad):
                break
            z[bad] = 0.0
            Phi, dP = residual(z)
            norm = np.linalg.norm(Phi, axis=1)
        it = 0
        for it in range(1, n_iter + 1):
            active = norm > tol * scale
            if not np.any(active):
                it -= 1
                break
            a = np.flatnonzero(active)
            J = eye - (dP[a] @ eye_minus_H[a]).reshape(a.size, p * k, p * k)  # dP block diagonal
            mu = np.minimum(norm[a] ** 2, 1e-6)[:, None, None]
            JT = J.transpose(0, 2, 1)
            rhs = np.einsum("gji,gj->gi", J, Phi[a])[..., None]
            try:
                step = -np.linalg.solve(JT @ J + (mu + 1e-30) * eye, rhs)[..., 0]
            except np.linalg.LinAlgError:  # an exactly singular J with Φ ~ 0: a floor on μ
                step = -np.linalg.solve(JT @ J + (mu + 1e-12) * eye, rhs)[..., 0]
            # backtracking on ‖Φ‖: the full step for all, then the halvings 1/2 … 2^-14 of the groups
            # that refused it in one batched evaluation, each group taking its first acceptable one
            # (the same choice as halving one at a time, in 2 projection calls per iteration)
            z_new = z[a].copy()
            alphas = 0.5 ** np.arange(15)  # 2^-14 < 1e-4 is always accepted
            todo = np.arange(a.size)
            for batch in (alphas[:1], alphas[1:]):
                if todo.size == 0:
                    break
                idx = a[todo]
                nb = batch.size
                z_try = (z[idx][None] + batch[:, None, None] * step[todo][None]).reshape(nb * idx.size, p * k)
                rep = np.tile(idx, nb)
                w = (z_try - s_tr[rep] - np.einsum("gij,gj->gi", H[rep], z_try)).reshape(-1, p, k)
                P, dP_try = _projection(w, k_cone)
                Phi_try = z_try - P.reshape(-1, p * k)
                n_try = np.linalg.norm(Phi_try, axis=1).reshape(nb, idx.size)
                # near the solution (and at round-off) the full semismooth-Newton step is taken
                ok = (
                    (n_try <= (1 - 1e-4 * batch[:, None]) * norm[idx][None])
                    | (norm[idx] <= 1e-6 * scale[idx])[None]
                    | (batch < 1e-4)[:, None]
                )
                found = ok.any(axis=0)
                first = np.argmax(ok, axis=0)[found]
                cols = np.flatnonzero(found)
                pick = first * idx.size + cols  # row of (alpha, group) in the flattened trials
                acc = idx[cols]
                z_new[todo[cols]] = z_try[pick]
                Phi[acc], dP[acc], norm[acc] = Phi_try[pick], dP_try.reshape(-1, p, k, k)[pick], n_try[first, cols]
                todo = todo[~found]
            z[a] = z_new
        it_total += it
    it = it_total
    if np.any(norm > tol * scale * 1e3):
        worst = float(np.max(norm / scale))
        raise NumericalFailure(
            f"return mapping did not converge in {max_iter} semismooth-Newton iterations "
            f"(worst scaled residual {worst:.2e}); tried: Levenberg–Marquardt term, backtracking, cold restart"
        )
    sigma = S * (st.reshape(g, p * ns) - np.einsum("gij,gj->gi", A, z)).reshape(g, p, ns)
    T = dz = None
    if tangent:
        # dΦ = J dz − dP G_y dσ̂_tr = 0  ->  dσ̂ = (I − A J⁺ dP G_y) dσ̂_tr (J⁺: the ψ = 0 apex
        # leaves z[0] free, a null direction of J that A maps to zero)
        J = eye - (dP @ eye_minus_H).reshape(g, p * k, p * k)
        plastic = np.flatnonzero(np.any(np.abs(dP).reshape(g, -1) > 0, axis=1))
        T = np.broadcast_to(np.eye(p * ns), (g, p * ns, p * ns)).copy()
        dz = np.zeros((g, p * k, p * ns))
        if plastic.size:
            # J⁺Y as the Tikhonov limit (JᵀJ + εI)⁻¹JᵀY, ε = 1e-14·‖J‖²: a batched Tikhonov solve
            # instead of pinv's SVD, a large share of the local work
            Jq = J[plastic]
            JT = Jq.transpose(0, 2, 1)
            N = JT @ Jq
            eps = 1e-14 * np.einsum("gii->g", N)[:, None, None]
            X = np.linalg.solve(N + eps * eye, JT @ _block_diag_batch(dP[plastic] @ Gy[plastic]))
            T[plastic] -= A[plastic] @ X
            dz[plastic] = X
    return sigma, T, z.reshape(g, p, k), it, dz


def node_return(law, sigma_trial, compliance, rfc, rff):
    """Node-by-node return (p = 1, L = 1) onto a law's cone (`derived_cones.return_cones`).

    Returns (σ (n, ns), dσ/dσ_trial (n, ns, ns), plastic multiplier (n,)): the multiplier
    is z[0] of the flow cone in strain units (the length of the plastic strain is
    proportional to it; 0 where the trial stress is admissible).
    """
    sigma_trial = np.asarray(sigma_trial, float)
    n, ns = sigma_trial.shape
    Gy, h, Gf = return_cones(law, np.broadcast_to(rfc, (n,)), np.broadcast_to(rff, (n,)))
    D = np.linalg.inv(compliance)
    S = max(float(np.max(np.abs(h[:, 0]))), float(np.max(np.abs(sigma_trial))), 1e-300)
    sigma, T, z, _ = return_map(
        sigma_trial[:, None, :],
        D,
        np.ones((1, 1)),
        Gy[:, None],
        h[:, None],
        Gf[:, None],
        S=S,
        apex_flow=not law.associated,
    )
    multiplier = z[:, 0, 0] * S / float(np.max(np.abs(D)))
    return sigma[:, 0], T, multiplier
