"""Scene files: TOML validated by pydantic, plugin keys validated by each plugin's model.

Every field carries its unit and range; an invalid scene raises `SceneError` naming the
file, the dotted key and the allowed range (the command line turns it into exit 2).
A scene resolves only the plugins it needs: `resolve(scene, kinds)`.
"""

from __future__ import annotations

import copy
import os
import tomllib
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from pfemkit.errors import SceneError
from pfemkit.fem.geometry import normalize_polygon, seed_slope
from pfemkit.plugin.contracts import PluginClass
from pfemkit.plugin.strict_numbers import StrictNumbers

# kg/m³: four times the densest element (osmium, 22,590), a bound on typos; a density near 1e308 overflows
# the mass and gravity integrals instead of failing with a message naming the key
MAX_DENSITY = 1e5
# a soil's density is 1000-2500 kg/m³: below 100, the value is a unit weight in kN/m³ (γ = 20 → ρ = 2039)
MIN_SOIL_DENSITY = 100.0


class Section(StrictNumbers):
    model_config = ConfigDict(extra="forbid")


class PluginSection(StrictNumbers):
    """A section naming a plugin; its other keys belong to the plugin's settings model."""

    model_config = ConfigDict(extra="allow")

    def plugin_keys(self) -> dict[str, Any]:
        return dict(self.model_extra or {})


class SlopeBuilder(Section):
    La: float = Field(gt=0, description="total height on the crest side, m")
    Lb: float = Field(gt=0, description="base length, m")
    Lc: float = Field(gt=0, description="foundation thickness below the toe, m")
    Ld: float = Field(ge=0, description="toe flat length, m")
    Le: float = Field(ge=0, description="crest length, m")

    @model_validator(mode="after")
    def _consistent(self):
        if self.Lc >= self.La:
            raise ValueError("Lc must be smaller than La")
        if self.Ld + self.Le >= self.Lb:
            raise ValueError("Ld + Le must be smaller than Lb")
        try:  # lengths far apart in size can still make a degenerate polygon
            normalize_polygon(seed_slope(self.La, self.Lb, self.Lc, self.Ld, self.Le))
        except ValueError as exc:
            raise ValueError(f"the slope's polygon {exc}") from None
        return self


