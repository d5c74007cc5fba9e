"""What a scene's site adds to a mesh: groundwater, surface loads, seismic force and boundary conditions.

One place that turns `[water]`, `[[loads]]`, `[seismic]`, `[boundary]` and `material.rho_sat`
into the arrays the kernel uses, for the first mesh of a static analysis and for every mesh of
a dynamic run alike (the phreatic line stays fixed in space, so p, the density and the free
water load are evaluated where the mesh is now; loads follow the particles they were put on).
A scene without these sections gets exactly the operators, law and dofs it got before.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from pfemkit.engine.config import LoadConfig, SiteConfig
from pfemkit.engine.effective_stress import EffectiveStress, with_pore_pressure
from pfemkit.fem.assembly import Operators, assemble
from pfemkit.fem.boundary import fixed_dofs
from pfemkit.fem.loads import polygon_with_points, seismic_direction, seismic_load, surface_facing, surface_load
from pfemkit.fem.mesh import Mesh
from pfemkit.fem.pore_pressure import element_density, free_water_load, pore_pressure, ratio_pore_pressure
from pfemkit.plugin.contracts import MaterialLaw


def domain_polygon(vertices: np.ndarray, loads: Sequence[LoadConfig]) -> np.ndarray:
    """The domain polygon with the end points of every surface load as vertices (so that the mesh
    has nodes there and a load covers whole element edges)."""
    points = [p for load in loads for p in (load.from_, load.to)]
    return polygon_with_points(vertices, points) if points else np.asarray(vertices, dtype=float)


def bounds_of(mesh: Mesh) -> np.ndarray:
    x, y = mesh.nodes[:, 0], mesh.nodes[:, 1]
    return np.array([x.min(), x.max(), y.min()])


def corner_pore_pressure(scene: SiteConfig, mesh: Mesh, rho: float | np.ndarray) -> np.ndarray | None:
    """p (Pa) at every corner node (n_corners,), or None without `[water]`; `rho` (kg/m³, one or one
    per element): the densities the overburden of `water.ru` weighs (unused with a phreatic line)."""
    w = scene.water
    if w is None:
        return None
    if w.ru is not None:
        return ratio_pore_pressure(mesh, w.ru, rho, scene.gravity.g)
    assert w.phreatic is not None  # one of the two (WaterSection)
    return pore_pressure(mesh.nodes[: mesh.n_corners], np.asarray(w.phreatic, float), w.rho_w, scene.gravity.g)


def stress_node_pore_pressure(scene: SiteConfig, mesh: Mesh, rho: float | np.ndarray) -> np.ndarray | None:
    """p (Pa) at every stress node (element corners), or None without `[water]` (`rho`: as
    `corner_pore_pressure`)."""
    p = corner_pore_pressure(scene, mesh, rho)
    return None if p is None else p[mesh.corner_triangles].ravel()


def node_pore_pressure(scene: SiteConfig, mesh: Mesh, rho: float | np.ndarray) -> np.ndarray | None:
    """p (Pa) at every mesh node (for output; a mid-side node has the mean of its edge's corners with
    `water.ru`), or None without `[water]`."""
    w = scene.water
    if w is None:
        return None
    if w.phreatic is not None:
        return pore_pressure(mesh.nodes, np.asarray(w.phreatic, float), w.rho_w, scene.gravity.g)
    corner = corner_pore_pressure(scene, mesh, rho)
    assert corner is not None
    out = np.zeros(mesh.nodes.shape[0])
    out[: mesh.n_corners] = corner
    t = mesh.triangles
    for mid, (i, j) in zip(range(3, 6), ((0, 1), (1, 2), (2, 0))):
        out[t[:, mid]] = 0.5 * (corner[t[:, i]] + corner[t[:, j]])
    return out


def site_law(
    law: MaterialLaw, scene: SiteConfig, mesh: Mesh, rho: float | np.ndarray, reference: np.ndarray | None = None
) -> MaterialLaw:
    """The material at this mesh's stress nodes (`MaterialLaw.at_points`: where their soil started,
    `reference` (m·3, 2) m, default where they are) on effective stress with the mesh's pore pressure
    (the plain law without water); `rho`: the elements' densities (kg/m³), which `water.ru`'s
    overburden weighs."""
    base = law.inner if isinstance(law, EffectiveStress) else law
    base = base.at_points(mesh.stress_node_coordinates() if reference is None else reference)
    return with_pore_pressure(base, stress_node_pore_pressure(scene, mesh, rho))


def seismic_towards(scene: SiteConfig, mesh: Mesh) -> str | None:
    """Where `[seismic] kh` pushes the slope ("out of the slope", "into the slope", or across a surface
    facing both ways), None without kh: kh acts along +x whichever way the slope faces."""
    return seismic_direction(scene.seismic.kh, surface_facing(mesh, bounds_of(mesh)))


def site_fixed_dofs(scene: SiteConfig, mesh: Mesh, bounds: np.ndarray | None = None) -> np.ndarray:
    b = bounds_of(mesh) if bounds is None else bounds
    return fixed_dofs(
        mesh, scene.boundary.sides, scene.boundary.base, x_bounds=(float(b[0]), float(b[1])), y_min=float(b[2])
    )


def site_operators(
    scene: SiteConfig,
    mesh: Mesh,
    compliance: np.ndarray,
    polygon: np.ndarray,
    bounds: np.ndarray | None = None,
    initial_corners: np.ndarray | None = None,
    rho: float | np.ndarray | None = None,
    rho_sat: float | np.ndarray | None = None,
) -> Operators:
    """`assemble` with the per-element density, and `f` the whole external load: gravity, the seismic
    body force, the surface loads and the free water on the submerged surface (N).
    `polygon`: the domain (`domain_polygon`), along whose boundary the loads' stretches run;
    `bounds` (x_min, x_max, y_min): where the walls and base are (default: the mesh's extent);
    `initial_corners`: the particles' positions at t = 0 (default: where they are); `rho`, `rho_sat`
    (kg/m³, scalars or per element): the densities above and below the phreatic line (default:
    `[material]`'s)."""
    w = scene.water
    phreatic = None if w is None or w.phreatic is None else np.asarray(w.phreatic, float)
    m = scene.material
    g = scene.gravity.g
    rho = element_density(mesh, m.rho if rho is None else rho, m.rho_sat if rho is None else rho_sat, phreatic)
    ops = assemble(mesh, compliance, rho, g)
    f = ops.f.copy()
    s = scene.seismic
    if s.kh != 0.0 or s.kv != 0.0:
        f += seismic_load(ops.f, s.kh, s.kv)
    for load in scene.loads:
        f += surface_load(mesh, load, polygon, initial_corners)
    if w is not None and phreatic is not None:
        f += free_water_load(mesh, phreatic, w.rho_w, g, bounds_of(mesh) if bounds is None else bounds)
    return replace(ops, f=f)
