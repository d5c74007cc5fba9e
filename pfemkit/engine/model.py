"""A model: the mesh, operators, material and backend of a static problem, and its increments."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from pfemkit.engine.config import MeshConfig, ModelConfig
from pfemkit.engine.materials import Materials
from pfemkit.engine.site_conditions import domain_polygon, site_fixed_dofs, site_law, site_operators
from pfemkit.errors import NumericalFailure
from pfemkit.fem.adapt import constraint_edges
from pfemkit.fem.assembly import Operators
from pfemkit.fem.elasticity import compliance
from pfemkit.fem.fans import fan_lines
from pfemkit.fem.grading import Grading, graded_mesh, mesh_free_surface
from pfemkit.fem.mesh import Mesh, MeshError, triangulate_polygon
from pfemkit.fem.regions import element_materials, triangulate_regions
from pfemkit.plugin.contracts import Increment, IncrementResult, MaterialLaw, SolverBackend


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
    materials: Materials | None = None  # with [[regions]]: every material, and
    element_material: np.ndarray | None = None  # (m,) each element's index into it

    @property
    def n_stress_nodes(self) -> int:
        return self.ops.n_stress_nodes

    def uniform(self, value: float) -> np.ndarray:
        return np.full(self.n_stress_nodes, float(value))

    def increment(
        self,
        rfc: float | np.ndarray,
        rff: float | np.ndarray,
        sigma0: np.ndarray | None = None,
        dt: float | None = None,
        v0: np.ndarray | None = None,
        sigma_guess: np.ndarray | None = None,
        backend_state: dict[str, Any] | None = None,
    ) -> Increment:
        """The increment at these factors from `sigma0`, by default the unloaded stress (zero stress, or
        zero effective stress with water: `MaterialLaw.unloaded_stress`)."""
        return Increment(
            mesh=self.mesh,
            ops=self.ops,
            law=self.law,
            free=~self.fixed,
            rfc=np.broadcast_to(np.asarray(rfc, float), (self.n_stress_nodes,)).copy(),
            rff=np.broadcast_to(np.asarray(rff, float), (self.n_stress_nodes,)).copy(),
            sigma0=self.law.unloaded_stress(self.n_stress_nodes) if sigma0 is None else sigma0,
            load=self.ops.f,
            dt=dt,
            v0=v0,
            stress_scale=self.stress_scale,
            sigma_guess=sigma_guess,
            stress_weights=None if mesh_grading(self.config.mesh) is None else self.ops.stress_node_weights,
            backend_state={} if backend_state is None else dict(backend_state),
        )


def stress_scale(mesh: Mesh, rho: float, g: float, cohesion: float, E: float) -> float:
    """A typical stress: the overburden of the domain, else the cohesion, else E/1000."""
    height = float(np.ptp(mesh.nodes[:, 1]))
    for s in (rho * g * height, cohesion, 1e-3 * E):
        if s > 0:
            return s
    return 1.0


def build_model(
    config: ModelConfig,
    law: MaterialLaw,
    backend: SolverBackend,
    vertices: np.ndarray,
    mesh: Mesh | None = None,
    *,
    materials: Materials | None = None,
    regions: list | None = None,
    element_material: np.ndarray | None = None,
) -> Model:
    """The model of `config` on the domain `vertices` (n, 2): on `mesh` when given (a moved mesh of
    that domain), else on a new mesh of it that has a vertex at the ends of every surface load.

    With `materials` (several materials: `law` is then the first's) and `regions` (their polygons
    clipped to the domain, `fem.regions.clipped_regions`) the mesh follows the region edges and each
    element takes its region's material (or `element_material`, (m,), for a given mesh).
    """
    polygon = domain_polygon(vertices, config.loads)
    grading = mesh_grading(config.mesh)
    area = config.mesh.max_area if grading is None else grading.deep_area
    fans = load_fans(config, polygon) if mesh is None else []
    try:
        if materials is not None:
            if mesh is None:
                mesh, element_material = triangulate_regions(polygon, regions or [], area, config.mesh.min_angle, fans)
                if grading is not None:
                    mesh = _graded(
                        mesh, grading, config, lambda m: constraint_edges(m, element_materials(m, regions or []))
                    )
                    element_material = element_materials(mesh, regions or [])
            elif element_material is None:
                element_material = element_materials(mesh, regions or [])
            law = materials.law(element_material)
        elif mesh is None:
            if fans:  # the rays are segments of the graph, as region edges are
                mesh, _ = triangulate_regions(polygon, [], area, config.mesh.min_angle, fans)
            else:
                mesh = triangulate_polygon(polygon, area, config.mesh.min_angle)
            if grading is not None:
                mesh = _graded(mesh, grading, config, constraint_edges)
    except MeshError as exc:
        raise NumericalFailure(f"meshing: {exc}") from None
    m = config.material
    rho: float | np.ndarray  # one density, or one per element with regions
    rho_sat: float | np.ndarray | None
    if materials is None:
        D_inv, rho, rho_sat, E = compliance(m.E, m.nu, law.n_components), m.rho, m.rho_sat, m.E
    else:
        assert element_material is not None  # meshed with the regions or given with the mesh, above
        D_inv, rho, rho_sat = materials.elements(element_material)
        E = float(materials.E[0])
    ops = site_operators(config, mesh, D_inv, polygon, rho=rho, rho_sat=rho_sat)
    law = site_law(law, config, mesh, rho)
    S = stress_scale(mesh, float(np.max(rho)), config.gravity.g, law.cohesion, E)
    return Model(
        config, mesh, ops, law, backend, site_fixed_dofs(config, mesh), D_inv, S, polygon, materials, element_material
    )


def load_fans(config: ModelConfig, polygon: np.ndarray) -> list[np.ndarray]:
    """The rays of `mesh.fan_rays` at the end points of the surface loads (`fem.fans`), each
    `mesh.fan_radius` long (by default as long as the shortest load that ends at its point), and at
    most half the way to the next fan's point, so that no two fans cross."""
    rays = int(getattr(config.mesh, "fan_rays", 0) or 0)
    if rays == 0 or not config.loads:
        return []
    radius = getattr(config.mesh, "fan_radius", None)
    ends: dict[tuple[float, float], float] = {}
    for load in config.loads:
        length = float(np.hypot(load.to[0] - load.from_[0], load.to[1] - load.from_[1]))
        for x, y in (load.from_, load.to):
            point = (float(x), float(y))
            ends[point] = min(ends.get(point, np.inf), length)
    points = np.array(list(ends))
    lines: list[np.ndarray] = []
    for i, (point, length) in enumerate(ends.items()):
        apart = np.delete(np.linalg.norm(points - points[i], axis=1), i)
        r = float(radius) if radius is not None else length
        if apart.size:
            r = min(r, 0.5 * float(apart.min()))
        lines += fan_lines(polygon, point, rays, r)
    return lines