class GeometrySection(Section):
    polygon: list[tuple[float, float]] | None = Field(None, description="closed ground profile, m")
    slope: SlopeBuilder | None = Field(None, description="the seed's Fig. 2 slope, built from its lengths")
    profile: str | None = Field(
        None,
        description="ground-surface CSV (x,y), path relative to the scene file; "
        "the domain is the area under it down to base_y",
    )
    base_y: float | None = Field(None, description="elevation of the horizontal base under 'profile', m")
    _profile_vertices: np.ndarray | None = PrivateAttr(None)

    @field_validator("profile")
    @classmethod
    def _read_profile(cls, v, info: ValidationInfo):
        if v is None:
            return v
        from pfemkit.app.profiles import ProfileError, read_profile

        base = Path((info.context or {}).get("base_dir") or Path.cwd())
        path = Path(v) if Path(v).is_absolute() else base / v
        try:
            read_profile(path)
        except ProfileError as exc:
            raise ValueError(str(exc)) from None
        return str(path)

    @field_validator("polygon")
    @classmethod
    def _simple_polygon(cls, v):
        if v is not None:
            try:
                normalize_polygon(v)
            except ValueError as exc:
                raise ValueError(f"polygon {exc}") from None
        return v

    @model_validator(mode="after")
    def _one_source(self):
        given = [k for k in ("polygon", "slope", "profile") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of 'polygon', 'slope' or 'profile'")
        if (self.base_y is None) != (self.profile is None):
            raise ValueError("'base_y' goes with 'profile' (the base the ground profile is closed down to)")
        if self.profile is not None:
            from pfemkit.app.profiles import polygon_under, read_profile

            try:
                self._profile_vertices = normalize_polygon(polygon_under(read_profile(self.profile), self.base_y))
            except ValueError as exc:
                raise ValueError(f"profile {self.profile}: {exc}") from None
        return self

    def vertices(self) -> np.ndarray:
        if self.slope is not None:
            s = self.slope
            return normalize_polygon(seed_slope(s.La, s.Lb, s.Lc, s.Ld, s.Le))
        if self.profile is not None:
            assert self._profile_vertices is not None  # read by _one_source with the profile
            return self._profile_vertices.copy()
        return normalize_polygon(self.polygon)


class AdaptSection(Section):
    cycles: int = Field(
        0,
        ge=0,
        le=20,
        description="static FOS: refinements of the mesh, each after an associated search on the current "
        "one, before the final search; 0: none (the mesh of max_area, as without this table)",
    )
    fraction: float = Field(
        0.5,
        gt=0,
        le=1,
        description="Dörfler marking: refine the fewest elements, largest indicator first, that carry this "
        "share of the whole",
    )
    area_ratio: float = Field(
        0.25, gt=0, lt=1, description="a refined element's area bound over its area (0.25: about four triangles each)"
    )
    min_area: float | None = Field(
        None, gt=0, description="no element is refined below this area, m² (default: no bound)"
    )
    indicator: Literal["dissipation", "strain-rate"] = Field(
        "dissipation",
        description="'dissipation': ∫ σ':ε̇ dA of the collapse mechanism per element; 'strain-rate': "
        "∫ ε̇_eq dA (taken anyway where the mechanism dissipates nothing)",
    )
    fos_change: float | None = Field(
        None,
        gt=0,
        lt=1,
        description="stop refining once the associated FOS has changed by less than this fraction of it in two "
        "cycles in a row (cycles is then the most); default: all cycles",
    )


class GradingSection(Section):
    depth: float = Field(
        ge=0,
        description="elements within this distance of the free surface (the boundary not on a support) "
        "keep max_area, m",
    )
    transition: float = Field(
        ge=0, description="below `depth`, the element size √area grows linearly to √deep_area over this distance, m"
    )
    deep_area: float = Field(gt=0, description="the area bound from depth + transition down, m² (≥ max_area)")


class MeshSection(Section):
    max_area: float = Field(gt=0, description="Triangle area constraint, m²")
    min_angle: float = Field(30.0, gt=0, le=34, description="Triangle minimum-angle constraint, degrees")
    max_triangles: int = Field(
        1_000_000,
        ge=1,
        description="refuse a mesh whose estimated triangle count (polygon area / max_area, a "
        "lower bound of Triangle's count) exceeds this, before meshing: a huge polygon with a small max_area "
        "otherwise exhausts memory inside Triangle",
    )
    adapt: AdaptSection = Field(
        default_factory=AdaptSection, description="mesh adaptivity of the static FOS ([mesh.adapt])"
    )
    fan_rays: int = Field(
        0,
        ge=0,
        le=90,
        description="a fan of this many rays (element edges) at each end point of a surface load, spread over "
        "the domain's angle there, so that the stress fan of a traction jump is resolved; 0: none",
    )
    fan_radius: float | None = Field(
        None, gt=0, description="length of the fan's rays, m (default: that of the shortest load ending at the point)"
    )
    grading: GradingSection | None = Field(
        None,
        description="a mesh graded with depth below the free surface ([mesh.grading]): max_area near the "
        "surface, coarser at depth, kept so at every remesh of a run; default: uniform at max_area",
    )

    @model_validator(mode="after")
    def _graded_coarser(self) -> MeshSection:
        if self.fan_rays and (self.grading is not None or self.adapt.cycles):
            raise ValueError(
                "fan_rays: a fan is kept only on the first mesh, and mesh.grading and mesh.adapt refine it "
                "away: use it on a uniform mesh (fan_rays = 0 with grading or adapt)"
            )
        if self.grading is not None and self.grading.deep_area < self.max_area:
            raise ValueError(
                f"grading.deep_area ({self.grading.deep_area:g} m²) must be at least max_area "
                f"({self.max_area:g} m²): the grading coarsens with depth"
            )
        return self


class MaterialSection(PluginSection):
    law: str = Field("mohr-coulomb", description="material plugin name")
    E: float = Field(gt=0, description="Young's modulus, Pa")
    nu: float = Field(ge=0, lt=0.5, description="Poisson's ratio")
    rho: float = Field(
        ge=MIN_SOIL_DENSITY, le=MAX_DENSITY, description="density, kg/m³ (bulk, above the phreatic line)"
    )
    rho_sat: float | None = Field(
        None,
        ge=MIN_SOIL_DENSITY,
        le=MAX_DENSITY,
        description="density below the phreatic line, kg/m³, ≥ rho (default: rho)",
    )

    @field_validator("rho_sat")
    @classmethod
    def _saturated_not_lighter(cls, v, info: ValidationInfo):
        rho = info.data.get("rho")
        if v is not None and rho is not None and v < rho:
            raise ValueError(f"rho_sat ({v:g} kg/m³) must not be below rho ({rho:g} kg/m³)")
        return v


class SolverSection(PluginSection):
    backend: str = Field("clarabel", description="solver plugin name")


class GravitySection(Section):
    g: float = Field(9.81, ge=0, description="gravity acceleration acting in −y, m/s²")


class ReductionSection(Section):
    rfc: float = Field(1.0, gt=0, description="cohesion reduction factor: c / rfc")
    rff: float = Field(1.0, gt=0, description="friction reduction factor: tan(phi) / rff")


class TimeSection(Section):
    dt: float = Field(0.5, gt=0, description="time step, s")
    t_end: float = Field(60.0, gt=0, description="upper bound on simulated time, s")
    stop_velocity: float = Field(1e-4, gt=0, description="stop when the mean speed of moving nodes falls below it, m/s")
    split_area_change: float = Field(
        1e-3,
        ge=0,
        description="a step whose second-order area change |Σ A_e det ∇Δu_e| / A (the area the finite "
        "update adds beyond the volumetric strain, ∝ Δt²) exceeds this is redone as two half steps; 0 never splits",
    )
    max_splits: int = Field(
        3,
        ge=0,
        le=10,
        description="halvings of dt at most within one step (dt / 2^max_splits): for split_area_change, and "
        "for a step whose non-associated iteration does not settle at its dt; 0 never splits",
    )
    preserve_boundary_area: bool = Field(
        True,
        description="move each free boundary particle out along its normal by the area its boundary edges "
        "would lose when straightened (their mid-side nodes put back halfway; docs/pfem.md); false: the plain "
        "straight-sided update",
    )
    max_area_change: float = Field(
        0.05,
        ge=0,
        description="stop with exit 3 when the domain's area differs from the initial one by more than "
        "this fraction (a slide keeps its area to a few per cent); 0: no bound",
    )
    max_step_displacement: float = Field(
        0.25,
        ge=0,
        description="stop with exit 3 when a particle moves more than this fraction of the initial "
        "domain's extent (its larger side) in one step; 0: no bound",
    )


class StrengthReductionSection(Section):
    tolerance: float = Field(
        0.005,
        ge=1e-6,
        le=0.5,
        description="width of the final RF bracket (at least 1e-6: the limit analyses' λ is good to about "
        "that, and a narrower bracket is not a more accurate FOS)",
    )
    mode: Literal["both", "c", "phi"] = Field(
        "both", description="'both': c/RF and tan(phi)/RF; 'c' or 'phi': only that one, the other at [reduction]"
    )
    rf_start: float = Field(1.0, gt=0, description="first RF tried")
    rf_max: float = Field(50.0, gt=1, description="give up bracketing above this RF")
    associated_bound: bool = Field(
        True, description="non-associated laws: bound the search by the associated counterpart's FOS first"
    )
    warm_start: bool = Field(
        False,
        description="non-associated laws: start a trial's fixed point from the stress of the nearest stable "
        "trial below it (a failed warm start is confirmed from the associated answer); off by default: it does not "
        "save solves on finer meshes",
    )
    workers: int = Field(
        2,
        ge=1,
        le=64,
        description="solves of one search at the same time, in threads, with backends that allow it (clarabel): "
        "the gravity balance beside the associated search, and below the associated bound the trial that "
        "follows the current one if that is unstable beside it; the same trials and FOS as 1 (one at a time), "
        "which a machine with one free core wants",
    )
    coarse_start: float = Field(
        16.0,
        ge=0,
        description="associated laws on meshes of at least 1,000 triangles: first find the FOS on the scene's "
        "mesh at this many times its max_area, and start the search at it less the drop a refinement makes "
        "(2.5 % from 16 ×): 2-3 limit analyses on the scene's mesh instead of 3-8; 0 or 1: off. Not with "
        "mesh.adapt, nor when rf_start is given",
    )

    @field_validator("coarse_start")
    @classmethod
    def _coarser(cls, v: float) -> float:
        if 0 < v < 1:
            raise ValueError(f"must be 0 or 1 (off) or above 1 (an area factor), got {v:g}")
        return v


class RemeshSection(PluginSection):
    method: str = Field("alpha-shape", description="remesher plugin name")
    every: int = Field(1, ge=1, description="remesh every this many steps")
    min_motion: float = Field(
        1e-3,
        ge=0,
        description="skip a due remesh while no particle has moved more than this fraction of the "
        "element size √max_area since the last one: remeshing a body at rest adds mapping noise that keeps it "
        "creeping; 0 remeshes always",
    )
    enabled: bool = Field(
        True,
        description="remesh in dynamic runs; false keeps the initial connectivity "
        "(updated-Lagrangian FEM without PFEM remeshing)",
    )


class MappingSection(PluginSection):
    method: str = Field("element", description="mapper plugin name")


class WeakeningSection(PluginSection):
    law: str = Field("sudden", description="weakening plugin name")


class OutputSection(Section):
    vtu: bool = Field(True, description="write ParaView files")
    plots: bool = Field(True, description="write PNG plots")
    every: int = Field(1, ge=1, description="write a ParaView frame every this many steps")
    checkpoint_every: int = Field(10, ge=1, description="write a checkpoint every this many steps")


class ProfilesSection(Section):
    initial: str | None = Field(None, description="initial ground profile CSV (x,y), m")
    observed: str | None = Field(None, description="observed deposit profile CSV (x,y), m")
    slip_surface: str | None = Field(None, description="observed slip surface CSV (x,y), m")

    @field_validator("initial", "observed", "slip_surface")
    @classmethod
    def _readable(cls, v, info: ValidationInfo):
        # read now, so that a sweep with a missing observed profile stops before its first point
        if v is None:
            return v
        from pfemkit.app.profiles import ProfileError, read_profile

        base = Path((info.context or {}).get("base_dir") or Path.cwd())
        try:
            read_profile(Path(v) if Path(v).is_absolute() else base / v)
        except ProfileError as exc:
            raise ValueError(str(exc)) from None
        return v


def _plain_name(v: str | None) -> str | None:
    """A scene name picks the default output folder `./<name>-run`: it must stay in the current folder."""
    if v is None:
        return v
    if not v.strip() or v in (".", "..") or any(c in v for c in "/\\\0") or Path(v).is_absolute() or ":" in v:
        raise ValueError(f"must be a plain name without folders, '..' or ':' (it names the output folder), got {v!r}")
    return v


class WaterSection(Section):
    phreatic: list[tuple[float, float]] | None = Field(
        None,
        description="phreatic line [[x, y], ...], m: x strictly increasing, spanning the domain's x-range; "
        "pore pressure ρw·g·(y_w(x) − y) below it, zero above (give it or ru)",
    )
    ru: float | None = Field(
        None,
        ge=0,
        lt=1,
        description="pore pressure ratio r_u (Bishop & Morgenstern): p = r_u·σ_v, σ_v the weight of the soil "
        "column above the point per unit area, Pa/Pa (give it or phreatic)",
    )
    rho_w: float = Field(1000.0, ge=0, le=MAX_DENSITY, description="density of the pore water, kg/m³")

    @field_validator("phreatic")
    @classmethod
    def _increasing(cls, v):
        from pfemkit.fem.pore_pressure import check_phreatic

        if v is not None:
            check_phreatic(np.asarray(v, dtype=float))
        return v

    @model_validator(mode="after")
    def _one_source(self):
        if (self.phreatic is None) == (self.ru is None):
            raise ValueError(
                "give exactly one of 'phreatic' (a water table, [[x, y], ...] m) or 'ru' (a pore pressure ratio)"
            )
        return self


class LoadSection(Section):
    model_config = ConfigDict(extra="forbid", populate_by_name=True)

    from_: tuple[float, float] = Field(alias="from", description="a point on the boundary where the load starts, m")
    to: tuple[float, float] = Field(
        description="a point on the boundary where the load ends, m (the load acts "
        "on the shorter stretch of boundary between the two)"
    )
    q: float | None = Field(None, description="pressure normal to the surface, Pa, positive pushing into the ground")
    traction: tuple[float, float] | None = Field(None, description="traction (tx, ty) in global axes, Pa")

    @model_validator(mode="after")
    def _one_kind(self):
        if (self.q is None) == (self.traction is None):
            raise ValueError("give exactly one of 'q' (normal pressure, Pa) or 'traction' ([tx, ty], Pa)")
        return self


class SeismicSection(Section):
    kh: float = Field(0.0, ge=-1, le=1, description="pseudo-static horizontal coefficient: body force kh·ρ·g along +x")
    kv: float = Field(0.0, gt=-1, le=1, description="pseudo-static vertical coefficient: body force kv·ρ·g downward")


class BoundarySection(Section):
    sides: Literal["roller", "fixed"] = Field(
        "roller", description="the vertical sides at the smallest and largest x: 'roller' (u_x = 0) or 'fixed' (u = 0)"
    )
    base: Literal["fixed", "roller"] = Field(
        "fixed", description="the base at the smallest y: 'fixed' (u = 0) or 'roller' (u_y = 0)"
    )


class RegionMaterial(PluginSection):
    """The keys of a region's material that differ from `[material]`; a region with another `law`
    inherits only E, nu and rho (the other keys belong to the law)."""

    law: str | None = Field(None, description="material plugin name (default: that of [material])")
    E: float | None = Field(None, gt=0, description="Young's modulus, Pa")
    nu: float | None = Field(None, ge=0, lt=0.5, description="Poisson's ratio")
    rho: float | None = Field(None, ge=MIN_SOIL_DENSITY, le=MAX_DENSITY, description="density, kg/m³")
    rho_sat: float | None = Field(
        None,
        ge=MIN_SOIL_DENSITY,
        le=MAX_DENSITY,
        description="density below the phreatic line, kg/m³ (default: "
        "[material]'s where the region keeps its rho, else the region's rho)",
    )


class RegionSection(Section):
    name: str = Field(min_length=1, description="a label for outputs")
    polygon: list[tuple[float, float]] = Field(description="closed simple polygon, m; clipped to the domain")
    material: RegionMaterial = Field(default_factory=RegionMaterial, description="keys that differ from [material]")

    @field_validator("polygon")
    @classmethod
    def _simple(cls, v):
        try:
            normalize_polygon(v)
        except ValueError as exc:
            raise ValueError(f"polygon {exc}") from None
        return v


class Scene(Section):
    name: str | None = Field(
        None,
        description="a label for outputs and the default output folder "
        "(./<name>-fos, ./<name>-run): a plain name, no folders",
    )
    geometry: GeometrySection
    mesh: MeshSection
    material: MaterialSection
    solver: SolverSection = SolverSection()
    gravity: GravitySection = GravitySection()
    reduction: ReductionSection = ReductionSection()
    time: TimeSection | None = None
    strength_reduction: StrengthReductionSection = StrengthReductionSection()
    remesh: RemeshSection = RemeshSection()
    mapping: MappingSection = MappingSection()
    weakening: WeakeningSection = WeakeningSection()
    output: OutputSection = OutputSection()
    profiles: ProfilesSection = ProfilesSection()
    regions: list[RegionSection] = Field(default_factory=list, description="soil regions, a later one wins")
    water: WaterSection | None = None
    loads: list[LoadSection] = []
    seismic: SeismicSection = SeismicSection()
    boundary: BoundarySection = BoundarySection()

    @field_validator("name")
    @classmethod
    def _name_is_plain(cls, v):
        return _plain_name(v)


# --------------------------------------------------------------------------- loading

PLUGIN_SECTIONS = {  # kind -> (section, key naming the plugin)
    "material": ("material", "law"),
    "solver": ("solver", "backend"),
    "remesher": ("remesh", "method"),
    "mapper": ("mapping", "method"),
    "weakening": ("weakening", "law"),
}


def parse_value(text: str) -> Any:
    """A --set value parsed as TOML; a bare word is taken as a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    for item in overrides or []:
        if "=" not in item:
            raise SceneError(f"--set {item!r}: expected KEY=VALUE", key=item)
        key, _, value = item.partition("=")
        key = key.strip()
        parts = key.split(".")
        if not all(parts):
            raise SceneError(f"--set {item!r}: bad key {key!r}", key=key)
        node: dict | list = data
        for p in parts[:-1]:
            if isinstance(node, list):  # an array of tables, e.g. regions.0.material.c
                if not (p.isdigit() and int(p) < len(node)):
                    raise SceneError(f"--set {key}: {p!r} is not an index of the {len(node)} entries", key=key)
                nxt = node[int(p)]
            else:
                nxt = node.setdefault(p, {})
            if not isinstance(nxt, (dict, list)) or (
                isinstance(nxt, list) and not all(isinstance(x, dict) for x in nxt)
            ):
                raise SceneError(f"--set {key}: {p!r} is not a section", key=key)
            node = nxt
        if isinstance(node, list):
            raise SceneError(f"--set {key}: {parts[-2]!r} is a list of sections; name an entry", key=key)
        node[parts[-1]] = parse_value(value.strip())
    return data


def _constraint_text(model: type[BaseModel], loc: tuple) -> str | None:
    """'[0, 0.5)'-style range of the field at loc, from its pydantic constraints."""
    cls: type[BaseModel] | None = model
    info = None
    for part in loc:
        if isinstance(part, int):  # an entry of an array of tables: its table's fields follow
            continue
        if not (isinstance(cls, type) and issubclass(cls, BaseModel)) or part not in cls.model_fields:
            return None
        info = cls.model_fields[part]
        ann = info.annotation
        args = getattr(ann, "__args__", ())
        cls = next((a for a in (ann, *args) if isinstance(a, type) and issubclass(a, BaseModel)), None)
    if info is None:
        return None
    lo = hi = None
    lo_open = hi_open = False
    for m in info.metadata:
        for attr, is_lo, open_ in (("ge", True, False), ("gt", True, True), ("le", False, False), ("lt", False, True)):
            v = getattr(m, attr, None)
            if v is not None:
                if is_lo:
                    lo, lo_open = v, open_
                else:
                    hi, hi_open = v, open_
    if lo is None and hi is None:
        return None
    left = "(" if lo_open or lo is None else "["
    right = ")" if hi_open or hi is None else "]"
    return f"{left}{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}{right}"


def _messages(exc: ValidationError, model: type[BaseModel], prefix: tuple = ()) -> list[tuple[str, str]]:
    out = []
    for err in exc.errors():
        loc = tuple(str(p) for p in err["loc"])
        key = ".".join(prefix + loc) or "(top level)"
        typ = err["type"]
        given = err.get("input")
        if typ == "missing":
            msg = f"missing section [{key}]" if len(prefix + loc) == 1 else f"missing key {key}"
        elif typ == "extra_forbidden":
            msg = f"unknown key {key}" if len(prefix + loc) > 1 else f"unknown section [{key}]"
        elif typ in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
            rng = _constraint_text(model, tuple(err["loc"]))
            msg = f"{key} must be in {rng} (got {given!r})" if rng else f"{key}: {err['msg']} (got {given!r})"
            if loc[-1] in ("rho", "rho_sat") and isinstance(given, int | float) and 0 < given < MIN_SOIL_DENSITY:
                msg += (
                    f": a density in kg/m³, not a unit weight (γ = {given:g} kN/m³ is ρ = 1000·γ/g = "
                    f"{1000 * given / 9.81:.0f} kg/m³)"
                )
        elif typ in ("float_parsing", "float_type", "int_parsing", "int_type", "int_from_float", "bool_for_number"):
            kind = "an integer" if typ.startswith("int") else "a number"
            msg = f"{key} must be {kind} (got {_toml(given)})"
        elif typ == "finite_number":
            msg = f"{key} must be a finite number (got {_toml(given)})"
        elif typ == "value_error":
            msg = f"{key}: {err['msg'].removeprefix('Value error, ')}"
        else:
            msg = f"{key}: {err['msg']} (got {given!r})"
        out.append((key, msg))
    return out


def _toml(v) -> str:
    """A value as the user wrote it in TOML (true, inf, nan), else its repr."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and not np.isfinite(v):
        return "nan" if np.isnan(v) else ("inf" if v > 0 else "-inf")
    return repr(v)


def _raise(exc: ValidationError, model, file, prefix=()):
    msgs = _messages(exc, model, prefix)
    key, first = msgs[0]
    text = first if len(msgs) == 1 else first + "".join(f"\n  also: {m}" for _, m in msgs[1:])
    raise SceneError(text, key=key, file=file)


def read_scene_data(path: str | Path) -> dict:
    path = Path(path)
    if path.is_dir():
        raise SceneError(f"is a folder, not a scene file: {path}", file=str(path))
    if not path.is_file():
        raise SceneError(f"scene file not found: {path}", file=str(path))
    try:
        return tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"not valid TOML: {exc}", file=str(path)) from None
    except UnicodeDecodeError:
        raise SceneError("not a text file", file=str(path)) from None
    except OSError as exc:
        raise SceneError(f"cannot read the scene file: {exc.strerror or exc}", file=str(path)) from None


