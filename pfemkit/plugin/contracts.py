"""Base classes of the five plugin kinds and the data that passes between kernel and plugins.

Arrays, not objects per element: a stress field is (n_stress_nodes, ns) with stress node
3e + j at corner j of element e; a displacement field is (2 n_nodes,) with dof 2·node + d.
Strength is given per stress node as reduction factors `rfc` (c / rfc) and `rff`
(tan φ / rff), so strength reduction, staged weakening and strain softening all reach a
material through the same two arrays.
"""

from __future__ import annotations

import threading
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal, TypedDict

import numpy as np
from pydantic import ConfigDict

from pfemkit.fem.assembly import Operators
from pfemkit.fem.grading import Grading
from pfemkit.fem.mesh import Mesh
from pfemkit.plugin.strict_numbers import StrictNumbers


class PluginSettings(StrictNumbers):
    """Base of every plugin's settings model: unknown keys are errors, not silently ignored; numbers
    are finite and never booleans (`StrictNumbers`)."""

    model_config = ConfigDict(extra="forbid")


Form = Literal["cone", "return_mapping"]  # the material forms a backend may require
Status = Literal["solved", "unstable"]  # an increment's outcome (a breakdown raises NumericalFailure)


# --------------------------------------------------------------------------- material


@dataclass(frozen=True)
class Cone:
    """One second-order cone per stress node: s = h − G σ ∈ Q^k, i.e. ‖s[1:]‖ ≤ s[0].

    k = 1 is a half-space, s[0] ≥ 0 (a linear constraint such as a tension cut-off).

    G is (k, ns) when the same for every node or (n, k, ns); h is (n, k).

    `h_load` (n, k), where given, is the part of h that the loads make and that a limit analysis
    scales with them: the shift of a cone by the pore pressure, which the weight of the water makes
    (`engine.effective_stress`). With the load multiplied by λ the cone is then
    (h − h_load) + λ·h_load − Gσ, so that λ = 0 is admissible (σ = 0) and λ ≥ 1 decides the problem
    at λ = 1; everywhere else h is the cone.
    """

    G: np.ndarray
    h: np.ndarray
    h_load: np.ndarray | None = None

    @property
    def dim(self) -> int:
        return self.h.shape[1]

    def G_per_node(self, n: int) -> np.ndarray:
        return np.broadcast_to(self.G, (n,) + self.G.shape[-2:]) if self.G.ndim == 2 else self.G

    def slack(self, sigma: np.ndarray) -> np.ndarray:
        """s = h − Gσ for stresses (n, ns) -> (n, k)."""
        return (
            self.h - np.einsum("...kj,nj->nk", self.G, sigma)
            if self.G.ndim == 2
            else self.h - np.einsum("nkj,nj->nk", self.G, sigma)
        )


@dataclass(frozen=True)
class Strength:
    """A law's reference (unreduced) strength: what strength reduction and softening act on.

    Scalars for a law with one set of parameters, (n,) arrays per stress node for a law bound to
    a mesh (several materials). A law without cohesion or friction gives 0 for it.
    """

    cohesion: np.ndarray | float  # Pa
    friction: np.ndarray | float  # friction angle φ, degrees

    @property
    def tan_friction(self) -> np.ndarray | float:
        return np.tan(np.radians(self.friction))


