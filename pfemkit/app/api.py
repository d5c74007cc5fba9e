"""The Python API: load a scene, compute its factor of safety, run it to deposition, sweep it.

    import pfemkit
    scene = pfemkit.load_scene("examples/case1.toml", {"mesh.max_area": 1.0})
    fos = pfemkit.factor_of_safety(scene)
    run = pfemkit.run("examples/case2.toml", out="case2-run")

The command line, `pfemkit sweep` and `pfemkit compare` call these same functions in process.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pfemkit.app.build import build_model
from pfemkit.app.results import FactorOfSafety, RunResult
from pfemkit.app.scene import LoadedScene, default_scene_data, load_data, read_scene_data
from pfemkit.engine import adaptive, strength_reduction
from pfemkit.engine.model import Model, densities
from pfemkit.engine.site_conditions import node_pore_pressure, seismic_towards
from pfemkit.errors import NumericalFailure
from pfemkit.fem.fields import equivalent_strain, nodal_average, plastic_strain

if TYPE_CHECKING:
    from pfemkit.app.sweep import SweepResult

SceneSource = str | os.PathLike[str] | Mapping[str, Any] | LoadedScene | None
Overrides = Mapping[str, Any] | Sequence[str] | None
Progress = Callable[[str], None]


def _override_items(overrides: Overrides) -> list[str]:
    """`--set` strings from a mapping of dotted keys to Python values (or strings as given)."""
    if overrides is None:
        return []
    if isinstance(overrides, Mapping):
        return [f"{key}={_toml(value)}" for key, value in overrides.items()]
    if isinstance(overrides, str):
        return [overrides]
    return list(overrides)


def _toml(value: Any) -> str:
    """A Python value as the TOML text that `--set` parses back to it."""
    import json

    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        return repr(float(value))
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{json.dumps(str(k))} = {_toml(v)}" for k, v in value.items()) + " }"
    return json.dumps(str(value))


def load_scene(
    source: SceneSource = None, overrides: Overrides = None, *, base_dir: str | os.PathLike[str] | None = None
) -> LoadedScene:
    """A validated scene from a TOML file, a dict shaped like one, or the embedded default (None).

    `overrides` are dotted keys with values, `{"material.c": 5e3}`, or `--set` strings,
    `["material.c=5e3"]`. A dict's relative paths are looked up in `base_dir` (default: the
    working directory). Bad input raises `pfemkit.SceneError` naming the key.
    """
    items = _override_items(overrides)
    if isinstance(source, LoadedScene):
        if not items:
            return source
        return load_data(source.raw, source.file, source.base_dir, items)
    if source is None:
        return load_data(default_scene_data(), "<default scene>", base_dir or Path.cwd(), items)
    if isinstance(source, Mapping):
        return load_data(dict(source), "<dict>", base_dir or Path.cwd(), items)
    path = Path(source)
    return load_data(read_scene_data(path), str(source), base_dir or path.resolve().parent, items)


def _mechanism(model: Model, result: strength_reduction.FosResult) -> tuple[float, np.ndarray, np.ndarray] | None:
    """(RF, nodal mechanism displacement (normalized), plastic-strain field) at the last stable RF, or
    at the unstable end where the stable trials have no mechanism (`FosResult.mechanism_trial`).

    Associated laws: the collapse mechanism of limit analysis, all of whose strain is plastic.
    Non-associated: the static increment from the gravity-balanced state to the last stable
    reduction, less its elastic part D⁻¹(σ − σ₀).
    """
    shown = result.mechanism_trial()
    if shown is None:
        return None
    rf, critical = shown
    assert critical.mechanism is not None  # mechanism_trial
    du = critical.mechanism
    dsigma = None
    if result.sigma0 is not None and critical.sigma is not None:
        dsigma = critical.sigma - result.sigma0
    eq = equivalent_strain(plastic_strain(model.ops, du, dsigma, model.compliance))
    scale = np.max(np.abs(du)) or 1.0
    return rf, du.reshape(-1, 2) / scale, nodal_average(model.mesh, eq)


# the coarse start (`strength_reduction.coarse_start`) pays where a limit analysis on the scene's mesh
# costs far more than the coarse search and its meshing (measured: docs/benchmarks.md, "Coarse start")
COARSE_START_MIN_TRIANGLES = 1000


def _coarse_model(loaded: LoadedScene, model: Model) -> Model | None:
    """The model of the scene at `coarse_start` × max_area whose FOS places an associated search's first
    trial, or None where the scene's search starts as it says."""
    scene = loaded.scene
    factor = scene.strength_reduction.coarse_start
    if (
        factor <= 1
        or not model.law.associated
        or model.mesh.n_triangles < COARSE_START_MIN_TRIANGLES
        or "rf_start" in scene.strength_reduction.model_fields_set
    ):
        return None
    update: dict[str, Any] = {"max_area": factor * scene.mesh.max_area}
    if scene.mesh.grading is not None:  # the same grading, every bound scaled alike
        update["grading"] = scene.mesh.grading.model_copy(update={"deep_area": factor * scene.mesh.grading.deep_area})
    mesh = scene.mesh.model_copy(update=update)
    coarse = replace(loaded, scene=scene.model_copy(update={"mesh": mesh}))
    try:
        # larger elements can overflow where the scene's own did not (a value near 1e308 that the scene's
        # validation lets through): no coarse start then
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            return build_model(coarse)
    except (FloatingPointError, NumericalFailure):
        return None