def validate_data(data: dict, file: str | None = None, base_dir: str | os.PathLike[str] | None = None) -> Scene:
    """`base_dir`: where relative paths in the scene (geometry.profile) are looked up (default: the
    folder of `file` when it is a path, else the working directory)."""
    if base_dir is None and file and not file.startswith("<"):
        base_dir = Path(file).resolve().parent
    try:
        scene = Scene.model_validate(data, context={"base_dir": base_dir})
    except ValidationError as exc:
        _raise(exc, Scene, file)
    _check_mesh_size(scene, file)
    check_against_domain(scene, file)
    return scene


def _check_mesh_size(scene: Scene, file: str | None) -> None:
    """Refuse, before meshing, a mesh estimated above mesh.max_triangles."""
    from pfemkit.fem.mesh import estimated_triangles

    m = scene.mesh
    # a graded mesh: a lower bound from its coarsest elements (its fine layer is below the uniform count)
    estimate = estimated_triangles(scene.geometry.vertices(), m.max_area if m.grading is None else m.grading.deep_area)
    if estimate > m.max_triangles:
        raise SceneError(
            f"mesh.max_area = {m.max_area:g} m² gives at least {estimate:.3g} triangles for this "
            f"geometry, more than mesh.max_triangles = {m.max_triangles} (raise max_area, or "
            "max_triangles if the machine has the memory)",
            key="mesh.max_area",
            file=file,
        )


