"""The state of a dynamic run as plain arrays: everything the next step depends on.

A `RunState` is complete by construction: the time loop reads nothing else from the
previous step, so a checkpoint of it (plus the scene) resumes a run exactly. Operators,
boundary conditions and reduction factors are *derived* from it (assembly on the current
mesh, the fixed bounds, the weakening law at t and PEEQ) and are not stored.

Statistics follow the seed on the particles (the corner nodes, `nodes[:n_corners]`):
mid-side nodes are rebuilt at every remesh and are not material points.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields
from typing import Any

import numpy as np

from pfemkit.fem.mesh import Mesh

MOVING_SPEED = 1e-4  # m/s: a node "moves" above this speed (seed §3.2, Fig. 5)
MOVED_DISTANCE = 0.1  # m: D averages the nodes that moved more than this (seed §3.2)
BACKEND_STATE_PREFIX = "backend_state."  # array names of `RunState.backend_state` entries in a checkpoint


@dataclass(frozen=True)
class RunState:
    mesh: Mesh
    sigma: np.ndarray  # (n_stress_nodes, ns) Pa
    velocity: np.ndarray  # (n_nodes, 2) m/s, velocity of the last step Δu/Δt
    displacement: np.ndarray  # (n_nodes, 2) m, from the position after the gravity balance
    peeq: np.ndarray  # (n_stress_nodes,) accumulated equivalent plastic strain
    t: float  # s after the gravity balance
    step: int
    # constants of the run
    initial_polygon: np.ndarray  # (k, 2) m, the ground profile at t = 0
    bounds: np.ndarray  # (3,) x_min, x_max, y_min of the initial mesh: where the default BCs act
    area_initial: float  # m²
    stress_scale: float  # Pa, the solver scaling of the first mesh, kept so a resumed run solves the same programs
    # statistics (D, mean speed) weight each particle by its area, a third of its triangles': on a graded
    # mesh particles stand for unequal areas, and a plain mean would be one of the fine region's
    area_weighted: bool = False
    # running figures for the summary (carried so a resumed run reports the same)
    peak_mean_velocity: float = 0.0
    t_peak: float = 0.0
    detached: int = 0  # particles dropped by the remesher so far
    projected: int = 0  # mapped stresses returned onto the yield set so far
    unconverged: int = 0  # steps whose non-associated iteration stopped at its limit
    stop_reason: str = ""  # "" while running, else "velocity" or "t_end"
    # particle positions at the last remesh (or the start), to skip remeshing a body at rest;
    # empty: the next due remesh happens
    remeshed_at: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    # what the solver backend carries from one increment to the next (`Increment.backend_state`),
    # e.g. which path Newton starts on: part of the state, or a resumed run could take another path
    backend_state: dict = field(default_factory=dict)
    # with [[regions]]: each particle's material bitmask (n_corners,) and each element's material (m,)
    # (`particle_materials`); empty: one material
    material: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    element_material: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    @property
    def particles(self) -> np.ndarray:
        return self.mesh.nodes[: self.mesh.n_corners]

    def to_arrays(self) -> dict[str, np.ndarray]:
        out = {"nodes": self.mesh.nodes, "triangles": self.mesh.triangles, "n_corners": np.asarray(self.mesh.n_corners)}
        for f in fields(self):
            if f.name not in ("mesh", "backend_state"):
                out[f.name] = np.asarray(getattr(self, f.name))
        for k, v in self.backend_state.items():
            out[BACKEND_STATE_PREFIX + k] = np.asarray(v)
        return out

    @classmethod
    def from_arrays(cls, data: Mapping[str, Any]) -> RunState:
        mesh = Mesh(
            nodes=np.array(data["nodes"], dtype=float),
            triangles=np.array(data["triangles"], dtype=np.int64),
            n_corners=int(data["n_corners"]),
        )
        kw: dict[str, Any] = {}
        for f in fields(cls):
            has_default = f.default is not MISSING or f.default_factory is not MISSING
            if f.name in ("mesh", "backend_state") or (f.name not in data and has_default):
                continue  # a checkpoint older than a field with a default: the default
            v: Any = np.array(data[f.name])  # then the field's scalar type where it has one
            if f.type in ("float",):
                v = float(v)
            elif f.type in ("int",):
                v = int(v)
            elif f.type in ("str",):
                v = str(v)
            elif f.type in ("bool",):
                v = bool(v)
            kw[f.name] = v
        n = len(BACKEND_STATE_PREFIX)
        backend_state = {k[n:]: np.array(data[k]) for k in data if k.startswith(BACKEND_STATE_PREFIX)}
        return cls(mesh=mesh, backend_state=backend_state, **kw)


def speeds(state: RunState) -> np.ndarray:
    return np.linalg.norm(state.velocity[: state.mesh.n_corners], axis=1)


def distances(state: RunState) -> np.ndarray:
    return np.linalg.norm(state.displacement[: state.mesh.n_corners], axis=1)


def particle_areas(mesh: Mesh) -> np.ndarray:
    """The area each particle stands for (n_corners,): a third of each of its triangles', m²."""
    t = mesh.corner_triangles
    share = np.repeat(mesh.areas() / 3.0, 3)
    return np.bincount(t.ravel(), weights=share, minlength=mesh.n_corners)[: mesh.n_corners]


def particle_mean(state: RunState, values: np.ndarray, selected: np.ndarray) -> float:
    """The mean of `values` (n_corners,) over the `selected` particles: plain, or weighted by their areas
    (`RunState.area_weighted`); 0 when none is selected."""
    if not np.any(selected):
        return 0.0
    if state.area_weighted:
        w = particle_areas(state.mesh)[selected]
        total = float(w.sum())
        if total > 0:
            return float(np.dot(values[selected], w) / total)
    return float(values[selected].mean())


def mean_velocity(state: RunState, threshold: float = MOVING_SPEED) -> float:
    """Mean speed of the particles faster than `threshold`; 0 when none moves (seed Fig. 5)."""
    s = speeds(state)
    return particle_mean(state, s, s > threshold)


def mean_displacement(state: RunState, threshold: float = MOVED_DISTANCE) -> float:
    """The seed's D: mean displacement of the particles that moved more than `threshold`; 0 if none."""
    d = distances(state)
    return particle_mean(state, d, d > threshold)


def max_displacement(state: RunState) -> float:
    d = distances(state)
    return float(d.max()) if d.size else 0.0
