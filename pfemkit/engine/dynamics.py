"""The PFEM time loop: gravity balance, then implicit dynamic steps until the slide stops.

One step (seed Fig. 1, formulation notes §1 and §5), from a complete `RunState`:

1. assemble the operators on the current mesh, boundary conditions from the bounds of
   the *initial* mesh (the lateral walls and the base stay where they were);
2. reduction factors from the weakening law at the end of the step, t + Δt (backward
   Euler evaluates the material there), and the PEEQ reached so far;
3. solve the dynamic increment (backward Euler with inertia) for σ and Δu, v = Δu/Δt;
4. PEEQ += equivalent plastic strain of ε(Δu) − D⁻¹Δσ at the stress nodes;
5. move the particles (corner nodes) by Δu (updated Lagrangian), stopping those that would
   cross a side wall or the base on it (`contained`), and put the mid-side nodes
   halfway between them: the element is straight-sided (assembly and mapping use only the
   corners), so a mid-side node moved by its own Δu would only misplace it; the P2
   displacement and velocity at every node, mid-side ones included, are kept and mapped;
6. every `remesh.every` steps: remesh the particles, map velocity and displacement (P2
   nodal fields) and stress and PEEQ (stress-node fields), drop nodes left without an
   element (detached particles), and return mapped stresses that left the yield set
   onto it with the material's `project` at the factors of the new state.

The run stops when the mean speed of the moving particles falls below
`time.stop_velocity` (after at least one step, and not before the weakening law's
`changes_until()`, e.g. the end of a ramp) or when t reaches `time.t_end`.
Nothing here is random and nothing outside the `RunState` carries over between steps,
so a run resumed from a checkpoint repeats the uninterrupted one exactly. Outputs
observe the loop through the (state, record) pairs that `run` yields.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from pfemkit.engine import physical_guards as guards
from pfemkit.engine.config import RunConfig, SiteConfig, TimeConfig
from pfemkit.engine.effective_stress import skeleton_stress, total_stress
from pfemkit.engine.initial_state import initial_stress
from pfemkit.engine.model import (
    Model,
    checked_answer,
    densities,
    finite_answer,
    material_arrays,
    mesh_grading,
    on_mesh,
)
from pfemkit.engine.particle_materials import carried, initial_masks, remeshed_materials
from pfemkit.engine.site_conditions import site_fixed_dofs, site_law, site_operators
from pfemkit.engine.state import RunState, max_displacement, mean_displacement, mean_velocity
from pfemkit.errors import NumericalFailure, SceneError
from pfemkit.fem.assembly import Operators
from pfemkit.fem.boundary import default_fixed_dofs
from pfemkit.fem.element import geometry
from pfemkit.fem.fields import equivalent_strain, plastic_strain
from pfemkit.fem.grading import Grading
from pfemkit.fem.mesh import Mesh, compact, straight_sided
from pfemkit.fem.straightening import area_preserving_corners
from pfemkit.plugin.contracts import IncrementResult, Mapper, MaterialLaw, Remesher, WeakeningLaw

# A mapped stress counts as outside the yield set when its violation exceeds both this
# (relative to the stress scale) and the largest violation of the solver's own answer in
# that step: the conic solver's stresses sit on the surface to about 1e-8, but a
# non-associated answer (Krabbenhoft's frozen-stress cone) misses the true yield surface
# by up to its iteration tolerance and more near the apex. Interpolating inside an old
# element cannot exceed the old nodes' largest violation (the yield function is convex),
# so what is corrected is what mapping created: extrapolation and changed factors.
PROJECT_TOL = 1e-6


class Factors(Protocol):
    """factors(t, peeq, material=None) -> (rfc, rff) per stress node (`weakening`)."""

    def __call__(
        self, t: float, peeq: np.ndarray, material: MaterialLaw | None = None
    ) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass
class Loop:
    """What the steps of one run share: settings and plugins (no state)."""

    config: RunConfig
    model: Model  # law, backend and compliance; its mesh is replaced at every step
    factors: Factors
    remesher: Remesher | None
    mapper: Mapper | None
    weakening_name: str
    initial_polygon: np.ndarray  # (n, 2) m, the domain the run started from
    hold_until: float = 0.0  # s: the weakening law still changes the factors before this time

    @property
    def time(self) -> TimeConfig:
        assert self.config.time is not None  # make_loop refuses a config without one
        return self.config.time

    @property
    def element_size(self) -> float | Grading:
        """The remesher's element size, kept at every remesh: the scene's maximum triangle area (m²), or
        its grading below the free surface (`[mesh.grading]`)."""
        grading = mesh_grading(self.config.mesh)
        return self.config.mesh.max_area if grading is None else grading


def weakening(plugin: WeakeningLaw, config: RunConfig, law: MaterialLaw) -> tuple[Factors, float]:
    """factors(t, peeq) -> (rfc, rff) per stress node from the weakening law at the scene's
    `[reduction]` factors, and the time until which its factors change (no velocity stop before it)."""
    red = config.reduction
    try:
        plugin.bind(law)
    except (ValueError, AttributeError, TypeError) as exc:
        raise SceneError(
            f"weakening.law: {plugin.name!r} cannot be used with material {law.name!r} ({exc})", key="weakening.law"
        ) from None
    bound = [law]

    def factors(t: float, peeq: np.ndarray, material: MaterialLaw | None = None) -> tuple[np.ndarray, np.ndarray]:
        # a model with regions has a law per mesh: the weakening law is bound to the current one
        if material is not None and material is not bound[0]:
            plugin.bind(material)
            bound[0] = material
        n = peeq.shape[0]
        rfc, rff = plugin.factors(t, peeq, red.rfc, red.rff)
        return (
            np.broadcast_to(np.asarray(rfc, float), (n,)).copy(),
            np.broadcast_to(np.asarray(rff, float), (n,)).copy(),
        )

    return factors, float(plugin.changes_until())


def make_loop(
    config: RunConfig,
    model: Model,
    weakening_law: WeakeningLaw,
    initial_polygon: np.ndarray,
    remesher: Remesher | None = None,
    mapper: Mapper | None = None,
) -> Loop:
    """A run of `model` weakened by `weakening_law`; without a remesher the connectivity is kept."""
    if config.time is None:
        raise SceneError("a dynamic run needs a [time] section (dt, t_end, stop_velocity)", key="time")
    factors, hold = weakening(weakening_law, config, model.law)
    return Loop(
        config, model, factors, remesher, mapper, weakening_law.name, np.asarray(initial_polygon, dtype=float), hold
    )


def fixed_dofs(mesh: Mesh, bounds: np.ndarray, config: SiteConfig | None = None) -> np.ndarray:
    """Fixed dofs at the walls and base of the initial mesh, by the scene's `[boundary]` (default: the contract's)."""
    if config is None:
        return default_fixed_dofs(mesh, x_bounds=(float(bounds[0]), float(bounds[1])), y_min=float(bounds[2]))
    return site_fixed_dofs(config, mesh, bounds)


def reference_points(mesh: Mesh, displacement: np.ndarray) -> np.ndarray:
    """Where the soil at each stress node started (m·3, 2), m: its corner particle less its displacement."""
    k = mesh.n_corners
    return (mesh.nodes[:k] - displacement[:k])[mesh.corner_triangles].reshape(-1, 2)


def operators(loop: Loop, mesh: Mesh, step: int, state: RunState | None = None) -> Operators:
    """Operators on the current mesh with the whole external load (`site_conditions.site_operators`):
    the walls are those of the initial mesh, and surface loads stay on the particles that started
    on their stretch (where a particle started: its position less its displacement)."""
    bounds = initial = element_material = None
    if state is not None:
        bounds = state.bounds
        initial = mesh.nodes[: mesh.n_corners] - state.displacement[: mesh.n_corners]
        element_material = state.element_material
    compliance, rho, rho_sat = material_arrays(loop.model, element_material)
    try:
        return site_operators(loop.config, mesh, compliance, loop.model.polygon, bounds, initial, rho, rho_sat)
    except ValueError as exc:
        hint = "" if loop.remesher is not None else " (remeshing is off: enable it or use a smaller time.dt)"
        raise NumericalFailure(f"step {step}: the moved mesh is tangled: {exc}{hint}") from None


def gravity_balance(loop: Loop) -> tuple[RunState, dict]:
    """Step 0: the stress the run starts from (`initial_state.initial_stress`: the static stresses
    under gravity at the unreduced strength, from zero stress, as for a strength-reduction search);
    the record's `initial_state` says which."""
    model = loop.model
    t0 = time.perf_counter()
    init = initial_stress(model)
    solve_s = time.perf_counter() - t0
    if init.sigma is None:
        raise NumericalFailure(
            "gravity balance: the static problem at the unreduced strength (rfc = rff = 1) "
            "has no solution: the slope does not stand under its own weight, so there is no "
            f"initial state to weaken ({init.how})"
        )
    mesh = model.mesh
    n = mesh.n_nodes
    x, y = mesh.nodes[:, 0], mesh.nodes[:, 1]
    state = RunState(
        mesh=mesh,
        sigma=init.sigma,
        velocity=np.zeros((n, 2)),
        displacement=np.zeros((n, 2)),
        peeq=np.zeros(model.n_stress_nodes),
        t=0.0,
        step=0,
        initial_polygon=loop.initial_polygon.copy(),
        bounds=np.array([x.min(), x.max(), y.min()]),
        area_initial=mesh.area(),
        stress_scale=float(model.stress_scale),
        area_weighted=mesh_grading(loop.config.mesh) is not None,
        unconverged=0,
        remeshed_at=mesh.nodes[: mesh.n_corners].copy(),  # the initial mesh is fresh
        backend_state=dict(init.backend_state),
        **_initial_materials(model),
    )
    record = _record(state, init.balance, {"solve_s": solve_s}, detached=0, projected=0)
    f = model.law.yield_function(init.sigma, np.ones(state.peeq.size), np.ones(state.peeq.size))
    record["yield_violation"] = max(float(np.max(f)), 0.0) / state.stress_scale
    record["substeps"] = 0  # not a step
    record["wall_s"] = time.perf_counter() - t0
    record["initial_state"] = init.how
    return state, record


