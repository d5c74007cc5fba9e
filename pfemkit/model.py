"""A model: the mesh, operators, material and backend a scene assembles, and its increments."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .assembly import Operators
from .contracts import Increment, MaterialLaw, SolverBackend
from .elasticity import compliance
from .mesh import Mesh, triangulate_polygon
from .scene import LoadedScene
from .site_conditions import domain_polygon, site_fixed_dofs, site_law, site_operators


@dataclass
class Model:
    loaded: LoadedScene
    mesh: Mesh
    ops: Operators
    law: MaterialLaw
    backend: SolverBackend
    fixed: np.ndarray  # (2n,) bool
    compliance: np.ndarray  # (ns, ns)
    stress_scale: float  # Pa

    @property
    def scene(self):
        return self.loaded.scene

    @property
    def n_stress_nodes(self) -> int:
        return self.ops.n_stress_nodes

    def uniform(self, value: float) -> np.ndarray:
        return np.full(self.n_stress_nodes, float(value))

    def increment(self, rfc, rff, sigma0=None, dt=None, v0=None, sigma_guess=None) -> Increment:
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
        )


def stress_scale(mesh: Mesh, rho: float, g: float, cohesion: float, E: float) -> float:
    """A typical stress: the overburden of the domain, else the cohesion, else E/1000."""
    height = float(np.ptp(mesh.nodes[:, 1]))
    for s in (rho * g * height, cohesion, 1e-3 * E):
        if s > 0:
            return s
    return 1.0


def build_model(loaded: LoadedScene, mesh: Mesh | None = None) -> Model:
    scene = loaded.scene
    if mesh is None:
        mesh = triangulate_polygon(domain_polygon(scene), scene.mesh.max_area, scene.mesh.min_angle)
    law = site_law(loaded.plugin("material").instance(), scene, mesh)
    backend = loaded.plugin("solver").instance()
    m = scene.material
    D_inv = compliance(m.E, m.nu, law.n_components)
    ops = site_operators(scene, mesh, D_inv)
    S = stress_scale(mesh, m.rho, scene.gravity.g, law.cohesion, m.E)
    return Model(loaded, mesh, ops, law, backend, site_fixed_dofs(scene, mesh), D_inv, S)