class MaterialLaw(ABC):
    """A yield set K and its flow rule, declared as cones at given reduction factors.

    A law declares three things: `yield_cones(rfc, rff)` (K at every stress node as an
    intersection of second-order cones), `flow_cones(rfc, rff)` (the cones of its plastic
    potential, paired one to one with the yield cones; None, the default, for associated flow)
    and `reference_strength()` (cohesion and friction angle before reduction). The kernel
    derives everything else once, in `pfemkit.plugin.derived_cones`: the associated substitute at a
    frozen stress that conic backends iterate on for non-associated flow (`cones(...,
    sigma_frozen=σ̃)`, Krabbenhoft et al. 2012), the associated counterpart, the yield function,
    the projection onto K, and the single cone the Newton backend's return mapping uses.

    `rfc` and `rff` are (n,) arrays, one factor per stress node; a law divides its own c by rfc
    and tan φ by rff (or whatever its strengths are).
    """

    # class attributes of a plugin; not ClassVar, because the kernel's wrappers (AssociatedFlow,
    # EffectiveStress, MaterialField) take them per instance from the laws they wrap
    name: str
    Settings: ClassVar[type[PluginSettings]]
    n_components: int = 3  # 3: (σx, σy, τxy) plane strain; 4: + σz
    forms: frozenset[Form] = frozenset({"cone"})

    def __init__(self, settings: PluginSettings):
        self.settings = settings

    # ---------------------------------------------------------------- declared by the law
    @abstractmethod
    def yield_cones(self, rfc: np.ndarray, rff: np.ndarray) -> list[Cone]:
        """The yield set at every stress node as a list of cones (each over all nodes)."""

    def flow_cones(self, rfc: np.ndarray, rff: np.ndarray) -> list[Cone] | None:
        """The plastic potential's cones, one per yield cone with the same dimension (only G is
        used: the flow direction G_fᵀz), or None for associated flow (the default)."""
        return None

    @abstractmethod
    def reference_strength(self) -> Strength:
        """Cohesion (Pa) and friction angle (degrees) before any reduction."""

    def stress_offset(self) -> np.ndarray | None:
        """(n, ns) s when the cones are declared for the stress σ + s rather than σ (a law on
        effective stress: s = p·m), else None (the default). The kernel then takes the
        non-associated substitute's apex clip in that frame, where the law's strength ends."""
        return None

    def at_points(self, points: np.ndarray) -> MaterialLaw:
        """The law at stress nodes whose soil started at `points` (n, 2), m (the reference configuration:
        in a dynamic run the particles' initial positions), for a law whose parameters vary in space
        (a strength growing with depth), bound to those n nodes (`bound_nodes`). The kernel calls it for
        every mesh. Default: the law itself (the same parameters everywhere)."""
        return self

    # ---------------------------------------------------------------- derived by the kernel
    def unloaded_stress(self, n_nodes: int) -> np.ndarray:
        """(n, ns) the total stress at which the stress the law sees, σ + s (`stress_offset`), is zero:
        0, or −p·m on effective stress. A body starts from it before its weight acts, so that its
        elastic strain, like its strength, follows σ + s: a pore pressure alone strains nothing."""
        offset = self.stress_offset()
        if offset is None:
            return np.zeros((n_nodes, self.n_components))
        return -np.broadcast_to(offset, (n_nodes, self.n_components)).copy()

    @property
    def bound_nodes(self) -> int | None:
        """The number of stress nodes the law's parameters are given for, or None (one set of
        parameters, evaluated at any number of nodes)."""
        return None

    @property
    def associated(self) -> bool:
        from pfemkit.plugin.derived_cones import law_nodes

        one = np.ones(law_nodes(self))
        return self.flow_cones(one, one) is None

    def cones(self, rfc: np.ndarray, rff: np.ndarray, sigma_frozen: np.ndarray | None = None) -> list[Cone]:
        """The yield cones, or with `sigma_frozen` the associated substitute (for an associated law,
        the yield cones again)."""
        from pfemkit.plugin.derived_cones import cones

        return cones(self, rfc, rff, sigma_frozen)

    def associated_counterpart(self) -> MaterialLaw:
        """The same yield set with associated flow."""
        if self.associated:
            return self
        from pfemkit.plugin.derived_cones import AssociatedFlow

        return AssociatedFlow(self)

    @property
    def cohesion(self) -> float:
        """The largest reference cohesion (Pa), used to scale stresses in solvers."""
        return float(np.max(self.reference_strength().cohesion))

    def yield_function(self, sigma: np.ndarray, rfc: np.ndarray, rff: np.ndarray) -> np.ndarray:
        """f(σ) (Pa) per node, ≤ 0 inside K: the largest cone violation ‖s[1:]‖ − s[0]."""
        from pfemkit.plugin.derived_cones import yield_function

        return yield_function(self, sigma, rfc, rff)

    def project(
        self, sigma: np.ndarray, rfc: np.ndarray, rff: np.ndarray, where: np.ndarray | None = None
    ) -> np.ndarray:
        """Stresses outside K returned onto it (used after mapping); `where`: only these nodes."""
        from pfemkit.plugin.derived_cones import project

        return project(self, sigma, rfc, rff, where)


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
    # (n_stress_nodes,) the weights of the stress nodes in the non-associated iteration's change
    # ‖σ − σ̃‖ / ‖σ‖: their areas on a graded mesh, whose nodes stand for unequal areas; None: equal
    stress_weights: np.ndarray | None = None
    # what the backend returned in `backend_state` from the previous increment of this run (a dynamic
    # run, or the trials of one strength reduction); empty at the start. The kernel stores it in the
    # run state and its checkpoint, so a backend object keeps no memory between increments and a
    # resumed run repeats the uninterrupted one. Values: arrays or scalars, keys prefixed by the backend.
    backend_state: dict[str, Any] = field(default_factory=dict)