def _initial_materials(model: Model) -> dict:
    if model.materials is None:
        return {}
    em = model.element_material
    assert em is not None  # a model with materials has its elements' (build_model)
    return {
        "material": initial_masks(model.mesh.corner_triangles, em, model.mesh.n_corners),
        "element_material": np.asarray(em, dtype=np.int64).copy(),
    }


def _record(state: RunState, res: IncrementResult, times: dict, detached: int, projected: int) -> dict:
    return {
        "t": state.t,
        "step": state.step,
        "mean_velocity": mean_velocity(state),
        "D": mean_displacement(state),
        "max_displacement": max_displacement(state),
        "area": state.mesh.area(),
        "solver_iterations": int(res.iterations),
        "nonassociated_iterations": int(res.info.get("nonassociated_iterations", 0)),
        "converged": res.status == "solved",
        "assembly_s": times.get("assembly_s", 0.0),
        "solve_s": times.get("solve_s", 0.0),
        "remesh_s": times.get("remesh_s", 0.0),
        "map_s": times.get("map_s", 0.0),
        "n_triangles": state.mesh.n_triangles,
        "detached": detached,
        "projected": projected,
        # particles below the fixed base: only possible when a remesh removed the elements on it
        "below_base": int(
            np.count_nonzero(
                state.particles[:, 1] < state.bounds[2] - 1e-9 * max(float(np.ptp(state.initial_polygon[:, 0])), 1.0)
            )
        ),
    }