def check_against_domain(scene: Scene, file: str | None = None) -> None:
    """What a section can only be checked against the domain or another section: the phreatic line
    spans its x-range, load points lie on its boundary, no saturated density beside a pore pressure
    ratio (r_u is defined on the bulk weight of the column)."""
    from pfemkit.fem.loads import check_on_boundary
    from pfemkit.fem.pore_pressure import check_phreatic

    poly = scene.geometry.vertices()
    if scene.water is not None and scene.water.phreatic is not None:
        try:
            check_phreatic(np.asarray(scene.water.phreatic, float), (float(poly[:, 0].min()), float(poly[:, 0].max())))
        except ValueError as exc:
            raise SceneError(f"water.phreatic {exc}", key="water.phreatic", file=file) from None
    if scene.water is not None and scene.water.ru is not None:
        given = [("material.rho_sat", scene.material.rho_sat)]
        given += [(f"regions.{i}.material.rho_sat", r.material.rho_sat) for i, r in enumerate(scene.regions)]
        for key, value in given:
            if value is not None:
                raise SceneError(
                    f"{key}: a saturated density applies below a phreatic line; with water.ru the pore "
                    "pressure is r_u times the weight of the column at its bulk density rho (remove one of them)",
                    key=key,
                    file=file,
                )
    for i, load in enumerate(scene.loads):
        for name, point in (("from", load.from_), ("to", load.to)):
            try:
                check_on_boundary(poly, point)
            except ValueError as exc:
                raise SceneError(f"loads.{i}.{name}: {exc}", key=f"loads.{i}.{name}", file=file) from None
        if np.allclose(load.from_, load.to):
            raise SceneError(f"loads.{i}: 'from' and 'to' are the same point", key=f"loads.{i}.to", file=file)


