"""`pfemkit run [SCENE]`: a PFEM landslide run, from gravity balance to deposition.

Writes into --out DIR: `history.csv` (one row per step), `run.pvd` + `frame_NNNNN.vtu`
(ParaView), `checkpoint.npz` (every `output.checkpoint_every` steps and at the end),
`profile.png`, `peeq.png`, `velocity.png` and `run.json`. `--resume DIR` continues the
run checkpointed in DIR with the scene stored there (plus any new --set), e.g. to a later
`time.t_end` or, after the slide stopped, with new reduction factors.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from .. import checkpoint
from ..cli import add_scene_arguments, emit_json, progress
from ..dynamics import gravity_balance, run, setup
from ..errors import SceneError
from ..fields import nodal_average
from ..history import History
from ..history import read as read_history
from ..scene import LoadedScene, apply_overrides, load_scene, read_scene_data, resolve, validate_data
from ..state import RunState, mean_displacement, max_displacement, mean_velocity
from ..vtk_output import write_pvd, write_vtu


def add_arguments(p) -> None:
    add_scene_arguments(p, scene_optional=True)
    p.add_argument("--out", default=None, help="output folder (default: ./<scene name>-run)")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the run checkpointed in DIR (its outputs are extended in place)")


def _loaded_from_data(data: dict, file: str | None) -> LoadedScene:
    scene = validate_data(data, file)
    base = Path(file).resolve().parent if file and not file.startswith("<") else Path.cwd()
    return resolve(LoadedScene(scene=scene, file=file, base_dir=base, raw=data), ("material", "solver"))


def _changed_sections(a: dict, b: dict) -> list[str]:
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


def _resume_scene(args):
    state, stored, frames = checkpoint.read(args.resume)
    data = apply_overrides(json.loads(json.dumps(stored["data"])), args.overrides)
    if args.scene:
        given = apply_overrides(read_scene_data(args.scene), args.overrides)
        diff = _changed_sections(given, data)
        if diff:
            progress(f"warning: {args.scene} differs from the scene checkpointed in {args.resume} in "
                     f"{', '.join('[' + k + ']' for k in diff)}; the checkpointed scene is used (change keys with --set)")
    return _loaded_from_data(data, stored.get("file")), state, frames


def _frame(out: Path, state: RunState, frames: list) -> None:
    mesh = state.mesh
    name = f"frame_{state.step:05d}.vtu"
    point_data = {
        "displacement": state.displacement,
        "velocity": state.velocity,
        "PEEQ": nodal_average(mesh, state.peeq),
        "stress": nodal_average(mesh, state.sigma),
    }
    cell_data = {"material": state.element_material} if state.element_material.size else None
    write_vtu(out / name, mesh, point_data=point_data, cell_data=cell_data)
    frames[:] = [f for f in frames if f[1] != name] + [(state.t, name)]
    write_pvd(out / "run.pvd", frames)


def _bar(loop, state):
    from tqdm import tqdm

    return tqdm(total=loop.time.t_end, initial=min(state.t, loop.time.t_end), unit="s", file=sys.stderr,
                disable=not sys.stderr.isatty(), dynamic_ncols=True,
                bar_format="{l_bar}{bar}| t={n:.2f}/{total:g} s [{elapsed}<{remaining}{postfix}]")


def main(args) -> int:
    wall0 = time.perf_counter()
    if args.resume:
        if args.out and Path(args.out).resolve() != Path(args.resume).resolve():
            raise SceneError("--out cannot be combined with --resume: the run continues in its own folder "
                             f"({args.resume})", key="--out")
        loaded, state, frames = _resume_scene(args)
        out = Path(args.resume)
        loop = setup(loaded, mesh=state.mesh)
        resumed_from = state.step
        history = History(out / "history.csv", resume_step=state.step)
        stored_file = loaded.file
    else:
        loaded = load_scene(args.scene, args.overrides)
        sc = loaded.scene
        stem = sc.name or (Path(args.scene).stem if args.scene else "default")
        out = Path(args.out or f"{stem}-run")
        out.mkdir(parents=True, exist_ok=True)
        loop = setup(loaded)
        progress(f"{loaded.file}: {loop.model.mesh.n_triangles} triangles, material {loop.model.law.name} "
                 f"({'associated' if loop.model.law.associated else 'non-associated'}), backend "
                 f"{loop.model.backend.name}, weakening {loop.weakening_name}, remeshing "
                 f"{loaded.scene.remesh.method + ' every ' + str(loaded.scene.remesh.every) if loop.remesher else 'off'}")
        state, record = gravity_balance(loop)
        record["elapsed_s"] = time.perf_counter() - wall0
        resumed_from = None
        frames = []
        history = History(out / "history.csv")
        history.append(record)
        stored_file = loaded.file
    sc = loaded.scene
    scene_store = {"file": stored_file, "data": loaded.raw}
    cfg = sc.output
    if cfg.vtu and resumed_from is None:
        _frame(out, state, frames)
    if resumed_from is None:
        checkpoint.write(out, state, scene_store, frames)

    totals = {"assembly_s": 0.0, "solve_s": 0.0, "remesh_s": 0.0, "map_s": 0.0}
    steps_here = 0
    bar = _bar(loop, state)
    interrupted = warned = False
    try:
        for new, record in run(loop, state):
            record["elapsed_s"] = time.perf_counter() - wall0
            history.append(record)  # before the state: an interrupt in between repeats the row on resume
            state = new
            steps_here += 1
            for k in totals:
                totals[k] += record[k]
            if record["below_base"] and not warned:
                warned = True
                progress(f"warning: step {state.step}: {record['below_base']} particles below the fixed base "
                         "(the remesher removed elements on it); results past this step are not physical")
            if cfg.vtu and (state.step % cfg.every == 0 or state.stop_reason):
                _frame(out, state, frames)
            if state.step % cfg.checkpoint_every == 0 or state.stop_reason:
                checkpoint.write(out, state, scene_store, frames)
            bar.update(min(state.t, loop.time.t_end) - bar.n)
            bar.set_postfix_str(f"step {state.step}, v̄ {record['mean_velocity']:.2e} m/s")
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
        history.close()
    if interrupted:
        checkpoint.write(out, state, scene_store, frames)
        again = f"pfemkit run --resume {out}"
        progress(f"interrupted after step {state.step} (t = {state.t:g} s); checkpoint written; resume with: {again}")
        return 130
    if cfg.vtu and state.step > 0 and (not frames or frames[-1][1] != f"frame_{state.step:05d}.vtu"):
        _frame(out, state, frames)
    checkpoint.write(out, state, scene_store, frames)
    if cfg.plots:
        from ..run_plots import plot_peeq, plot_profile, plot_velocity

        plot_profile(out / "profile.png", state)
        plot_peeq(out / "peeq.png", state)
        plot_velocity(out / "velocity.png", read_history(out / "history.csv"), loop.time.stop_velocity)

    wall = time.perf_counter() - wall0
    summary = {
        "steps": state.step,
        "t": round(state.t, 12),
        "stopped": state.stop_reason == "velocity",
        "max_displacement": max_displacement(state),
        "mean_displacement": mean_displacement(state),
        "n_triangles": state.mesh.n_triangles,
        "wall_s": round(wall, 3),
        "backend": loop.model.backend.name,
        "out": str(out),
        "area_initial": state.area_initial,
        "area_final": state.mesh.area(),
        "stop_reason": state.stop_reason or "not stopped",
        "mean_velocity": mean_velocity(state),
        "peak_mean_velocity": state.peak_mean_velocity,
        "t_peak": state.t_peak,
        "detached": state.detached,
        "projected": state.projected,
        "unconverged_steps": state.unconverged,
        "dt": loop.time.dt,
        "material": loop.model.law.name,
        "weakening": loop.weakening_name,
        "remesh": f"{sc.remesh.method} every {sc.remesh.every}" if loop.remesher else None,
        "steps_this_run": steps_here,
        "resumed_from_step": resumed_from,
        "timing_s": {k: round(v, 3) for k, v in totals.items()},
    }
    (out / "run.json").write_text(json.dumps(summary, indent=1))
    per = f"{wall / steps_here:.2f} s/step" if steps_here else "no steps"
    progress(f"{state.stop_reason or 'ran'}: {state.step} steps, t = {state.t:g} s, max displacement "
             f"{summary['max_displacement']:.3g} m, D = {summary['mean_displacement']:.3g} m, "
             f"area {summary['area_initial']:.4g} -> {summary['area_final']:.4g} m², {wall:.1f} s ({per}), out {out}")
    if args.json:
        emit_json(summary)
    else:
        print(f"steps {state.step} t {state.t:g} stopped {summary['stopped']} max_displacement "
              f"{summary['max_displacement']:.4g} D {summary['mean_displacement']:.4g} wall_s {wall:.2f} out {out}")
    return 0