class SolveInfo(TypedDict, total=False):
    """The `info` keys of an `IncrementResult` or a `Stability` that the kernel reads (or adds, in
    the non-associated iteration of `pfemkit.engine.nonassociated`), whichever backend gave them.

    Every key is optional: a backend reports those it has. Its own keys may sit beside them (the
    dict is an ordinary dict at run time); a type checker without PEP 728's `extra_items` takes
    them as unknown keys, so a backend that wants them checked declares a TypedDict extending this
    one (the Newton backend's `NewtonInfo`)."""

    # what the solve or check did, or why it failed, in words: for messages and certificates only
    # (nothing decides on its text; a backend says why it failed in keys of its own)
    detail: str
    solve_s: float  # s, wall time of the backend's solve (the kernel times its steps itself)
    # limit analysis (a conic backend's `stability`): the load multiplier λ* at the factors asked,
    # ≥ 1 where the slope stands; the FOS search takes its Newton step in log RF from it ...
    load_multiplier: float
    # ... and from (dλ*/d log rfc, dλ*/d log rff) at the answer, where the backend has them
    load_multiplier_slopes: tuple[float, float]
    # the non-associated iteration (Krabbenhoft's associated substitutes): passes run ...
    nonassociated_iterations: int
    nonassociated_history: list[float]  # ... and the relative stress change after each pass
    nonassociated_converged: bool  # False: a dynamic step's passes stopped before nonassociated_tol
    # a static iteration that did not settle, its last change within STALL_CEILING × tol: judged
    # by the substitute's λ* at its last stress rather than taken as a collapse
    nonassociated_stalled: bool
    # λ* of the substitute frozen at the iteration's converged stress: the margin of a
    # non-associated stability check (λ* − 1), which lets the FOS search interpolate
    substitute_load_multiplier: float


@dataclass
class IncrementResult:
    status: Status
    sigma: np.ndarray | None = None  # (n_stress_nodes, ns)
    du: np.ndarray | None = None  # (2n,)
    iterations: int = 0
    info: SolveInfo = field(default_factory=SolveInfo)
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
    info: SolveInfo = field(default_factory=SolveInfo)
    # the verdict meets the backend's own criterion (stable: a converged answer; unstable: a
    # certificate such as an infeasibility certificate or a displacement blow-up); strength
    # reduction stops with a NumericalFailure on a verdict that does not
    certified: bool = True
    certificate: str = ""
    backend_state: dict[str, Any] = field(default_factory=dict)  # for the next check (`Increment`)


class SolverBackend(ABC):
    name: ClassVar[str]
    Settings: ClassVar[type[PluginSettings]]
    requires: ClassVar[Form] = "cone"  # the material form this backend uses
    uniform_elasticity: ClassVar[bool] = False  # True: needs one E and nu over the model (no per-element C)
    # True: a check depends on its increment only (no `backend_state`, nothing kept between calls), so
    # separate instances may solve checks at the same time in threads (`engine.trial_workers`)
    concurrent_checks: ClassVar[bool] = False

    def __init__(self, settings: PluginSettings):
        self.settings = settings
        # set from another thread: a check running on this instance raises `Interrupted` at its next solve
        self.interrupted = threading.Event()

    def check_material(self, law: MaterialLaw) -> str | None:
        """A reason why this backend cannot use `law`, or None (checked at validation)."""
        if self.requires not in law.forms:
            return (
                f"backend {self.name!r} needs the {self.requires!r} form, which material {law.name!r} does not provide"
            )
        return None

    @abstractmethod
    def solve(self, problem: Increment) -> IncrementResult:
        """Solve one static or dynamic increment (`certified` False where the answer misses the
        backend's own criterion; memory for the next increment in `backend_state`, not on self)."""

    @abstractmethod
    def stability(self, problem: Increment) -> Stability:
        """Whether the static problem is feasible (the slope stands); used by strength reduction
        (`certified` False where the verdict has no certificate of the backend's)."""

    def stability_of(self, problem: Increment, solved: IncrementResult) -> Stability | None:
        """`stability(problem)` from `solved`, this backend's `solve(problem)` of the same static increment,
        where the check would repeat that solve (the same iteration) and only add to it; None otherwise,
        and by default (the caller then runs `stability`)."""
        return None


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
    def remesh(
        self, particles: np.ndarray, mesh: Mesh, element_size: float | Grading, fixed: np.ndarray
    ) -> RemeshResult:
        """A new mesh whose corners are the particles (n, 2): of triangles up to `element_size` m², or
        graded (`Grading`: the bound at a point's depth below the new domain's free surface, the boundary
        edges not held by the `fixed` dofs)."""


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

    def bind(self, law: MaterialLaw) -> None:  # noqa: B027 - optional hook, a no-op by default
        """Called by the run loop with the material before the first `factors` (a law whose
        settings are absolute strengths, e.g. a residual cohesion in Pa, needs it). Default: nothing."""

    @abstractmethod
    def factors(self, t: float, peeq: np.ndarray, rfc: float, rff: float) -> tuple[np.ndarray, np.ndarray]:
        """Reduction factors (rfc, rff) per stress node at time t (s) after the gravity balance.

        `peeq` is the equivalent plastic strain at each stress node; `rfc`, `rff` are the
        scene's `[reduction]` factors. t < 0 (the gravity balance) gives the unreduced strength (1, 1).
        """


Kind = Literal["material", "solver", "remesher", "mapper", "weakening"]  # the five plugin kinds
PluginClass = type[MaterialLaw] | type[SolverBackend] | type[Remesher] | type[Mapper] | type[WeakeningLaw]