def _seismic_line(kh: float, towards: str) -> str:
    """The progress line of a seismic coefficient: limit-equilibrium codes apply kh in the failure's
    direction, pfemkit's acts along +x as the scene says, so a kh pushing into the slope is pointed out."""
    sign = "+" if kh > 0 else "-"
    hint = ""
    if towards == "into the slope":
        other = "-" if kh > 0 else "+"
        hint = f" (its face looks towards {other}x: kh {'<' if kh > 0 else '>'} 0 pushes it towards its toe)"
    return f"seismic.kh = {kh:g} (along {sign}x): {towards}{hint}"


def factor_of_safety(
    scene: SceneSource = None, overrides: Overrides = None, *, progress: Progress | None = None
) -> FactorOfSafety:
    """The factor of safety by strength reduction (`pfemkit fos`), with its failure mechanism.

    With `mesh.adapt.cycles` > 0 the mesh is first refined where the collapse mechanism dissipates
    (`engine.adaptive`); the result is then on the last mesh, its `solves` and `wall_s` count every
    cycle and `adapt` has one row per mesh. `progress` receives one line per trial. A solver
    breakdown raises `pfemkit.NumericalFailure`.
    """
    loaded = load_scene(scene, overrides)
    model = build_model(loaded)
    mesh_cfg = loaded.scene.mesh
    towards = seismic_towards(loaded.scene, model.mesh)
    if progress:
        progress(
            f"{loaded.file}: {model.mesh.n_triangles} triangles, material {model.law.name} "
            f"({'associated' if model.law.associated else 'non-associated'}), backend {model.backend.name}"
            + (f", {mesh_cfg.adapt.cycles} mesh adaptivity cycles" if mesh_cfg.adapt.cycles else "")
        )
        if towards is not None:
            progress(_seismic_line(loaded.scene.seismic.kh, towards))
    adapted = None
    if mesh_cfg.adapt.cycles:
        adapted = adaptive.adaptive_factor_of_safety(
            model, lambda mesh: build_model(loaded, mesh), mesh_cfg.adapt, progress, mesh_cfg.max_triangles
        )
        model, result = adapted.model, adapted.result
    else:
        coarse = _coarse_model(loaded, model)
        result = strength_reduction.factor_of_safety(model, progress=progress, coarse=coarse)
    mech = _mechanism(model, result)
    cfg = loaded.scene.strength_reduction
    assoc = result.associated
    return FactorOfSafety(
        fos=result.fos if result.found else None,
        bracket=(result.bracket[0], result.bracket[1]),
        solves=result.solves if adapted is None else adapted.solves,
        wall_s=result.wall_s if adapted is None else adapted.wall_s,
        n_triangles=model.mesh.n_triangles,
        backend=model.backend.name,
        material=model.law.name,
        associated=model.law.associated,
        mode=cfg.mode,
        tolerance=cfg.tolerance,
        found=result.found,
        trials=result.trials,
        mesh=model.mesh,
        search=result,
        associated_fos=(assoc.fos if assoc.found else None) if assoc is not None else None,
        critical_rf=result.critical_rf,
        mechanism_rf=None if mech is None else mech[0],
        mechanism=None if mech is None else mech[1],
        plastic_strain=None if mech is None else mech[2],
        pore_pressure=node_pore_pressure(loaded.scene, model.mesh, densities(model)),
        seismic_towards=towards,
        adapt=None
        if adapted is None
        else {
            "cycles": adapted.cycles,
            "solves": adapted.solves,
            "wall_s": round(adapted.wall_s, 3),
            "detail": adapted.detail,
        },
    )


def run(
    scene: SceneSource = None,
    overrides: Overrides = None,
    *,
    out: str | os.PathLike[str] | None = None,
    progress: Progress | None = None,
    bar: bool = False,
) -> RunResult:
    """A PFEM run from the gravity balance to deposition (`pfemkit run`).

    With `out`, the outputs of `pfemkit run --out` are written there (history, ParaView frames,
    checkpoints, plots, run.json) and the run can be resumed with `resume(out)`; without, the
    run lives in memory. `bar` shows a progress bar on a terminal.
    """
    from pfemkit.app.runner import run_scene

    return run_scene(load_scene(scene, overrides), out, progress=progress, bar=bar)


def resume(
    out: str | os.PathLike[str], overrides: Overrides = None, *, progress: Progress | None = None, bar: bool = False
) -> RunResult:
    """Continue the run checkpointed in `out` (e.g. to a later `time.t_end` given in `overrides`).

    A run that had stopped, resumed with nothing changed, takes no step and writes nothing
    (`summary["already_stopped"]`), as `pfemkit run --resume` does."""
    from pfemkit.app.runner import Resumed, already_stopped, run_scene
    from pfemkit.engine import checkpoint

    state, stored, frames = checkpoint.read(out)
    items = _override_items(overrides)
    if state.stop_reason and not items:
        return already_stopped(Path(out), state)
    loaded = load_data(stored["data"], stored.get("file"), overrides=items)
    return run_scene(loaded, out, resumed=Resumed(state, frames), progress=progress, bar=bar)


def sweep(
    scene: str | os.PathLike[str],
    grid: Mapping[str, Sequence[Any]],
    *,
    out: str | os.PathLike[str],
    overrides: Overrides = None,
    command: str = "run",
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool = False,
    plots: bool = True,
) -> SweepResult:
    """`command` ("run" or "fos") at every point of the cartesian grid of scene keys (`pfemkit sweep`).

    Returns a `SweepResult`; `OUT/sweep.csv` has one row per point. A rerun skips finished points.
    """
    from pfemkit.app import sweep as sweeps

    grids = [(key, list(values)) for key, values in grid.items()]
    return sweeps.sweep(
        scene,
        grids,
        out,
        _override_items(overrides),
        command=command,
        workers=workers,
        scheduler=scheduler,
        progress=progress,
        plots=plots,
    )
