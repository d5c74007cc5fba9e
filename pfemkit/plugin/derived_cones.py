"""What the kernel derives from a material's declared cones, once for every law and backend.

A law declares its yield cones and, if its flow is not associated, the cones of its plastic
potential (`MaterialLaw.yield_cones`, `MaterialLaw.flow_cones`). From them this module derives

- the associated substitute of Krabbenhoft et al. (2012) at a frozen stress σ̃ (`substitute`):
  each flow cone with its apex moved so that it meets its yield cone at σ = σ̃,
  h₀' = max(h₀ − (G_y,0 − G_f,0)·σ̃, 0), plus the yield cone's apex plane G_y,0·σ ≤ h₀ as a
  half-space (a substitute of a ψ = 0 cone is a cylinder, unlimited in tension without it);
- the associated counterpart (`AssociatedFlow`: the yield cones with associated flow, the bound
  that the FOS search uses for a non-associated law);
- the yield function and the projection back onto the yield set after mapping;
- the per-node (G_y, h, G_f) of the single cone that the Newton backend's return mapping needs
  (`return_cones`, `return_cones_reason`).

Only G_f of a flow cone matters (its direction G_fᵀz); its h is not used.
"""

from __future__ import annotations

import numpy as np

from pfemkit.plugin.contracts import Cone, MaterialLaw, PluginSettings, Strength


