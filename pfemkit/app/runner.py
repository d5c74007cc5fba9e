"""A PFEM run with its outputs: the time loop of the engine, observed by the writers.

Into `out` (when given): `history.csv` (one row per step), `run.pvd` + `frame_NNNNN.vtu`
(ParaView), `checkpoint.npz` (every `output.checkpoint_every` steps and at the end),
`profile.png`, `peeq.png`, `velocity.png` and `run.json`. Without `out` nothing is written and
the run lives in memory only. Outputs observe the loop; they never change it.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

from pfemkit.app import output_folder
from pfemkit.app.build import build_loop
from pfemkit.app.history import History
from pfemkit.app.results import RunResult
from pfemkit.app.scene import LoadedScene, Scene
from pfemkit.app.vtk_output import write_pvd, write_vtu
from pfemkit.engine import checkpoint
from pfemkit.engine.dynamics import Loop, gravity_balance, run
from pfemkit.engine.initial_state import GRAVITY_BALANCE
from pfemkit.engine.model import Model, densities
from pfemkit.engine.site_conditions import node_pore_pressure, seismic_towards
from pfemkit.engine.state import RunState, max_displacement, mean_displacement, mean_velocity
from pfemkit.fem.fields import nodal_average

Progress = Callable[[str], None]


@dataclass
class Resumed:
    """Where a resumed run starts: the checkpointed state and the frames already written."""

    state: RunState
    frames: list[tuple[float, str]] = field(default_factory=list)


def write_frame(out: Path, state: RunState, frames: list[tuple[float, str]], scene: Scene, model: Model) -> None:
    mesh = state.mesh
    name = f"frame_{state.step:05d}.vtu"
    point_data = {
        "displacement": state.displacement,
        "velocity": state.velocity,
        "PEEQ": nodal_average(mesh, state.peeq),
        "stress": nodal_average(mesh, state.sigma),
    }
    p = node_pore_pressure(scene, mesh, densities(model, state.element_material))
    if p is not None:
        point_data["pore_pressure"] = p  # Pa, where the particles are now (the phreatic line is fixed)
    cell_data = {"material": state.element_material} if state.element_material.size else None
    write_vtu(out / name, mesh, point_data=point_data, cell_data=cell_data)
    frames[:] = [f for f in frames if f[1] != name] + [(state.t, name)]
    write_pvd(out / "run.pvd", frames)


def _bar(loop: Loop, state: RunState, show: bool):
    from tqdm import tqdm

    return tqdm(
        total=loop.time.t_end,
        initial=min(state.t, loop.time.t_end),
        unit="s",
        file=sys.stderr,
        disable=not show,
        dynamic_ncols=True,
        bar_format="{l_bar}{bar}| t={n:.2f}/{total:g} s [{elapsed}<{remaining}{postfix}]",
    )


def _describe(loaded: LoadedScene, loop: Loop) -> str:
    m, sc = loop.model, loaded.scene
    remesh = f"{sc.remesh.method} every {sc.remesh.every}" if loop.remesher else "off"
    towards = seismic_towards(sc, m.mesh)
    return (
        f"{loaded.file}: {m.mesh.n_triangles} triangles, material {m.law.name} "
        f"({'associated' if m.law.associated else 'non-associated'}), backend {m.backend.name}, "
        f"weakening {loop.weakening_name}, remeshing {remesh}"
        + ("" if towards is None else f"; seismic.kh = {sc.seismic.kh:g}: {towards}")
    )


class RunInterrupted(KeyboardInterrupt):
    """An interrupted run (Ctrl-C): the last complete state, checkpointed when the run has a folder."""

    def __init__(self, state: RunState, steps_this_run: int):
        super().__init__(f"interrupted after step {state.step}")
        self.state = state
        self.steps_this_run = steps_this_run


def already_stopped(out: Path, state: RunState) -> RunResult:
    """A resumed run that had stopped, with nothing changed: no step, no file touched."""
    try:
        summary = json.loads((out / "run.json").read_text())
    except (OSError, ValueError):
        summary = {"steps": state.step, "t": state.t, "stop_reason": state.stop_reason, "out": str(out)}
    summary = {**summary, "steps_this_run": 0, "already_stopped": True}
    return RunResult(summary=summary, state=state, history=[])


def run_scene(
    loaded: LoadedScene,
    out: str | os.PathLike[str] | None = None,
    *,
    resumed: Resumed | None = None,
    progress: Progress | None = None,
    bar: bool = False,
    key: str = "--out",
) -> RunResult:
    """Gravity balance (unless `resumed`), then dynamic steps until the slide stops or `time.t_end`.

    `out` is checked writable and locked against a second writer before the first solve (a
    SceneError naming `key` otherwise). `progress` receives one-line messages; `bar` shows a
    progress bar on standard error. A KeyboardInterrupt writes a checkpoint (with `out`) and
    propagates.
    """
    if out is None:
        return _run(loaded, None, resumed, progress, bar)
    folder = output_folder.prepare(out, key=key)
    with output_folder.FolderLock(folder, key=key):
        return _run(loaded, folder, resumed, progress, bar)


def _run(
    loaded: LoadedScene, out: Path | None, resumed: Resumed | None, progress: Progress | None, bar: bool
) -> RunResult:
    wall0 = time.perf_counter()
    say = progress or (lambda msg: None)
    sc = loaded.scene
    cfg = sc.output
    if resumed is not None:
        state, frames = resumed.state, list(resumed.frames)
        loop = build_loop(loaded, state.mesh, state.element_material if state.element_material.size else None)
        resumed_from: int | None = state.step
        history = History(None if out is None else out / "history.csv", resume_step=state.step)
    else:
        loop = build_loop(loaded)
        say(_describe(loaded, loop))
        state, record = gravity_balance(loop)
        record["elapsed_s"] = time.perf_counter() - wall0
        if record["initial_state"] != GRAVITY_BALANCE:
            say(f"initial state: {record['initial_state']}")
        resumed_from, frames = None, []
        history = History(None if out is None else out / "history.csv")
        history.append(record)
    scene_store = {"file": loaded.file, "data": loaded.raw}
    if out is not None and resumed_from is None:
        if cfg.vtu:
            write_frame(out, state, frames, sc, loop.model)
        checkpoint.write(out, state, scene_store, frames)

    totals = {"assembly_s": 0.0, "solve_s": 0.0, "remesh_s": 0.0, "map_s": 0.0}
    steps_here = 0
    split_here = 0  # steps of this invocation redone as smaller steps (`time.max_splits`)
    progress_bar = _bar(loop, state, bar and sys.stderr.isatty())
    warned = False
    try:
        for new, record in run(loop, state):
            record["elapsed_s"] = time.perf_counter() - wall0
            history.append(record)  # before the state: an interrupt in between repeats the row on resume
            state = new
            steps_here += 1
            split_here += int(record["substeps"] > 1)
            for k in totals:
                totals[k] += record[k]
            if record["below_base"] and not warned:
                warned = True
                say(
                    f"warning: step {state.step}: {record['below_base']} particles below the fixed base "
                    "(the remesher removed elements on it); results past this step are not physical"
                )
            if out is not None:
                if cfg.vtu and (state.step % cfg.every == 0 or state.stop_reason):
                    write_frame(out, state, frames, sc, loop.model)
                if state.step % cfg.checkpoint_every == 0 or state.stop_reason:
                    checkpoint.write(out, state, scene_store, frames)
            progress_bar.update(min(state.t, loop.time.t_end) - progress_bar.n)
            progress_bar.set_postfix_str(f"step {state.step}, v̄ {record['mean_velocity']:.2e} m/s")
    except KeyboardInterrupt:
        if out is not None:
            checkpoint.write(out, state, scene_store, frames)
            say(
                f"interrupted after step {state.step} (t = {state.t:g} s); checkpoint written; "
                f"resume with: pfemkit run --resume {out}"
            )
        raise RunInterrupted(state, steps_here) from None
    finally:
        progress_bar.close()
        history.close()
    if out is not None:
        if cfg.vtu and state.step > 0 and (not frames or frames[-1][1] != f"frame_{state.step:05d}.vtu"):
            write_frame(out, state, frames, sc, loop.model)
        checkpoint.write(out, state, scene_store, frames)
        if cfg.plots:
            from pfemkit.app.run_plots import plot_peeq, plot_profile, plot_velocity

            plot_profile(out / "profile.png", state)
            plot_peeq(out / "peeq.png", state)
            plot_velocity(out / "velocity.png", history.columns(), loop.time.stop_velocity)
            p = node_pore_pressure(sc, state.mesh, densities(loop.model, state.element_material))
            if p is not None:
                from pfemkit.app.plots import plot_pore_pressure

                plot_pore_pressure(out / "pore_pressure.png", state.mesh, p, sc, state.initial_polygon)

    wall = time.perf_counter() - wall0
    summary = {
        "steps": state.step,
        "t": round(state.t, 12),
        "stopped": state.stop_reason == "velocity",
        "max_displacement": max_displacement(state),
        "mean_displacement": mean_displacement(state),
        "mean_displacement_area_weighted": mean_displacement(replace(state, area_weighted=True)),
        "n_triangles": state.mesh.n_triangles,
        "wall_s": round(wall, 3),
        "backend": loop.model.backend.name,
        "out": None if out is None else str(out),
        "area_initial": state.area_initial,
        "area_final": state.mesh.area(),
        "stop_reason": state.stop_reason or "not stopped",
        "mean_velocity": mean_velocity(state),
        "peak_mean_velocity": state.peak_mean_velocity,
        "t_peak": state.t_peak,
        "detached": state.detached,
        "projected": state.projected,
        "unconverged_steps": state.unconverged,
        "split_steps": split_here,
        "dt": loop.time.dt,
        "material": loop.model.law.name,
        "weakening": loop.weakening_name,
        "remesh": f"{sc.remesh.method} every {sc.remesh.every}" if loop.remesher else None,
        "steps_this_run": steps_here,
        "resumed_from_step": resumed_from,
        "timing_s": {k: round(v, 3) for k, v in totals.items()},
    }
    if out is not None:
        output_folder.write_text_atomic(out / "run.json", json.dumps(summary, indent=1))
    per = f"{wall / steps_here:.2f} s/step" if steps_here else "no steps"
    say(
        f"{state.stop_reason or 'ran'}: {state.step} steps, t = {state.t:g} s, max displacement "
        f"{summary['max_displacement']:.3g} m, D = {summary['mean_displacement']:.3g} m, "
        f"area {summary['area_initial']:.4g} -> {summary['area_final']:.4g} m², {wall:.1f} s ({per})"
        + (f", out {out}" if out is not None else "")
    )
    return RunResult(summary=summary, state=state, history=history.records)
