"""A model: the mesh, operators, material and backend of a static problem, and its increments."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pfemkit.fem.assembly import Operators
from pfemkit.plugin.contracts import Increment, MaterialLaw, SolverBackend
from pfemkit.fem.elasticity import compliance
from pfemkit.errors import NumericalFailure
from pfemkit.fem.mesh import Mesh, MeshError, triangulate_polygon
from pfemkit.engine.config import ModelConfig
from pfemkit.engine.site_conditions import domain_polygon, site_fixed_dofs, site_law, site_operators


@dataclass
class Model:
    config: ModelConfig
    mesh: Mesh
    ops: Operators
    law: MaterialLaw
    backend: SolverBackend
    fixed: np.ndarray  # (2n,) bool
    compliance: np.ndarray  # (ns, ns)
    stress_scale: float  # Pa
    polygon: np.ndarray  # (n, 2) m, the domain with the surface loads' end points as vertices

    @property
    def n_stress_nodes(self) -> int:
        return self.ops.n_stress_nodes

    def uniform(self, value: float) -> np.ndarray:
        return np.full(self.n_stress_nodes, float(value))

    def increment(self, rfc, rff, sigma0=None, dt=None, v0=None, sigma_guess=None, backend_state=None) -> Increment:
        ns = self.ops.n_components
        return Increment(
            mesh=self.mesh,
            ops=self.ops,
            law=self.law,
            free=~self.fixed,
            rfc=np.broadcast_to(np.asarray(rfc, float), (self.n_stress_nodes,)).copy(),
            rff=np.broadcast_to(np.asarray(rff, float), (self.n_stress_nodes,)).copy(),
            sigma0=np.zeros((self.n_stress_nodes, ns)) if sigma0 is None else sigma0,
            load=self.ops.f,
            dt=dt,
            v0=v0,
            stress_scale=self.stress_scale,
            sigma_guess=sigma_guess,
            backend_state={} if backend_state is None else dict(backend_state),
        )


def stress_scale(mesh: Mesh, rho: float, g: float, cohesion: float, E: float) -> float:
    """A typical stress: the overburden of the domain, else the cohesion, else E/1000."""
    height = float(np.ptp(mesh.nodes[:, 1]))
    for s in (rho * g * height, cohesion, 1e-3 * E):
        if s > 0:
            return s
    return 1.0


def build_model(config: ModelConfig, law: MaterialLaw, backend: SolverBackend, vertices: np.ndarray,
                mesh: Mesh | None = None) -> Model:
    """The model of `config` on the domain `vertices` (n, 2): on `mesh` when given (a moved mesh of
    that domain), else on a new mesh of it that has a vertex at the ends of every surface load."""
    polygon = domain_polygon(vertices, config.loads)
    if mesh is None:
        try:
            mesh = triangulate_polygon(polygon, config.mesh.max_area, config.mesh.min_angle)
        except MeshError as exc:
            raise NumericalFailure(f"meshing: {exc}") from None
    law = site_law(law, config, mesh)
    m = config.material
    D_inv = compliance(m.E, m.nu, law.n_components)
    ops = site_operators(config, mesh, D_inv, polygon)
    S = stress_scale(mesh, m.rho, config.gravity.g, law.cohesion, m.E)
    return Model(config, mesh, ops, law, backend, site_fixed_dofs(config, mesh), D_inv, S, polygon)
