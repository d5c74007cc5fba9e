"""Base classes of the five plugin kinds and the data that passes between kernel and plugins.

Arrays, not objects per element: a stress field is (n_stress_nodes, ns) with stress node
3e + j at corner j of element e; a displacement field is (2 n_nodes,) with dof 2·node + d.
Strength is given per stress node as reduction factors `rfc` (c / rfc) and `rff`
(tan φ / rff), so strength reduction, staged weakening and strain softening all reach a
material through the same two arrays.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict

from .assembly import Operators
from .mesh import Mesh


class PluginSettings(BaseModel):
    """Base of every plugin's settings model: unknown keys are errors, not silently ignored."""

    model_config = ConfigDict(extra="forbid")


# --------------------------------------------------------------------------- material


@dataclass(frozen=True)
class Cone:
    """One second-order cone per stress node: s = h − G σ ∈ Q^k, i.e. ‖s[1:]‖ ≤ s[0].

    k = 1 is a half-space, s[0] ≥ 0 (a linear constraint such as a tension cut-off).

    G is (k, ns) when the same for every node or (n, k, ns); h is (n, k).
    """

    G: np.ndarray
    h: np.ndarray

    @property
    def dim(self) -> int:
        return self.h.shape[1]

    def G_per_node(self, n: int) -> np.ndarray:
        return np.broadcast_to(self.G, (n,) + self.G.shape[-2:]) if self.G.ndim == 2 else self.G

    def slack(self, sigma: np.ndarray) -> np.ndarray:
        """s = h − Gσ for stresses (n, ns) -> (n, k)."""
        return self.h - np.einsum("...kj,nj->nk", self.G, sigma) if self.G.ndim == 2 else self.h - np.einsum(
            "nkj,nj->nk", self.G, sigma
        )


class MaterialLaw(ABC):
    """A yield set K and its flow rule, in the forms the backends ask for.

    Conic backends use `cones` (K as an intersection of second-order cones at each
    stress node). Non-associated laws are handled by conic backends as a sequence of
    associated problems (Krabbenhoft et al. 2012): `cones(..., sigma_frozen=σ̃)` returns
    the associated substitute whose yield set depends on a frozen stress σ̃; a law with
    `associated == True` ignores `sigma_frozen`. The Newton backend uses `return_mapping`.
    """

    name: ClassVar[str]
    Settings: ClassVar[type[PluginSettings]]
    n_components: ClassVar[int] = 3  # 3: (σx, σy, τxy) plane strain; 4: + σz
    forms: ClassVar[frozenset[str]] = frozenset({"cone"})

    def __init__(self, settings: PluginSettings):
        self.settings = settings

    @property
    def associated(self) -> bool:
        return True

    def associated_counterpart(self) -> "MaterialLaw | None":
        """The same law with associated flow (ψ = φ), or None if it has no such counterpart."""
        if self.associated:
            return self
        settings = self.settings
        if hasattr(settings, "psi") and hasattr(settings, "phi"):
            return type(self)(settings.model_copy(update={"psi": settings.phi}))
        return None

    @property
    def cohesion(self) -> float:
        """Reference cohesion (Pa), used to scale stresses in solvers."""
        return float(getattr(self.settings, "c", 0.0))

    @abstractmethod
    def cones(self, rfc: np.ndarray, rff: np.ndarray, sigma_frozen: np.ndarray | None = None) -> list[Cone]:
        """The yield set at every stress node as a list of cones (each over all nodes)."""

    def yield_function(self, sigma: np.ndarray, rfc: np.ndarray, rff: np.ndarray) -> np.ndarray:
        """f(σ) (Pa) per node, ≤ 0 inside K: the largest cone violation ‖s[1:]‖ − s[0]."""
        out = np.full(sigma.shape[0], -np.inf)
        for cone in self.cones(rfc, rff):
            s = cone.slack(sigma)
            out = np.maximum(out, np.linalg.norm(s[:, 1:], axis=1) - s[:, 0])
        return out

    def project(self, sigma: np.ndarray, rfc: np.ndarray, rff: np.ndarray) -> np.ndarray:
        """Return stresses outside K onto it (used after mapping). Default: along the cone axis."""
        out = sigma.copy()
        for cone in self.cones(rfc, rff):
            G = cone.G_per_node(sigma.shape[0])
            s = cone.slack(out)
            radius = np.linalg.norm(s[:, 1:], axis=1)
            bad = radius > s[:, 0]
            if not np.any(bad):
                continue
            # shrink the deviatoric part of the slack to the cone surface at fixed s[0]
            # (s[0] clipped at 0: the apex), then solve G σ = h − s for the affected nodes
            target = s[bad].copy()
            s0 = np.maximum(target[:, 0], 0.0)
            target[:, 0] = s0
            target[:, 1:] *= (s0 / np.maximum(radius[bad], 1e-300))[:, None]
            # minimal-norm correction: components of σ the cone does not see stay as they are
            out[bad] += np.einsum("nij,nj->ni", np.linalg.pinv(G[bad]), s[bad] - target)
        return out

    def return_mapping(self, sigma_trial, compliance, rfc, rff):
        """Return of trial stresses (n, ns) onto K at every stress node: closest point in the
        compliance metric for associated flow, along the plastic potential otherwise.

        Returns (σ (n, ns), consistent tangent dσ/dσ_trial (n, ns, ns), plastic multiplier (n,)).
        Laws that offer it may also offer `return_cones(rfc, rff) -> (G_y, h, G_f)` (yield cone
        h − G_y σ ∈ Q and flow directions G_fᵀ z), which the Newton backend uses for the
        element-coupled return of the T6/3 element.
        """
        raise NotImplementedError(f"material {self.name!r} provides no return mapping")