def mesh_grading(mesh: MeshConfig) -> Grading | None:
    """The scene's mesh grading (`[mesh.grading]`), None for a uniform mesh of max_area."""
    g = getattr(mesh, "grading", None)
    if g is None:
        return None
    return Grading(surface_area=mesh.max_area, depth=g.depth, transition=g.transition, deep_area=g.deep_area)


def _graded(mesh: Mesh, grading: Grading, config: ModelConfig, kept_edges: Callable[[Mesh], np.ndarray]) -> Mesh:
    """The mesh of deep_area refined towards its free surface, the boundary not held by the supports."""
    surface = mesh_free_surface(mesh, site_fixed_dofs(config, mesh))
    return graded_mesh(mesh, grading, surface, kept_edges, config.mesh.min_angle)


def material_arrays(
    model: Model, element_material: np.ndarray | None = None
) -> tuple[np.ndarray, float | np.ndarray, float | np.ndarray | None]:
    """(compliance, density, saturated density) of the model's elements: (ns, ns) and scalars for one
    material, (m, ns, ns) and (m,) arrays per element with regions (`element_material`: the current
    mesh's, default the model's)."""
    if model.materials is None:
        m = model.config.material
        return model.compliance, m.rho, m.rho_sat
    if element_material is None:
        element_material = model.element_material
    assert element_material is not None  # a model with materials has its elements' (build_model)
    return model.materials.elements(element_material)


def densities(model: Model, element_material: np.ndarray | None = None) -> float | np.ndarray:
    """The elements' bulk densities, kg/m³: one for one material, (m,) with regions (`element_material`:
    the current mesh's, default the model's)."""
    return material_arrays(model, element_material)[1]


def on_mesh(
    model: Model,
    mesh: Mesh,
    ops: Operators,
    element_material: np.ndarray | None,
    reference: np.ndarray | None = None,
) -> Model:
    """The model on another mesh of the same body (a PFEM step): the law at that mesh's stress nodes
    (`reference`: where their soil started, default where they are) on its pore pressure and, with
    regions, the law and the compliance of the elements' materials; the fixed dofs and the stress
    scale are the caller's."""
    if model.materials is None:
        law = site_law(model.law, model.config, mesh, densities(model), reference)
        return replace(model, mesh=mesh, ops=ops, law=law)
    assert element_material is not None  # with materials the caller passes the new mesh's
    law = site_law(
        model.materials.law(element_material), model.config, mesh, densities(model, element_material), reference
    )
    return replace(
        model,
        mesh=mesh,
        ops=ops,
        law=law,
        compliance=model.materials.compliance(element_material),
        element_material=element_material,
    )


def finite_answer(res: IncrementResult) -> bool:
    """Whether `res` has a stress and a displacement, both finite."""
    return (
        res.sigma is not None
        and res.du is not None
        and bool(np.all(np.isfinite(res.sigma)))
        and bool(np.all(np.isfinite(res.du)))
    )


def checked_answer(res: IncrementResult, what: str) -> IncrementResult:
    """`res` if it is a finite answer that meets the backend's own criterion, else a NumericalFailure
    naming `what` and what the backend said."""
    if not finite_answer(res):
        detail = res.info.get("detail", res.status)
        raise NumericalFailure(f"{what}: the solver returned no usable answer ({detail})")
    if not res.certified:
        # what follows would be built on it: stop, saying what the backend tried
        raise NumericalFailure(
            f"{what}: the solver's answer misses its own criterion: "
            f"{res.certificate or res.info.get('detail', res.status)}"
        )
    return res
