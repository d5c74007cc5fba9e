"""A graded mesh against the uniform one on the SYNTHETIC Cà Mengoni-like section (issue 16).

    python benchmarks/graded_mesh.py [--out DIR] [--depth 30] [--transition 60] [--deep-area 400]
                                     [--uniform-run DIR] [--graded-run DIR] [--timed-steps 3]

`examples/ca_mengoni_synthetic/dynamic.toml` (RFC 1.5, RFF 2.0, Δt = 1 s, stop below 1e-4 m/s) on
its uniform mesh (`mesh.max_area = 25`, 19,202 triangles) and graded (`[mesh.grading]`: 25 m² within
--depth of the free surface, √area growing over --transition to √--deep-area). Stages:

1. both runs to their stop (or the finished run folders given by --uniform-run / --graded-run):
   steps, stop time, triangles, D (each run's own: the particle mean on the uniform mesh, the
   area-weighted one on the graded mesh), the area-weighted D of both, the maximum displacement and
   MI of the final ground surface against observed.csv;
2. --timed-steps steps of each, alternately, in this one run (`time.t_end`), for the seconds of the
   gravity balance and of a step (the mean of the steps) and their ratio;
3. the 121-run RFC × RFF grid of the seed's Fig. 13/14 estimated as benchmarks/real_case.py does: in
   waves of 2 runs (2 workers on this machine), each the gravity balance plus the steps to the stop
   of its mesh's run at the seconds of stage 2.

Every run is a `pfemkit` subprocess (its peak memory its own). Prints a Markdown table and writes
DIR/graded_mesh.json.
Not part of the test suite: the uniform run to its stop takes about 20-40 min here.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
from real_case import pfemkit  # benchmarks/: a pfemkit subprocess, its wall seconds and peak memory

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "examples" / "ca_mengoni_synthetic" / "dynamic.toml"
GRID_RUNS, WORKERS = 121, 2


def run(out: Path, overrides: list[str], log: Path) -> tuple[float, float]:
    """`pfemkit run` of the scene into `out`: (wall s, peak resident MiB of the child)."""
    args = ["run", str(SCENE), "--out", str(out), "--set", "output.vtu=false"]
    for o in overrides:
        args += ["--set", o]
    code, _, wall, peak = pfemkit(args, log)
    if code != 0:
        raise SystemExit(f"pfemkit {' '.join(args)} exited {code} (log {log})")
    return wall, peak


def history(run_dir: Path) -> list[dict]:
    with open(run_dir / "history.csv", newline="") as fh:
        return [{k: float(v) for k, v in row.items() if v not in ("", None)} for row in csv.DictReader(fh)]


def figures(run_dir: Path) -> dict:
    """The final figures of a finished run folder."""
    from pfemkit.app.misfit import misfit_index
    from pfemkit.app.profiles import read_profile, run_surface
    from pfemkit.engine.checkpoint import read
    from pfemkit.engine.state import mean_displacement, mean_velocity

    state, _, _ = read(run_dir)
    rows = history(run_dir)
    here = SCENE.parent
    surface, _ = run_surface(run_dir)
    mi = misfit_index(read_profile(here / "initial.csv"), read_profile(here / "observed.csv"), surface)
    weighted = replace(state, area_weighted=True)
    return {
        "run": str(run_dir),
        "triangles_initial": int(rows[0]["n_triangles"]),
        "triangles_final": int(state.mesh.n_triangles),
        "steps": int(state.step),
        "t": float(state.t),
        "stop_reason": state.stop_reason,
        "D": mean_displacement(state),
        "D_area_weighted": mean_displacement(weighted),
        "D_particle_mean": mean_displacement(replace(state, area_weighted=False)),
        "mean_velocity": mean_velocity(state),
        "max_displacement": float(np.max(np.linalg.norm(state.displacement[: state.mesh.n_corners], axis=1))),
        "mi": mi.mi,
        "run_wall_s": sum(r["wall_s"] for r in rows),
    }


def timed(out: Path, overrides: list[str], steps: int, log: Path) -> dict:
    wall, peak = run(out, [*overrides, f"time.t_end={steps:g}"], log)
    rows = history(out)
    return {
        "gravity_s": rows[0]["wall_s"],
        "step_s": float(np.mean([r["wall_s"] for r in rows[1:]])),
        "steps": len(rows) - 1,
        "command_s": wall,
        "peak_mib": peak,
    }


def grid_hours(gravity_s: float, step_s: float, steps: int) -> float:
    return math.ceil(GRID_RUNS / WORKERS) * (gravity_s + steps * step_s) / 3600.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("bench-graded-mesh"))
    ap.add_argument("--depth", type=float, default=30.0)
    ap.add_argument("--transition", type=float, default=60.0)
    ap.add_argument("--deep-area", type=float, default=400.0)
    ap.add_argument("--uniform-run", type=Path, help="a finished uniform run folder (skips its run)")
    ap.add_argument("--graded-run", type=Path, help="a finished graded run folder (skips its run)")
    ap.add_argument("--timed-steps", type=int, default=3)
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    graded = [
        f"mesh.grading.depth={a.depth:g}",
        f"mesh.grading.transition={a.transition:g}",
        f"mesh.grading.deep_area={a.deep_area:g}",
    ]
    meshes = {"uniform": ([], a.uniform_run), "graded": (graded, a.graded_run)}
    result: dict = {"grading": {"depth": a.depth, "transition": a.transition, "deep_area": a.deep_area}}
    for name, (overrides, given) in meshes.items():
        folder = given or a.out / f"{name}-run"
        if given is None:
            run(folder, overrides, a.out / f"{name}-run.log")
        result[name] = figures(folder)
    for name, (overrides, _) in meshes.items():  # one after the other, in this run
        result[name]["timed"] = timed(a.out / f"{name}-timed", overrides, a.timed_steps, a.out / f"{name}-timed.log")
    for name in meshes:
        r = result[name]
        r["grid_h"] = grid_hours(r["timed"]["gravity_s"], r["timed"]["step_s"], r["steps"])
    u, g = result["uniform"], result["graded"]
    result["ratios"] = {
        "triangles": g["triangles_initial"] / u["triangles_initial"],
        "D_area_weighted": g["D_area_weighted"] / u["D_area_weighted"] - 1.0,
        "D_each_own": g["D"] / u["D"] - 1.0,
        "mi": g["mi"] / u["mi"] - 1.0,
        "step_s": u["timed"]["step_s"] / g["timed"]["step_s"],
        "gravity_s": u["timed"]["gravity_s"] / g["timed"]["gravity_s"],
    }
    (a.out / "graded_mesh.json").write_text(json.dumps(result, indent=2))
    print(
        "| mesh | triangles (initial / final) | steps, t stop | D (own) | D area-weighted | max displacement | MI "
        "| gravity s | s / step | peak MiB | 121-run grid, 2 workers |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name in meshes:
        r = result[name]
        print(
            f"| {name} | {r['triangles_initial']:,} / {r['triangles_final']:,} | {r['steps']}, {r['t']:g} s "
            f"| {r['D']:.3f} m | {r['D_area_weighted']:.3f} m | {r['max_displacement']:.2f} m | {r['mi']:.4f} "
            f"| {r['timed']['gravity_s']:.1f} | {r['timed']['step_s']:.1f} | {r['timed']['peak_mib']:.0f} "
            f"| {r['grid_h']:.2f} h |"
        )
    q = result["ratios"]
    print(
        f"\ngraded / uniform: triangles {q['triangles']:.2f}; D (area-weighted) {100 * q['D_area_weighted']:+.2f} %, "
        f"D (each its own) {100 * q['D_each_own']:+.2f} %, MI {100 * q['mi']:+.2f} %; "
        f"uniform / graded: s per step {q['step_s']:.2f}x, gravity {q['gravity_s']:.2f}x"
    )


if __name__ == "__main__":
    main()