# --------------------------------------------------------------------------- solver


@dataclass
class Increment:
    """One incremental problem: from stresses `sigma0`, find Δu and σ.

    `dt is None` is the static problem Bᵀσ = f, σ ∈ K (minimum complementary energy
    ½(σ−σ₀)ᵀC(σ−σ₀)); otherwise backward Euler with inertia and velocity `v0`.
    """

    mesh: Mesh
    ops: Operators
    law: MaterialLaw
    free: np.ndarray  # (2n,) bool, dofs not fixed by boundary conditions
    rfc: np.ndarray  # (n_stress_nodes,)
    rff: np.ndarray
    sigma0: np.ndarray  # (n_stress_nodes, ns)
    load: np.ndarray  # (2n,) external load, N
    dt: float | None = None
    v0: np.ndarray | None = None  # (2n,) m/s
    stress_scale: float = 1.0  # Pa, a typical stress (for solver scaling only)
    sigma_guess: np.ndarray | None = None  # a stress field near the answer (iterative schemes)
    # what the backend returned in `backend_state` from the previous increment of this run (a dynamic
    # run, or the trials of one strength reduction); empty at the start. The kernel stores it in the
    # run state and its checkpoint, so a backend object keeps no memory between increments and a
    # resumed run repeats the uninterrupted one. Values: arrays or scalars, keys prefixed by the backend.
    backend_state: dict[str, Any] = field(default_factory=dict)


@dataclass
class IncrementResult:
    status: str  # "solved" | "unstable"
    sigma: np.ndarray | None = None  # (n_stress_nodes, ns)
    du: np.ndarray | None = None  # (2n,)
    iterations: int = 0
    info: dict[str, Any] = field(default_factory=dict)
    # whether the answer meets the backend's own optimality or residual criterion (for "unstable":
    # whether the backend has a certificate of it), and which criterion, or what was missed
    certified: bool = True
    certificate: str = ""
    backend_state: dict[str, Any] = field(default_factory=dict)  # for the next increment (`Increment`)


