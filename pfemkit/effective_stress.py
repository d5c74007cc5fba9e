"""Strength on effective stress: a `MaterialLaw` that wraps any law and shifts it by a known pore pressure.

With tension-positive total stress σ and pore pressure p ≥ 0 (compression), the soil skeleton
carries σ' = σ + p·m, m = (1, 1, 0) in plane strain or (1, 1, 0, 1) with σz. The wrapped law
describes K in σ'; in σ every cone h − Gσ' ∈ Q becomes

    (h − p·(G m)) − G σ ∈ Q,

the same cone with its vertex moved by the known field: every increment stays a conic
program. Everything a backend asks of the law is shifted the same way: the frozen stress of
the non-associated substitute is passed to the wrapped law as an effective stress (σ̃ + p m),
the return cones' h is shifted, and a return mapping works on σ_trial + p m and hands back
σ − p m (the tangent is that of the wrapped law).

The pore pressure is one value per stress node of one mesh: a law for another mesh (a
dynamic step, a remesh) is `with_pore_pressure(law, p)` with that mesh's p.
"""

from __future__ import annotations

import numpy as np

from .contracts import Cone, MaterialLaw


def mean_vector(n_components: int) -> np.ndarray:
    """m with σ' = σ + p·m: the normal stresses of the stress vector."""
    return np.array([1.0, 1.0, 0.0, 1.0][:n_components]) if n_components in (3, 4) else np.array(
        [1.0, 1.0] + [0.0] * (n_components - 2))


class EffectiveStress(MaterialLaw):
    """`inner` (a law in effective stress) seen in total stress, with pore pressure `p` (n,) Pa."""

    def __init__(self, inner: MaterialLaw, p: np.ndarray):
        self.inner = inner
        self.p = np.asarray(p, dtype=float)
        self.settings = inner.settings
        # the wrapped law's class attributes, per instance: the wrapper is that law to every caller
        for attr in ("name", "Settings", "n_components", "forms"):
            setattr(self, attr, getattr(inner, attr))
        self._m = mean_vector(inner.n_components)

    # --------------------------------------------------------------- plumbing
    def _p_for(self, n: int) -> np.ndarray:
        if self.p.shape[0] != n:
            raise ValueError(f"effective stress: {n} stress nodes given, the pore pressure has {self.p.shape[0]} "
                             "(use subset() for part of the nodes)")
        return self.p

    def subset(self, index) -> "EffectiveStress":
        """The law at a subset of the stress nodes (an index or a boolean mask)."""
        return EffectiveStress(self.inner, self.p[index])

    def _shift(self, sigma: np.ndarray, sign: float = 1.0) -> np.ndarray:
        return sigma + sign * self._p_for(sigma.shape[0])[:, None] * self._m

    # --------------------------------------------------------------- the law
    @property
    def associated(self) -> bool:
        return self.inner.associated

    def associated_counterpart(self) -> "MaterialLaw | None":
        other = self.inner.associated_counterpart()
        if other is None:
            return None
        return self if other is self.inner else EffectiveStress(other, self.p)

    @property
    def cohesion(self) -> float:
        return self.inner.cohesion

    def cones(self, rfc, rff, sigma_frozen=None) -> list[Cone]:
        n = np.shape(rfc)[0] if np.ndim(rfc) else self.p.shape[0]
        p = self._p_for(n)
        frozen = None if sigma_frozen is None else self._shift(sigma_frozen)
        out = []
        for cone in self.inner.cones(rfc, rff, frozen):
            G = cone.G_per_node(n)
            h = np.asarray(cone.h, dtype=float) - p[:, None] * np.einsum("nkj,j->nk", G, self._m)
            out.append(Cone(G=cone.G, h=h))
        return out

    def yield_function(self, sigma, rfc, rff) -> np.ndarray:
        return self.inner.yield_function(self._shift(sigma), rfc, rff)

    def project(self, sigma, rfc, rff) -> np.ndarray:
        return self._shift(self.inner.project(self._shift(sigma), rfc, rff), -1.0)

    @property
    def return_cones(self):
        # only where the wrapped law has them: the Newton backend asks with hasattr
        if not hasattr(self.inner, "return_cones"):
            raise AttributeError("return_cones")
        return self._return_cones

    def _return_cones(self, rfc, rff):
        Gy, h, Gf = self.inner.return_cones(rfc, rff)
        p = self._p_for(h.shape[0])
        Gn = np.broadcast_to(Gy, h.shape + (self.n_components,)) if Gy.ndim == 2 else Gy
        return Gy, h - p[:, None] * np.einsum("nkj,j->nk", Gn, self._m), Gf

    def return_mapping(self, sigma_trial, compliance, rfc, rff):
        sigma, tangent, multiplier = self.inner.return_mapping(self._shift(sigma_trial), compliance, rfc, rff)
        return self._shift(sigma, -1.0), tangent, multiplier


def with_pore_pressure(law: MaterialLaw, p: np.ndarray | None) -> MaterialLaw:
    """`law` on effective stress with pore pressure p (n,) at the stress nodes; the plain law if p is None."""
    base = law.inner if isinstance(law, EffectiveStress) else law
    return base if p is None else EffectiveStress(base, p)
