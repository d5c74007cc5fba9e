"""Typed results of the Python API: the figures of the JSON summaries, the state, fields as arrays."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pfemkit.engine.state import RunState, max_displacement, mean_displacement, mean_velocity
from pfemkit.engine.strength_reduction import FosResult
from pfemkit.fem.fields import nodal_average
from pfemkit.fem.mesh import Mesh

# the mechanism plot's colour scale: the plastic strain's 95 % quantile by area over where it exceeds
# 1 % of its peak, so that the band shows beside a singular corner (a footing's edge, a slope's toe)
MECHANISM_SCALE_QUANTILE = 0.95

if TYPE_CHECKING:
    import meshio


def _meshio(mesh: Mesh, point_data: dict[str, np.ndarray]) -> meshio.Mesh:
    import meshio

    points = np.column_stack([mesh.nodes, np.zeros(mesh.n_nodes)])
    return meshio.Mesh(points, [("triangle6", mesh.triangles)], point_data=point_data)


@dataclass(frozen=True)
class FactorOfSafety:
    """A strength-reduction factor of safety (`pfemkit fos`), with its failure mechanism.

    `fos` is None when the search found no bracket (`detail` says why); `mechanism` (n, 2) is the
    nodal collapse displacement normalized to a largest component of 1 and `plastic_strain` (n,)
    its equivalent plastic strain, both at `mechanism_rf`: the last stable reduction factor
    `critical_rf`, or the bracket's unstable end where the stable trials have no mechanism (a slope
    held by friction alone: λ unbounded at every stable RF).
    """

    fos: float | None
    bracket: tuple[float, float]
    solves: int
    wall_s: float
    n_triangles: int
    backend: str
    material: str
    associated: bool
    mode: str
    tolerance: float
    found: bool
    trials: list[dict]
    mesh: Mesh
    search: FosResult = field(repr=False)
    associated_fos: float | None = None
    critical_rf: float | None = None
    mechanism_rf: float | None = None
    mechanism: np.ndarray | None = field(default=None, repr=False)
    plastic_strain: np.ndarray | None = field(default=None, repr=False)
    pore_pressure: np.ndarray | None = field(default=None, repr=False)  # (n,) Pa at the nodes, with [water]
    # where [seismic] kh pushes the slope: "out of the slope", "into the slope", across both ways; None without kh
    seismic_towards: str | None = None
    # with mesh.adapt.cycles > 0: {"cycles": one row per mesh (n_triangles, fos, bracket, solves, ...),
    # "solves", "wall_s": of all of them, "detail": why refining stopped early, or ""}
    adapt: dict[str, Any] | None = None

    def summary(self) -> dict[str, Any]:
        """The figures of `pfemkit fos --json`."""
        out: dict[str, Any] = {
            "fos": self.fos,
            "bracket": list(self.bracket),
            "solves": self.solves,
            "wall_s": round(self.wall_s, 3),
            "n_triangles": self.n_triangles,
            "backend": self.backend,
            "material": self.material,
            "associated": self.associated,
            "mode": self.mode,
            "tolerance": self.tolerance,
            "found": self.found,
            "trials": self.trials,
        }
        if self.search.associated is not None:
            a = self.search.associated
            out["associated_fos"] = a.fos if a.found else None
            out["associated_bracket"] = list(a.bracket)
        if self.search.initial_state:
            out["initial_state"] = self.search.initial_state
        if self.search.coarse is not None:
            c = self.search.coarse
            out["coarse_start"] = {
                "n_triangles": self.search.coarse_triangles,
                "fos": c.fos if c.found else None,
                "solves": c.solves,
                "wall_s": round(c.wall_s, 3),
            }
        if self.seismic_towards is not None:
            out["seismic_towards"] = self.seismic_towards
        if not self.found:
            out["detail"] = self.search.detail
        if self.adapt is not None:
            out["adapt"] = self.adapt
        return out

    def to_meshio(self) -> meshio.Mesh:
        """The mesh with the mechanism fields as point data (empty when there is no mechanism)."""
        return _meshio(self.mesh, self.fields())

    def fields(self) -> dict[str, np.ndarray]:
        """Nodal fields: the mechanism and its plastic strain (when found), the pore pressure (with water)."""
        data: dict[str, np.ndarray] = {}
        if self.mechanism is not None:
            assert self.plastic_strain is not None  # given with the mechanism (api.factor_of_safety)
            data.update(mechanism=self.mechanism, plastic_strain=self.plastic_strain)
        if self.pore_pressure is not None:
            data["pore_pressure"] = self.pore_pressure
        return data

    def plot(self, path: str | Path) -> Path | None:
        """The plastic strain of the mechanism as a PNG; None when there is no mechanism."""
        from pfemkit.app.plots import plot_field

        if self.plastic_strain is None or self.mechanism_rf is None:
            return None
        return plot_field(
            path,
            self.mesh,
            self.plastic_strain,
            f"failure mechanism at RF = {self.mechanism_rf:.4f} (FOS {self.search.fos:.3f})",
            "plastic strain (normalized)",
            normalize=True,
            cmap="inferno",
            saturate=MECHANISM_SCALE_QUANTILE,
        )


@dataclass(frozen=True)
class RunResult:
    """A PFEM run (`pfemkit run`): the figures of its JSON summary, its final state and history.

    `history` has one record per step (the gravity balance first), as in `history.csv`.
    """

    summary: dict[str, Any]
    state: RunState = field(repr=False)
    history: list[dict[str, Any]] = field(repr=False)

    @property
    def steps(self) -> int:
        return int(self.state.step)

    @property
    def t(self) -> float:
        return float(self.state.t)

    @property
    def stopped(self) -> bool:
        return self.state.stop_reason == "velocity"

    @property
    def max_displacement(self) -> float:
        return max_displacement(self.state)

    @property
    def mean_displacement(self) -> float:
        """The seed's D: the mean over the nodes that moved more than 0.1 m (m), each weighted by its area
        on a graded mesh (`[mesh.grading]`, whose particles stand for unequal areas)."""
        return mean_displacement(self.state)

    @property
    def mean_velocity(self) -> float:
        return mean_velocity(self.state)

    @property
    def out(self) -> Path | None:
        return Path(self.summary["out"]) if self.summary.get("out") else None

    def fields(self) -> dict[str, np.ndarray]:
        """Nodal fields of the final state: displacement and velocity (n, 2), PEEQ (n,), stress (n, ns)."""
        s = self.state
        return {
            "displacement": s.displacement,
            "velocity": s.velocity,
            "PEEQ": nodal_average(s.mesh, s.peeq),
            "stress": nodal_average(s.mesh, s.sigma),
        }

    def to_meshio(self) -> meshio.Mesh:
        return _meshio(self.state.mesh, self.fields())

    def plot_profile(self, path: str | Path) -> Path:
        """The deformed domain over the initial outline, coloured by displacement (PNG)."""
        from pfemkit.app.run_plots import plot_profile

        return plot_profile(path, self.state)
