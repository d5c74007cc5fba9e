"""A model: the mesh, operators, material and backend a scene assembles, and its increments."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .assembly import Operators, assemble
from .boundary import default_fixed_dofs
from .contracts import Increment, MaterialLaw, SolverBackend
from .elasticity import compliance
from .materials import Materials, build_materials
from .mesh import Mesh, triangulate_polygon
from .regions import clipped_regions, element_materials, triangulate_regions
from .scene import LoadedScene


@dataclass
class Model:
    loaded: LoadedScene
    mesh: Mesh
    ops: Operators
    law: MaterialLaw
    backend: SolverBackend
    fixed: np.ndarray  # (2n,) bool
    compliance: np.ndarray  # (ns, ns), or (m, ns, ns) per element with regions
    stress_scale: float  # Pa
    materials: Materials | None = None  # with [[regions]]: every material, and
    element_material: np.ndarray | None = None  # (m,) each element's index into it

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
    if scene.regions:
        return _regions_model(loaded, mesh)
    if mesh is None:
        mesh = triangulate_polygon(scene.geometry.vertices(), scene.mesh.max_area, scene.mesh.min_angle)
    law = loaded.plugin("material").instance()
    backend = loaded.plugin("solver").instance()
    m = scene.material
    D_inv = compliance(m.E, m.nu, law.n_components)
    ops = assemble(mesh, D_inv, m.rho, scene.gravity.g)
    S = stress_scale(mesh, m.rho, scene.gravity.g, law.cohesion, m.E)
    return Model(loaded, mesh, ops, law, backend, default_fixed_dofs(mesh), D_inv, S)


def _regions_model(loaded: LoadedScene, mesh: Mesh | None, element_material: np.ndarray | None = None) -> Model:
    """A model of several materials: the mesh follows the region edges, each element its material."""
    scene = loaded.scene
    materials = build_materials(loaded)
    if mesh is None or element_material is None:
        domain = scene.geometry.vertices()
        clipped = clipped_regions(domain, scene.regions, loaded.file)
        if mesh is None:
            mesh, element_material = triangulate_regions(domain, clipped, scene.mesh.max_area, scene.mesh.min_angle)
        else:
            element_material = element_materials(mesh, clipped)
    backend = loaded.plugin("solver").instance()
    law = materials.law(element_material)
    D_inv = materials.compliance(element_material)
    rho = materials.density(element_material)
    ops = assemble(mesh, D_inv, rho, scene.gravity.g)
    S = stress_scale(mesh, float(np.max(rho)), scene.gravity.g, law.cohesion, float(materials.E[0]))
    return Model(loaded, mesh, ops, law, backend, default_fixed_dofs(mesh), D_inv, S, materials, element_material)


def on_mesh(model: Model, mesh: Mesh, ops: Operators, element_material: np.ndarray | None) -> Model:
    """The model on another mesh of the same body (a PFEM step): with regions, the law and the
    compliance follow the elements' materials; the fixed dofs and stress scale are the caller's."""
    if model.materials is None:
        return replace(model, mesh=mesh, ops=ops)
    return replace(model, mesh=mesh, ops=ops, law=model.materials.law(element_material),
                   compliance=model.materials.compliance(element_material), element_material=element_material)
