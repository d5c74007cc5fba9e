"""A model: the mesh, operators, material and backend of a static problem, and its increments."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pfemkit.fem.assembly import Operators, assemble
from pfemkit.fem.boundary import default_fixed_dofs
from pfemkit.plugin.contracts import Increment, MaterialLaw, SolverBackend
from pfemkit.fem.elasticity import compliance
from pfemkit.errors import NumericalFailure
from pfemkit.fem.mesh import Mesh, MeshError, triangulate_polygon
from pfemkit.engine.config import ModelConfig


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


def build_model(config: ModelConfig, law: MaterialLaw, backend: SolverBackend, *,
                vertices: np.ndarray | None = None, mesh: Mesh | None = None) -> Model:
    """The model of `config` on `mesh`, or on a new mesh of the polygon `vertices` (n, 2)."""
    if mesh is None:
        if vertices is None:
            raise ValueError("build_model needs the domain's vertices or a mesh")
        try:
            mesh = triangulate_polygon(vertices, config.mesh.max_area, config.mesh.min_angle)
        except MeshError as exc:
            raise NumericalFailure(f"meshing: {exc}") from None
    m = config.material
    g = config.gravity.g
    D_inv = compliance(m.E, m.nu, law.n_components)
    ops = assemble(mesh, D_inv, m.rho, g)
    S = stress_scale(mesh, m.rho, g, law.cohesion, m.E)
    return Model(config, mesh, ops, law, backend, default_fixed_dofs(mesh), D_inv, S)