def _per_node(cone: Cone, n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.array(cone.G_per_node(n)), np.array(np.broadcast_to(cone.h, (n, cone.dim)))


def substitute(
    yield_cones: list[Cone], flow_cones: list[Cone], sigma_frozen: np.ndarray, offset: np.ndarray | None = None
) -> list[Cone]:
    """The associated substitute at frozen stresses σ̃ (n, ns): for each (yield, flow) pair the
    shifted flow cone, then each yield cone's apex plane (a `Cone` of dimension 1). With the
    cones declared at σ + `offset` (n, ns) the apex clip is taken in that frame."""
    if len(yield_cones) != len(flow_cones) or any(y.dim != f.dim for y, f in zip(yield_cones, flow_cones)):
        raise ValueError("flow_cones must pair with yield_cones (same number, same dimensions)")
    n = sigma_frozen.shape[0]
    shifted, planes = [], []
    for y, f in zip(yield_cones, flow_cones):
        Gy, h = _per_node(y, n)
        Gf = np.array(f.G_per_node(n))
        h_sub = h.copy()
        floor = np.zeros(n) if offset is None else -np.einsum("nj,nj->n", Gf[:, 0], offset)
        frozen = h[:, 0] - np.einsum("nj,nj->n", Gy[:, 0] - Gf[:, 0], sigma_frozen)
        h_sub[:, 0] = np.maximum(frozen, floor)
        # the pore pressure's part of each h, which a limit analysis scales with the loads (`Cone.h_load`):
        # the yield cone's in its own rows and its apex plane, and where the frozen apex is taken; the
        # whole floor (the offset is the pore pressure's) where that is
        y_load = None if y.h_load is None else np.broadcast_to(y.h_load, h.shape)
        load = None
        if y_load is not None:
            load = np.array(y_load)
            load[:, 0] = np.where(frozen >= floor, load[:, 0], floor)
        shifted.append(Cone(G=Gf, h=h_sub, h_load=load))
        if y.dim > 1:
            plane_load = None if y_load is None else np.array(y_load[:, :1])
            planes.append(Cone(G=Gy[:, :1].copy(), h=h[:, :1].copy(), h_load=plane_load))
    return shifted + planes


def substitute_cones(
    Gy: np.ndarray, h: np.ndarray, Gf: np.ndarray, frozen: np.ndarray, offset: np.ndarray | None = None
):
    """`substitute` in the Newton backend's form: ((G_f, h', G_f) associated, apex plane `Cone`)."""
    shifted, plane = substitute([Cone(G=Gy, h=h)], [Cone(G=Gf, h=h)], frozen, offset)
    return (shifted.G, shifted.h, shifted.G), plane


def cones(law: MaterialLaw, rfc: np.ndarray, rff: np.ndarray, sigma_frozen: np.ndarray | None = None) -> list[Cone]:
    """The cones a conic backend solves with: the yield cones, or the substitute at σ̃."""
    yield_cones = law.yield_cones(rfc, rff)
    if sigma_frozen is None:
        return yield_cones
    flow = law.flow_cones(rfc, rff)
    if flow is None:
        return yield_cones
    return substitute(yield_cones, flow, np.asarray(sigma_frozen, dtype=float), law.stress_offset())


def yield_function(law: MaterialLaw, sigma: np.ndarray, rfc: np.ndarray, rff: np.ndarray) -> np.ndarray:
    """f(σ) (Pa) per node, ≤ 0 inside K: the largest cone violation ‖s[1:]‖ − s[0]."""
    out = np.full(sigma.shape[0], -np.inf)
    for cone in law.yield_cones(rfc, rff):
        s = cone.slack(sigma)
        out = np.maximum(out, np.linalg.norm(s[:, 1:], axis=1) - s[:, 0])
    return out


def project(
    law: MaterialLaw, sigma: np.ndarray, rfc: np.ndarray, rff: np.ndarray, where: np.ndarray | None = None
) -> np.ndarray:
    """Stresses outside K returned onto it along each cone's axis, cone after cone; `where` (n,)
    bool limits the return to those nodes (the law is evaluated at all nodes: a law bound to a mesh,
    such as a `MaterialField`, knows its nodes by position)."""
    out = np.array(sigma, dtype=float, copy=True)
    for cone in law.yield_cones(rfc, rff):
        G = cone.G_per_node(sigma.shape[0])
        s = cone.slack(out)
        radius = np.linalg.norm(s[:, 1:], axis=1)
        bad = radius > s[:, 0]
        if where is not None:
            bad &= where
        if not np.any(bad):
            continue
        # shrink the deviatoric part of the slack to the cone surface at fixed s[0] (s[0] clipped at
        # 0: the apex), then the minimal-norm correction of σ: components the cone does not see stay
        target = s[bad].copy()
        s0 = np.maximum(target[:, 0], 0.0)
        target[:, 0] = s0
        target[:, 1:] *= (s0 / np.maximum(radius[bad], 1e-300))[:, None]
        out[bad] += np.einsum("nij,nj->ni", np.linalg.pinv(G[bad]), s[bad] - target)
    return out


def return_cones_reason(law: MaterialLaw) -> str | None:
    """Why the Newton backend's return mapping cannot use `law` (it needs one second-order cone per
    stress node, and a flow cone of the same dimension), or None."""
    one = np.ones(law_nodes(law))
    dims = [c.dim for c in law.yield_cones(one, one)]
    if len(dims) != 1 or dims[0] < 2:
        return (
            f"backend 'newton' returns onto one second-order cone per stress node; material {law.name!r} "
            f"declares {len(dims)} cone(s) of dimension {dims} (use backend 'clarabel' or 'cvxpy')"
        )
    return None


def law_nodes(law: MaterialLaw) -> int:
    """How many stress nodes a law must be evaluated at: its bound node count, else one."""
    n = law.bound_nodes
    return 1 if n is None else n


def return_cones(law: MaterialLaw, rfc: np.ndarray, rff: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(G_y (n, k, ns), h (n, k), G_f (n, k, ns)) of the single yield cone and its flow cone, per node."""
    n = np.shape(rfc)[0]
    (y,) = law.yield_cones(rfc, rff)
    Gy, h = _per_node(y, n)
    flow = law.flow_cones(rfc, rff)
    Gf = Gy.copy() if flow is None else np.array(flow[0].G_per_node(n))
    return Gy, h, Gf


class AssociatedFlow(MaterialLaw):
    """A law's yield set with associated flow: its counterpart for the FOS bound."""

    def __init__(self, law: MaterialLaw):
        self.law = law
        # the wrapped law's name, components and forms: per instance, not per class
        self.name = law.name  # type: ignore[misc]
        self.n_components = law.n_components  # type: ignore[misc]
        self.forms = law.forms  # type: ignore[misc]
        super().__init__(law.settings)

    Settings = PluginSettings

    @property
    def bound_nodes(self) -> int | None:
        return self.law.bound_nodes

    def yield_cones(self, rfc, rff):
        return self.law.yield_cones(rfc, rff)

    def reference_strength(self) -> Strength:
        return self.law.reference_strength()


def contract_reason(law: MaterialLaw) -> str | None:
    """Why `law` does not keep the material contract, or None: its cones at unit factors are
    evaluated and their shapes checked, so a scene that validates does not fail later for it."""
    n = law_nodes(law)
    one = np.ones(n)
    ns = law.n_components
    try:
        with np.errstate(over="ignore", invalid="ignore"):  # overflowing parameters: the finiteness check below
            yield_cones = law.yield_cones(one, one)
            flow = law.flow_cones(one, one)
            strength = law.reference_strength()
    except Exception as exc:  # noqa: BLE001 (a third-party law's own failure, reported as a scene error)
        return f"material {law.name!r} failed to declare its cones or strength: {type(exc).__name__}: {exc}"
    if not isinstance(strength, Strength):
        return f"material {law.name!r}: reference_strength() must return a pfemkit.plugin.contracts.Strength"
    if not yield_cones:
        return f"material {law.name!r} declares no yield cone"
    for what, group in (("yield", yield_cones), ("flow", flow or [])):
        for i, cone in enumerate(group):
            G, h = np.asarray(cone.G), np.asarray(cone.h)
            if (
                h.ndim != 2
                or h.shape[0] != n
                or G.shape[-2:] != (h.shape[1], ns)
                or G.ndim not in (2, 3)
                or (G.ndim == 3 and G.shape[0] != n)
            ):
                return (
                    f"material {law.name!r}: {what} cone {i} has G {G.shape} and h {h.shape}; expected h "
                    f"({n}, k) and G (k, {ns}) or ({n}, k, {ns})"
                )
            if not (np.all(np.isfinite(G)) and np.all(np.isfinite(h))):
                # a solver handed an infinite bound fails far from the cause (clarabel: InsufficientProgress)
                return (
                    f"material {law.name!r}: {what} cone {i} is not finite ({'h' if np.all(np.isfinite(G)) else 'G'} "
                    f"holds inf or NaN): a strength parameter (cohesion, friction angle) too large for double "
                    f"precision"
                )
    if flow is not None and [c.dim for c in flow] != [c.dim for c in yield_cones]:
        return f"material {law.name!r}: flow_cones must pair with yield_cones (same number, same dimensions)"
    return None