@dataclass
class Stability:
    """Answer of a backend to "does the slope stand at these strength factors"."""

    stable: bool
    margin: float | None = None  # e.g. load multiplier − 1 where the backend knows it
    solves: int = 1
    detail: str = ""
    sigma: np.ndarray | None = None
    mechanism: np.ndarray | None = None  # (2n,) collapse mechanism, any scale
    info: dict[str, Any] = field(default_factory=dict)
    # the verdict meets the backend's own criterion (stable: a converged answer; unstable: a
    # certificate such as an infeasibility certificate or a displacement blow-up); strength
    # reduction stops with a NumericalFailure on a verdict that does not
    certified: bool = True
    certificate: str = ""
    backend_state: dict[str, Any] = field(default_factory=dict)  # for the next check (`Increment`)


class SolverBackend(ABC):
    name: ClassVar[str]
    Settings: ClassVar[type[PluginSettings]]
    requires: ClassVar[str] = "cone"  # the material form this backend uses

    def __init__(self, settings: PluginSettings):
        self.settings = settings

    def check_material(self, law: MaterialLaw) -> str | None:
        """A reason why this backend cannot use `law`, or None (checked at validation)."""
        if self.requires not in law.forms:
            return f"backend {self.name!r} needs the {self.requires!r} form, which material {law.name!r} does not provide"
        return None

    @abstractmethod
    def solve(self, problem: Increment) -> IncrementResult:
        """Solve one static or dynamic increment (`certified` False where the answer misses the
        backend's own criterion; memory for the next increment in `backend_state`, not on self)."""

    @abstractmethod
    def stability(self, problem: Increment) -> Stability:
        """Whether the static problem is feasible (the slope stands); used by strength reduction
        (`certified` False where the verdict has no certificate of the backend's)."""


# --------------------------------------------------------------------------- PFEM pieces


@dataclass
class RemeshResult:
    mesh: Mesh
    detached: np.ndarray  # indices (into the particles given) left outside the new mesh
    info: dict[str, Any] = field(default_factory=dict)


class Remesher(ABC):
    name: ClassVar[str]
    Settings: ClassVar[type[PluginSettings]]

    def __init__(self, settings: PluginSettings):
        self.settings = settings

    @abstractmethod
    def remesh(self, particles: np.ndarray, mesh: Mesh, element_size: float, fixed: np.ndarray) -> RemeshResult:
        """A new mesh whose corners are the particles (n, 2)."""


class Mapper(ABC):
    name: ClassVar[str]
    Settings: ClassVar[type[PluginSettings]]

    def __init__(self, settings: PluginSettings):
        self.settings = settings

    @abstractmethod
    def map_nodal(self, old: Mesh, new: Mesh, values: np.ndarray) -> np.ndarray:
        """Quadratic nodal field (n_old, d) on `old` -> (n_new, d) on `new`."""

    @abstractmethod
    def map_stress_nodes(self, old: Mesh, new: Mesh, values: np.ndarray) -> np.ndarray:
        """Linear discontinuous field (3 m_old, d) -> (3 m_new, d)."""


class WeakeningLaw(ABC):
    name: ClassVar[str]
    Settings: ClassVar[type[PluginSettings]]

    def __init__(self, settings: PluginSettings):
        self.settings = settings

    def changes_until(self) -> float:
        """Time (s) after which the factors no longer change with t (a ramp's last stage); a run
        should not stop on low velocity before it. Default 0: the factors depend on t only at 0."""
        return 0.0

    def bind(self, law: MaterialLaw) -> None:
        """Called by the run loop with the material before the first `factors` (a law whose
        settings are absolute strengths, e.g. a residual cohesion in Pa, needs it). Default: nothing."""

    @abstractmethod
    def factors(self, t: float, peeq: np.ndarray, rfc: float, rff: float) -> tuple[np.ndarray, np.ndarray]:
        """Reduction factors (rfc, rff) per stress node at time t (s) after the gravity balance.

        `peeq` is the equivalent plastic strain at each stress node; `rfc`, `rff` are the
        scene's `[reduction]` factors. t < 0 (the gravity balance) gives the unreduced strength (1, 1).
        """
