"""Scene files: TOML validated by pydantic, plugin keys validated by each plugin's model.

Every field carries its unit and range; an invalid scene raises `SceneError` naming the
file, the dotted key and the allowed range (the command line turns it into exit 2).
A scene resolves only the plugins it needs: `resolve(scene, kinds)`.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import (BaseModel, ConfigDict, Field, PrivateAttr, ValidationError, ValidationInfo, field_validator,
                      model_validator)

from .errors import SceneError
from .geometry import normalize_polygon, seed_slope


class Section(BaseModel):
    model_config = ConfigDict(extra="forbid")


class PluginSection(BaseModel):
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
        return self


class GeometrySection(Section):
    polygon: list[tuple[float, float]] | None = Field(None, description="closed ground profile, m")
    slope: SlopeBuilder | None = Field(None, description="the seed's Fig. 2 slope, built from its lengths")
    profile: str | None = Field(None, description="ground-surface CSV (x,y), path relative to the scene file; "
                                "the domain is the area under it down to base_y")
    base_y: float | None = Field(None, description="elevation of the horizontal base under 'profile', m")
    _profile_vertices: np.ndarray | None = PrivateAttr(None)

    @field_validator("profile")
    @classmethod
    def _read_profile(cls, v, info: ValidationInfo):
        if v is None:
            return v
        from .profiles import ProfileError, read_profile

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
            from .profiles import polygon_under, read_profile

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
            return self._profile_vertices.copy()
        return normalize_polygon(self.polygon)


class MeshSection(Section):
    max_area: float = Field(gt=0, description="Triangle area constraint, m²")
    min_angle: float = Field(30.0, gt=0, le=34, description="Triangle minimum-angle constraint, degrees")


class MaterialSection(PluginSection):
    law: str = Field("mohr-coulomb", description="material plugin name")
    E: float = Field(gt=0, description="Young's modulus, Pa")
    nu: float = Field(ge=0, lt=0.5, description="Poisson's ratio")
    rho: float = Field(gt=0, description="density, kg/m³")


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
        1e-3, ge=0, description="a step whose second-order area change |Σ A_e det ∇Δu_e| / A (the area the finite "
        "update adds beyond the volumetric strain, ∝ Δt²) exceeds this is redone as two half steps; 0 never splits"
    )
    max_splits: int = Field(3, ge=0, le=10, description="halvings of dt at most within one step (dt / 2^max_splits)")


class StrengthReductionSection(Section):
    tolerance: float = Field(0.005, gt=0, le=0.5, description="width of the final RF bracket")
    mode: Literal["both", "c", "phi"] = Field(
        "both", description="'both': c/RF and tan(phi)/RF; 'c' or 'phi': only that one, the other at [reduction]"
    )
    rf_start: float = Field(1.0, gt=0, description="first RF tried")
    rf_max: float = Field(50.0, gt=1, description="give up bracketing above this RF")
    associated_bound: bool = Field(
        True, description="non-associated laws: bound the search by the associated counterpart's FOS first"
    )
    warm_start: bool = Field(
        False, description="non-associated laws: start a trial's fixed point from the stress of the nearest stable "
        "trial below it (a failed warm start is confirmed from the associated answer); off by default: it saved "
        "5 of 57 solves on Case 1 at 343 triangles but cost 3 more (68 -> 71, IPM iterations 939 -> 1015) at 715"
    )


class RemeshSection(PluginSection):
    method: str = Field("alpha-shape", description="remesher plugin name")
    every: int = Field(1, ge=1, description="remesh every this many steps")
    min_motion: float = Field(
        1e-3, ge=0, description="skip a due remesh while no particle has moved more than this fraction of the "
        "element size √max_area since the last one: remeshing a body at rest only adds mapping noise (the coarse "
        "real case crept at 3-8e-4 m/s with a remesh every step, and came to rest without); 0 remeshes always"
    )
    enabled: bool = Field(True, description="remesh in dynamic runs; false keeps the initial connectivity "
                          "(updated-Lagrangian FEM without PFEM remeshing)")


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


class Scene(Section):
    name: str | None = Field(None, description="a label for outputs")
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


# --------------------------------------------------------------------------- loading

PLUGIN_SECTIONS = {  # kind -> (section, key naming the plugin)
    "material": ("material", "law"),
    "solver": ("solver", "backend"),
    "remesher": ("remesh", "method"),
    "mapper": ("mapping", "method"),
    "weakening": ("weakening", "law"),
}


def parse_value(text: str):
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
        node = data
        for p in parts[:-1]:
            nxt = node.setdefault(p, {})
            if not isinstance(nxt, dict):
                raise SceneError(f"--set {key}: {p!r} is not a section", key=key)
            node = nxt
        node[parts[-1]] = parse_value(value.strip())
    return data


def _constraint_text(model: type[BaseModel], loc: tuple) -> str | None:
    """'[0, 0.5)'-style range of the field at loc, from its pydantic constraints."""
    cls = model
    info = None
    for part in loc:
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
        elif typ in ("float_parsing", "float_type", "int_parsing", "int_type", "int_from_float"):
            kind = "an integer" if typ.startswith("int") else "a number"
            msg = f"{key} must be {kind} (got {given!r})"
        elif typ == "value_error":
            msg = f"{key}: {err['msg'].removeprefix('Value error, ')}"
        else:
            msg = f"{key}: {err['msg']} (got {given!r})"
        out.append((key, msg))
    return out


def _raise(exc: ValidationError, model, file, prefix=()):
    msgs = _messages(exc, model, prefix)
    key, first = msgs[0]
    text = first if len(msgs) == 1 else first + "".join(f"\n  also: {m}" for _, m in msgs[1:])
    raise SceneError(text, key=key, file=file)


def read_scene_data(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"scene file not found: {path}", file=str(path))
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"not valid TOML: {exc}", file=str(path)) from None
    except UnicodeDecodeError:
        raise SceneError("not a text file", file=str(path)) from None


def validate_data(data: dict, file: str | None = None, base_dir: str | Path | None = None) -> Scene:
    """`base_dir`: where relative paths in the scene (geometry.profile) are looked up (default: the
    folder of `file` when it is a path, else the working directory)."""
    if base_dir is None and file and not file.startswith("<"):
        base_dir = Path(file).resolve().parent
    try:
        return Scene.model_validate(data, context={"base_dir": base_dir})
    except ValidationError as exc:
        _raise(exc, Scene, file)


@dataclass
class ResolvedPlugin:
    cls: type
    settings: Any

    def instance(self):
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


def resolve(loaded: LoadedScene, kinds) -> LoadedScene:
    """Import and validate the plugins of these kinds that the scene names (and no others)."""
    from . import registry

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
    if "material" in loaded.plugins and "solver" in loaded.plugins:
        law = loaded.plugins["material"].instance()
        backend = loaded.plugins["solver"].instance()
        reason = backend.check_material(law)
        if reason:
            raise SceneError(f"solver.backend: {reason}", key="solver.backend", file=loaded.file)
    return loaded


def load_scene(path: str | Path | None, overrides: list[str] | None = None, kinds=("material", "solver")) -> LoadedScene:
    """Read, override, validate and resolve a scene; `path=None` is the embedded default."""
    if path is None:
        from importlib.resources import files

        res = files("pfemkit.scenes") / "default.toml"
        data = tomllib.loads(res.read_text())
        file, base = "<default scene>", Path.cwd()
    else:
        data = read_scene_data(path)
        file, base = str(path), Path(path).resolve().parent
    try:
        data = apply_overrides(data, overrides or [])
    except SceneError as exc:
        exc.file = file
        raise
    scene = validate_data(data, file, base)
    loaded = LoadedScene(scene=scene, file=file, base_dir=base, raw=data)
    return resolve(loaded, kinds)