@dataclass
class ResolvedPlugin:
    cls: PluginClass
    settings: Any

    def instance(self) -> Any:  # an instance of the kind the caller resolved (`LoadedScene.plugin`)
        return self.cls(self.settings)


@dataclass
class LoadedScene:
    scene: Scene
    file: str | None
    base_dir: Path
    raw: dict
    plugins: dict[str, ResolvedPlugin] = field(default_factory=dict)

    def plugin(self, kind: str) -> ResolvedPlugin:
        if kind not in self.plugins:
            resolve(self, [kind])
        return self.plugins[kind]


def resolve(loaded: LoadedScene, kinds: Iterable[str]) -> LoadedScene:
    """Import and validate the plugins of these kinds that the scene names (and no others)."""
    from pfemkit.plugin import registry

    for kind in kinds:
        if kind in loaded.plugins:
            continue
        section_name, name_key = PLUGIN_SECTIONS[kind]
        section: PluginSection = getattr(loaded.scene, section_name)
        name = getattr(section, name_key)
        try:
            cls = registry.load(kind, name, key=f"{section_name}.{name_key}")
        except SceneError as exc:
            exc.file = loaded.file
            raise
        try:
            settings = cls.Settings.model_validate(section.plugin_keys())
        except ValidationError as exc:
            _raise(exc, cls.Settings, loaded.file, prefix=(section_name,))
        loaded.plugins[kind] = ResolvedPlugin(cls, settings)
    from pfemkit.app.binding import check_bindings

    check_bindings(loaded)
    return loaded


