"""What the engine reads from a scene, as structural types.

The engine never sees a scene file: it takes any object with these attributes (the app's
pydantic sections have them, and a script may pass its own). Units are those of the scene
keys (docs/scenes.md): SI, angles in degrees.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal, Protocol

ReductionMode = Literal["both", "c", "phi"]  # which strengths a trial RF divides
Support = Literal["roller", "fixed"]  # a boundary's condition: u_n = 0 or u = 0


class GradingConfig(Protocol):
    """A mesh graded with depth below the free surface (`fem.grading`)."""

    depth: float  # m: max_area within it
    transition: float  # m: over which √area grows to √deep_area
    deep_area: float  # m², the bound below depth + transition


class MeshConfig(Protocol):
    max_area: float  # m², Triangle's area constraint (also the remesher's element size)
    min_angle: float  # degrees
    fan_rays: int  # rays of a fan at each surface load's end points (0: none; `fem.fans`)
    fan_radius: float | None  # m, their length (None: the shortest load's at the point)

    @property
    def grading(self) -> GradingConfig | None: ...  # None (or absent): a uniform mesh of max_area


class AdaptConfig(Protocol):
    """Mesh adaptivity of a static FOS (`engine.adaptive`)."""

    cycles: int  # refinements before the final search; 0: none
    fraction: float  # Dörfler: the share of the indicator whose elements are refined, (0, 1]
    area_ratio: float  # a refined element's area bound over its area, (0, 1)
    min_area: float | None  # m², no area bound below it
    indicator: Literal["dissipation", "strain-rate"]
    fos_change: float | None  # stop refining once the FOS changes by less than this fraction (None: all cycles)


class MaterialConfig(Protocol):
    E: float  # Pa
    nu: float
    rho: float  # kg/m³, above the phreatic line
    rho_sat: float | None  # kg/m³, below it (None: rho)


class GravityConfig(Protocol):
    g: float  # m/s², acting in −y


class ReductionConfig(Protocol):
    rfc: float  # c / rfc
    rff: float  # tan φ / rff


class SearchConfig(Protocol):
    tolerance: float  # width of the final RF bracket
    mode: ReductionMode
    rf_start: float
    rf_max: float
    associated_bound: bool
    warm_start: bool  # non-associated trials start from the nearest stable trial below
    workers: int  # trials solved at the same time, in threads (`engine.trial_workers`)


class TimeConfig(Protocol):
    dt: float  # s
    t_end: float  # s
    stop_velocity: float  # m/s
    split_area_change: float
    max_splits: int
    preserve_boundary_area: bool  # free boundary particles keep the area of their curved edges
    max_area_change: float  # relative change of the domain's area that stops the run
    max_step_displacement: float  # largest particle move in one step, relative to the domain's extent


class RemeshConfig(Protocol):
    every: int
    min_motion: float  # fraction of the element size √max_area


class WaterConfig(Protocol):
    phreatic: list[tuple[float, float]] | None  # m, x strictly increasing (or ru)
    ru: float | None  # pore pressure ratio, p = ru·σ_v (or phreatic)
    rho_w: float  # kg/m³


class LoadConfig(Protocol):
    from_: tuple[float, float]  # m, a point on the boundary
    to: tuple[float, float]
    q: float | None  # Pa, normal pressure, positive into the ground
    traction: tuple[float, float] | None  # Pa, global axes


class SeismicConfig(Protocol):
    kh: float  # body force kh·ρ·g along +x
    kv: float  # body force kv·ρ·g downward


class BoundaryConfig(Protocol):
    sides: Support
    base: Support


class SiteConfig(Protocol):
    """What a site adds to the domain: groundwater, loads, seismic force, boundary conditions."""

    @property
    def material(self) -> MaterialConfig: ...
    @property
    def gravity(self) -> GravityConfig: ...
    @property
    def water(self) -> WaterConfig | None: ...
    @property
    def loads(self) -> Sequence[LoadConfig]: ...
    @property
    def seismic(self) -> SeismicConfig: ...
    @property
    def boundary(self) -> BoundaryConfig: ...


class ModelConfig(SiteConfig, Protocol):
    """The sections a static model reads."""

    @property
    def mesh(self) -> MeshConfig: ...
    @property
    def reduction(self) -> ReductionConfig: ...
    @property
    def strength_reduction(self) -> SearchConfig: ...


class RunConfig(ModelConfig, Protocol):
    """The sections a dynamic run reads besides the model's."""

    @property
    def time(self) -> TimeConfig | None: ...
    @property
    def remesh(self) -> RemeshConfig: ...