def contained(points: np.ndarray, bounds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Particles kept inside the walls and above the base of the initial mesh, (xmin, xmax, ymin):
    the sides carry no horizontal displacement at any height, so a slide that reaches one piles
    up against it instead of flowing past the end of the section and falling below the base, which
    tangles the elements around them (docs/pfem.md, Area conservation).
    Returns the points and the (n, 2) mask of the components a wall or the base stopped."""
    lo = np.array([bounds[0], bounds[2]])
    hi = np.array([bounds[1], np.inf])
    kept = np.clip(points, lo, hi)
    return kept, kept != points


def remesh(
    loop: Loop, mesh: Mesh, fixed: np.ndarray, fields: dict, t: float, tolerance: float
) -> tuple[Mesh, dict, int, int, dict[str, float]]:
    """New mesh of the particles with the fields mapped onto it; returns (mesh, fields, detached, projected, times)."""
    t0 = time.perf_counter()
    # called for a loop with a remesher (advance), which build_loop gives a mapper with
    assert loop.remesher is not None and loop.mapper is not None
    result = loop.remesher.remesh(mesh.nodes[: mesh.n_corners], mesh, loop.element_size, fixed)
    new = result.mesh
    t1 = time.perf_counter()
    mp = loop.mapper
    velocity = mp.map_nodal(mesh, new, fields["velocity"])
    displacement = mp.map_nodal(mesh, new, fields["displacement"])
    k = mesh.n_corners
    if new.n_corners >= k and np.array_equal(new.nodes[:k], mesh.nodes[:k]):
        # the particles are the old corners: they carry their own values, not interpolated ones
        velocity[:k] = fields["velocity"][:k]
        displacement[:k] = fields["displacement"][:k]
    sigma = mp.map_stress_nodes(mesh, new, fields["sigma"])  # the skeleton's, σ + p·m (`skeleton_stress`)
    # linear extrapolation can undershoot; an accumulated plastic strain is never negative
    peeq = np.maximum(mp.map_stress_nodes(mesh, new, fields["peeq"]), 0.0)
    new, keep = compact(new)
    velocity, displacement = velocity[keep], displacement[keep]
    out = {"material": fields["material"], "element_material": fields["element_material"]}
    law = loop.model.law
    if loop.model.materials is not None:
        masks = carried(mesh.nodes[: mesh.n_corners], fields["material"], result.mesh.nodes[: result.mesh.n_corners])
        masks = masks[keep[keep < result.mesh.n_corners]]
        em = remeshed_materials(
            mesh.nodes,
            mesh.corner_triangles,
            fields["element_material"],
            new.nodes,
            new.corner_triangles,
            masks,
            len(loop.model.materials.laws),
        )
        law = loop.model.materials.law(em)
        out = {"material": masks, "element_material": em}
    # the law where the new stress nodes' soil started, on the pore pressure where they are
    rho = densities(loop.model, out["element_material"])
    law = site_law(law, loop.config, new, rho, reference_points(new, displacement))
    sigma = total_stress(sigma, law)
    rfc, rff = loop.factors(t, peeq, law)
    outside = law.yield_function(sigma, rfc, rff) > tolerance
    if np.any(outside):
        sigma = law.project(sigma, rfc, rff, where=outside)
    t2 = time.perf_counter()
    out.update({"velocity": velocity, "displacement": displacement, "sigma": sigma, "peeq": peeq})
    return new, out, int(len(result.detached)), int(np.count_nonzero(outside)), {"remesh_s": t1 - t0, "map_s": t2 - t1}


def second_order_area_change(mesh: Mesh, du_corners: np.ndarray) -> float:
    """Σ_e A_e det ∇Δu_e of the straight-sided update (Δu linear between the corners, m²).

    A triangle moved by x + Δu has the area A·det(I + ∇Δu) = A (1 + tr ∇Δu + det ∇Δu): the
    trace is the volumetric strain the solution carries, the determinant is what the finite
    update adds beyond it. It vanishes as Δt², so it measures the time-discretization error of
    the move, and most of the area a fast slide loses (docs/benchmarks-dynamic.md, Domain area).
    """
    t = mesh.corner_triangles
    area, grad = geometry(mesh.nodes[t])  # grad[e, k, j] = dL_k/dx_j
    G = np.einsum("mki,mkj->mij", du_corners[t], grad)  # (∇Δu)_ij
    return float(np.sum(area * (G[:, 0, 0] * G[:, 1, 1] - G[:, 0, 1] * G[:, 1, 0])))


def remesh_due(loop: Loop, s: RunState, corners: np.ndarray) -> bool:
    """Whether a scheduled remesh is needed: some particle moved more than `remesh.min_motion` of the
    element size since the last remesh (always, when that position is unknown or the mesh changed)."""
    frac = loop.config.remesh.min_motion
    if frac <= 0 or s.remeshed_at.shape != corners.shape:
        return True
    moved = float(np.max(np.linalg.norm(corners - s.remeshed_at, axis=1))) if corners.size else 0.0
    return moved > frac * np.sqrt(loop.config.mesh.max_area)


_SUMMED = (
    "solver_iterations",
    "nonassociated_iterations",
    "assembly_s",
    "solve_s",
    "remesh_s",
    "map_s",
    "detached",
    "projected",
    "substeps",
)


def advance(loop: Loop, s: RunState) -> tuple[RunState, dict]:
    """One dynamic step of `time.dt` from a complete state to the next one (the input is not modified).

    A step whose second-order area change (`second_order_area_change`) exceeds
    `time.split_area_change` of the domain, or whose answer misses the backend's criterion with
    finite numbers (a non-associated iteration that does not settle at this dt), is redone as two
    half steps (recursively, at most `time.max_splits` halvings); the record then sums the work of
    every attempt, the rejected ones included, and `substeps` says how many steps made it.
    """
    tw = time.perf_counter()
    new, record = _advance(loop, s, loop.time.dt, 0)
    record["wall_s"] = time.perf_counter() - tw
    return new, record


def _advance(loop: Loop, s: RunState, dt: float, depth: int) -> tuple[RunState, dict]:
    tw = time.perf_counter()
    step = s.step + 1
    ops = operators(loop, s.mesh, step, s)
    fixed = fixed_dofs(s.mesh, s.bounds, loop.config)
    times = {"assembly_s": time.perf_counter() - tw}
    t_new = s.t + dt
    em = s.element_material if loop.model.materials is not None else None
    model = replace(
        on_mesh(loop.model, s.mesh, ops, em, reference_points(s.mesh, s.displacement)),
        fixed=fixed,
        stress_scale=s.stress_scale,
    )
    rfc, rff = loop.factors(t_new, s.peeq, model.law)
    t0 = time.perf_counter()
    res = model.backend.solve(
        model.increment(rfc, rff, sigma0=s.sigma, dt=dt, v0=s.velocity.ravel(), backend_state=s.backend_state)
    )
    times["solve_s"] = time.perf_counter() - t0
    tm = loop.time
    if not res.certified and depth < tm.max_splits and finite_answer(res):
        # the non-associated iteration did not settle at this dt (a fast slide): two half steps, whose
        # increments are smaller and better posed, instead of stopping the run
        return _split(loop, s, dt, depth, tw, times, res)
    what = f"step {step} (t = {t_new:g} s)" + (f", dt = {dt:g} s after {depth} halvings" if depth else "")
    res = checked_answer(res, what)
    assert res.sigma is not None and res.du is not None  # checked_answer
    du = res.du.reshape(-1, 2)
    peeq = s.peeq + equivalent_strain(plastic_strain(ops, res.du, res.sigma - s.sigma, model.compliance))
    k = s.mesh.n_corners
    if tm.preserve_boundary_area:
        free = np.logical_not(fixed.reshape(-1, 2)[:k].any(axis=1))  # corners with no fixed dof
        moved_corners = area_preserving_corners(s.mesh, s.mesh.nodes + du, free)
    else:
        moved_corners = s.mesh.nodes[:k] + du[:k]
    corners, stopped = contained(moved_corners, s.bounds)
    guards.check_jump(step, t_new, corners - s.mesh.nodes[:k], guards.domain_extent(s), tm.max_step_displacement)
    if tm.split_area_change > 0 and depth < tm.max_splits:
        added = abs(second_order_area_change(s.mesh, corners - s.mesh.nodes[:k])) / s.mesh.area()
        if added > tm.split_area_change:
            return _split(loop, s, dt, depth, tw, times, res)
    mesh = straight_sided(s.mesh, corners)
    # the particles carry their effective stress through the water table, which stays in space: the
    # total stress of the moved (and remeshed) mesh is that less the pore pressure where they are now
    skeleton = skeleton_stress(res.sigma, model.law)
    moved, velocity = du.copy(), du / dt
    moved[:k] = corners - s.mesh.nodes[:k]  # a particle's displacement is where it went
    velocity[:k][stopped] = 0.0
    fields = {
        "velocity": velocity,
        "displacement": s.displacement + moved,
        "sigma": skeleton,
        "peeq": peeq,
        "material": s.material,
        "element_material": s.element_material,
    }
    violation = max(float(np.max(model.law.yield_function(res.sigma, rfc, rff))), 0.0)
    detached = projected = 0
    remeshed_at = s.remeshed_at
    after = "the solve"
    if loop.remesher is not None and step % loop.config.remesh.every == 0 and remesh_due(loop, s, corners):
        tolerance = max(PROJECT_TOL * s.stress_scale, violation)
        mesh, fields, detached, projected, rt = remesh(loop, mesh, fixed, fields, t_new, tolerance)
        times.update(rt)
        remeshed_at = mesh.nodes[: mesh.n_corners].copy()
        after = "the remesh and mapping"
    else:
        rho = densities(loop.model, s.element_material)
        fields["sigma"] = total_stress(fields["sigma"], site_law(model.law, loop.config, mesh, rho))
    new = replace(
        s,
        mesh=mesh,
        sigma=fields["sigma"],
        velocity=fields["velocity"],
        displacement=fields["displacement"],
        peeq=fields["peeq"],
        material=fields["material"],
        element_material=fields["element_material"],
        t=t_new,
        step=step,
        detached=s.detached + detached,
        projected=s.projected + projected,
        unconverged=s.unconverged + int(res.status != "solved"),
        stop_reason="",
        remeshed_at=remeshed_at,
        backend_state=dict(res.backend_state),
    )
    guards.check_finite(new, after)
    guards.check_area(new, tm.max_area_change, model.law, rfc)
    mv = mean_velocity(new)
    if mv > new.peak_mean_velocity:
        new = replace(new, peak_mean_velocity=mv, t_peak=t_new)
    record = _record(new, res, times, detached, projected)
    record["yield_violation"] = violation / s.stress_scale
    record["substeps"] = 1
    record["wall_s"] = time.perf_counter() - tw
    return new, record


def _split(
    loop: Loop, s: RunState, dt: float, depth: int, tw: float, times: dict, rejected: IncrementResult
) -> tuple[RunState, dict]:
    """The step from `s` redone as two half steps; the record sums the work of both and of the rejected
    attempt (`rejected`, with its assembly and solve `times`)."""
    half, first = _advance(loop, s, 0.5 * dt, depth + 1)
    new, second = _advance(loop, replace(half, step=s.step), 0.5 * dt, depth + 1)
    record = dict(second)
    for key in _SUMMED:
        record[key] = first[key] + second[key]
    record["assembly_s"] += times["assembly_s"]  # the rejected attempt
    record["solve_s"] += times["solve_s"]
    record["solver_iterations"] += int(rejected.iterations)
    record["nonassociated_iterations"] += int(rejected.info.get("nonassociated_iterations", 0))
    record["converged"] = bool(first["converged"] and second["converged"])
    record["yield_violation"] = max(first["yield_violation"], second["yield_violation"])
    record["wall_s"] = time.perf_counter() - tw
    return new, record


def stop_reason(loop: Loop, state: RunState, steps_taken: int) -> str:
    if steps_taken >= 1 and state.t >= loop.hold_until and mean_velocity(state) < loop.time.stop_velocity:
        return "velocity"
    if state.t >= loop.time.t_end - 1e-9 * loop.time.dt:
        return "t_end"
    return ""


def run(loop: Loop, state: RunState) -> Iterator[tuple[RunState, dict]]:
    """Steps from `state` until a stop criterion; yields every new (state, record).

    The velocity criterion is checked only after a step of this call, so a run resumed
    from a state at rest (say, with new reduction factors) moves on.
    """
    if stop_reason(loop, state, 0):
        return
    taken = 0
    while True:
        state, record = advance(loop, state)
        taken += 1
        reason = stop_reason(loop, state, taken)
        if reason:
            state = replace(state, stop_reason=reason)
        yield state, record
        if reason:
            return