def default_scene_data() -> dict:
    """The embedded default scene (the seed's Case 2 at its critical strength) as TOML data."""
    from importlib.resources import files

    return tomllib.loads((files("pfemkit.app.scenes") / "default.toml").read_text())


def load_data(
    data: dict,
    file: str | None = None,
    base_dir: str | os.PathLike[str] | None = None,
    overrides: list[str] | None = None,
    kinds=("material", "solver"),
) -> LoadedScene:
    """Override, validate and resolve scene data (a dict as TOML gives it; not modified).

    `file` names the scene in messages; relative paths in it are looked up in `base_dir`
    (default: the folder of `file` when it is a path, else the working directory).
    """
    data = copy.deepcopy(data)
    try:
        data = apply_overrides(data, overrides or [])
    except SceneError as exc:
        exc.file = file
        raise
    if base_dir is None:
        base_dir = Path(file).resolve().parent if file and not file.startswith("<") else Path.cwd()
    scene = validate_data(data, file, base_dir)
    loaded = LoadedScene(scene=scene, file=file, base_dir=Path(base_dir), raw=data)
    return resolve(loaded, kinds)


def load_scene(
    path: str | Path | None, overrides: list[str] | None = None, kinds=("material", "solver")
) -> LoadedScene:
    """Read, override, validate and resolve a scene; `path=None` is the embedded default."""
    if path is None:
        return load_data(default_scene_data(), "<default scene>", Path.cwd(), overrides, kinds)
    return load_data(read_scene_data(path), str(path), Path(path).resolve().parent, overrides, kinds)


def loaded_for_backend(
    data: dict, file: str | None, backend: str, overrides: list[str] | None = None, base_dir: str | Path | None = None
) -> LoadedScene:
    """The scene `data` (already overridden) with `solver.backend = backend`, validated and resolved."""
    data = copy.deepcopy(data)
    solver = data.get("solver", {}) or {}
    own = solver.get("backend", "clarabel") == backend
    data["solver"] = dict(solver) if own else {"backend": backend}
    data["solver"]["backend"] = backend
    return load_data(data, file, base_dir, overrides)


def scene_data(path: str | None, overrides: list[str]) -> tuple[dict, str]:
    """(overridden scene data, its name in messages) of a scene file, or of the embedded default."""
    if path is None:
        return apply_overrides(default_scene_data(), overrides), "<default scene>"
    return apply_overrides(read_scene_data(path), overrides), str(path)
