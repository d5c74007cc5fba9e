"""Cost of a real-size back-analysis on the SYNTHETIC Cà Mengoni-like section (seed §4).

    python benchmarks/real_case.py [--quick] [--out DIR] [--steps N] [--coarse-run RUN_DIR]
                                   [--sweep-csv SWEEP.csv] [--backends clarabel,newton] [--rebuild]

Scenes: `examples/ca_mengoni_synthetic/{static,dynamic}.toml` (~19,300 triangles at the seed's
25 m²). Every measurement is one `pfemkit` subprocess, so its peak resident memory is its own
(`os.wait4` rusage ru_maxrss of that child; KiB on Linux). Stages, in this order (results are
rewritten after each one, so an interrupted benchmark keeps what it finished):

1. static FOS, Mohr–Coulomb ψ = φ (associated) and ψ = 0 (non-associated), at the coarse size
   (`mesh.max_area = 800`, ~900 triangles); without --quick also at the full size (25 m²),
   the associated one first (the non-associated search is the slowest stage: it is last);
2. one dynamic run at the full size (coarse with --quick) for N steps (default 3, Δt = 1 s, no
   ParaView/PNG output) per backend (`clarabel`; `newton` if its plugin runs): wall time per
   step split into assembly / solve / remesh / map from the run's history.csv;
3. a coarse run of dynamic.toml to its stop (the seed's stop criterion), or the finished run
   given by --coarse-run: its steps = t_stop/Δt are the assumed steps per run of the grid
   (--sweep-csv: the mean `steps` of a finished coarse sweep instead);
4. the estimate of the seed's Fig. 13/14 grid (121 runs, RFC × RFF = 1:2:0.1): runs × (gravity
   balance + steps × s/step at full size), on this machine with 2 workers and on a Dask
   cluster of k machines like this one (2 worker processes each), in waves of 2k runs.

Writes DIR/real_case.csv (one row per measurement), DIR/real_case.jsonl (the same rows as JSON)
and DIR/real_case.md (tables + estimate). `--rebuild` only rewrites the CSV and Markdown from
DIR/real_case.jsonl (e.g. after stopping the benchmark during its slowest stage); with
--sweep-csv it also adds the estimate from the rows there.
Not part of the test suite. Measured on 2 shared cores (docs/tutorial-back-analysis.md): --quick
~3 min (plus ~2 min for stage 3 without --coarse-run); the full size ~80 s/solve and ~650 s per
dynamic step, i.e. ~10 min for the associated FOS, ~35 min for 3 steps, ~50 min for the
non-associated FOS: 1.5-2 h in all.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "ca_mengoni_synthetic"
FULL, COARSE = 25.0, 800.0  # mesh.max_area, m²
PHI = 29.0
GRID_RUNS, WORKERS, CLUSTERS = 121, 2, (4, 16, 64)
NO_OUTPUT = ["output.vtu=false", "output.plots=false"]


def pfemkit(args: list[str], log: Path) -> tuple[int, dict | None, float, float]:
    """Run `python -m pfemkit ARGS --json`; (exit code, JSON result, wall s, peak RSS MiB)."""
    log.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with open(log, "w") as fh:
        fh.write("pfemkit " + " ".join(args) + "\n")
        fh.flush()
        proc = subprocess.Popen(
            [sys.executable, "-m", "pfemkit", *args, "--json"], stdout=subprocess.PIPE, stderr=fh, text=True
        )
        out = proc.stdout.read()
        _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    lines = [ln for ln in out.splitlines() if ln.strip()]
    try:
        result = json.loads(lines[-1]) if lines else None
    except json.JSONDecodeError:
        result = None
    return proc.returncode, result, wall, usage.ru_maxrss / 1024.0


def sets(items: list[str]) -> list[str]:
    return [a for item in items for a in ("--set", item)]


def fos_row(max_area: float, psi: float, out: Path) -> dict:
    flow = "associated" if psi == PHI else "non-associated"
    tag = f"fos_{flow}_{max_area:g}"
    args = [
        "fos",
        str(EXAMPLE / "static.toml"),
        *sets([f"mesh.max_area={max_area}", f"material.psi={psi}"]),
        "--out",
        str(out / tag),
    ]
    code, r, wall, rss = pfemkit(args, out / f"{tag}.log")
    r = r or {}
    return {
        "stage": "fos",
        "variant": f"MC psi={psi:g} ({flow})",
        "backend": r.get("backend", "clarabel"),
        "max_area": max_area,
        "n_triangles": r.get("n_triangles"),
        "exit": code,
        "fos": r.get("fos"),
        "bracket": "" if "bracket" not in r else "[%.4f, %.4f]" % tuple(r["bracket"]),
        "solves": r.get("solves"),
        "wall_s": round(wall, 1),
        "s_per_solve": round(r["wall_s"] / r["solves"], 2) if r.get("solves") else None,
        "peak_rss_mib": round(rss),
        "command": "pfemkit " + " ".join(args),
    }


def history(run_dir: Path) -> list[dict]:
    with open(run_dir / "history.csv", newline="") as fh:
        return [{k: float(v) if v != "" else float("nan") for k, v in row.items()} for row in csv.DictReader(fh)]


def dynamic_row(max_area: float, backend: str, steps: int, out: Path) -> dict:
    run_dir = out / f"dyn_{backend}_{max_area:g}"
    # Newton's best setting on this sudden-weakening slope ('auto' makes one direct attempt first:
    # 122 against 128 s per full-size step, docs/tutorial-back-analysis.md §5)
    extra = ['solver.dynamic_nonassociated="substitute"'] if backend == "newton" else []
    args = [
        "run",
        str(EXAMPLE / "dynamic.toml"),
        *sets(
            [f"mesh.max_area={max_area}", f"solver.backend={backend}", f"time.t_end={float(steps)}", *extra, *NO_OUTPUT]
        ),
        "--out",
        str(run_dir),
    ]
    code, r, wall, rss = pfemkit(args, out / f"dyn_{backend}_{max_area:g}.log")
    row = {
        "stage": "dynamic",
        "variant": f"{steps} steps, dt = 1 s",
        "backend": backend,
        "max_area": max_area,
        "exit": code,
        "wall_s": round(wall, 1),
        "peak_rss_mib": round(rss),
        "command": "pfemkit " + " ".join(args),
    }
    if code != 0:  # the steps done before a failure are still timed
        err = [ln for ln in (out / f"dyn_{backend}_{max_area:g}.log").read_text().splitlines() if ln.strip()]
        row["error"] = err[-1][:300] if err else ""
    if not (run_dir / "history.csv").is_file():
        return row
    h = history(run_dir)
    dyn = h[1:]  # row 0 is the gravity balance
    mean = lambda k: round(statistics.fmean(x[k] for x in dyn), 3) if dyn else None  # noqa: E731
    return row | {
        "n_triangles": int(h[0]["n_triangles"]),
        "steps": len(dyn),
        "gravity_s": round(h[0]["wall_s"], 2),
        "s_per_step": mean("wall_s"),
        "assembly_s": mean("assembly_s"),
        "solve_s": mean("solve_s"),
        "remesh_s": mean("remesh_s"),
        "map_s": mean("map_s"),
        "nonassociated_iterations": mean("nonassociated_iterations"),
        "max_displacement": (r or {}).get("max_displacement"),
    }


def coarse_stop_row(out: Path, given: str | None) -> dict:
    """Steps to the stop of dynamic.toml at the coarse size (the assumed steps per grid run)."""
    if given:
        run_dir, args, code, wall, rss = Path(given), ["(given)", given], 0, None, None
    else:
        run_dir = out / f"dyn_stop_{COARSE:g}"
        args = [
            "run",
            str(EXAMPLE / "dynamic.toml"),
            *sets([f"mesh.max_area={COARSE}", *NO_OUTPUT]),
            "--out",
            str(run_dir),
        ]
        code, _, wall, rss = pfemkit(args, out / "dyn_stop.log")
    r = json.loads((run_dir / "run.json").read_text())
    h = history(run_dir)
    return {
        "stage": "coarse run to stop",
        "variant": "rfc 1.5, rff 2.0",
        "backend": r["backend"],
        "max_area": COARSE,
        "n_triangles": r["n_triangles"],
        "exit": code,
        "steps": r["steps"],
        "t": r["t"],
        "stopped": r["stopped"],
        "max_displacement": r["max_displacement"],
        "run_wall_s": r["wall_s"],
        "s_per_step": round(statistics.fmean(x["wall_s"] for x in h[1:]), 3),
        "wall_s": None if wall is None else round(wall, 1),
        "peak_rss_mib": None if rss is None else round(rss),
        "command": "pfemkit " + " ".join(args),
    }


def estimate(per_run_s: float) -> list[tuple[str, int, float]]:
    """(where, concurrent runs, wall s) for the 121-run grid, runs of equal length in waves."""
    rows = [(f"this machine, {WORKERS} workers", WORKERS, math.ceil(GRID_RUNS / WORKERS) * per_run_s)]
    for k in CLUSTERS:
        slots = WORKERS * k
        rows.append((f"Dask, {k} machines x {WORKERS} workers", slots, math.ceil(GRID_RUNS / slots) * per_run_s))
    return rows


def hours(s: float) -> str:
    if s >= 48 * 3600:
        return f"{s / 3600:.0f} h ({s / 86400:.1f} d)"
    return f"{s / 3600:.1f} h" if s >= 3600 else f"{s / 60:.0f} min"


def write(out: Path, rows: list[dict], steps_per_run: tuple[float, str] | None, contention: float = 1.0) -> None:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(out / "real_case.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    md = [
        "# Real-case benchmark (SYNTHETIC Cà Mengoni-like section)",
        "",
        f"Machine: {os.cpu_count()} cores, shared (load average {os.getloadavg()[0]:.1f} at the end).",
        "",
        "## Static FOS",
        "",
        "| variant | max_area m² | triangles | FOS | bracket | solves | s/solve | wall s | peak RSS MiB |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    md += [
        f"| {r['variant']} | {r['max_area']:g} | {r.get('n_triangles')} | "
        f"{'%.4f' % r['fos'] if r.get('fos') else 'exit %s' % r['exit']} | {r.get('bracket', '')} | "
        f"{r.get('solves')} | {r.get('s_per_solve')} | {r['wall_s']} | {r['peak_rss_mib']} |"
        for r in rows
        if r["stage"] == "fos"
    ]
    fos = {(r["max_area"], "non" in r["variant"]): r for r in rows if r["stage"] == "fos" and r.get("fos")}
    if (FULL, True) not in fos and (FULL, False) in fos and (COARSE, True) in fos:
        n, per = fos[(COARSE, True)]["solves"], fos[(FULL, False)]["s_per_solve"]
        md += [
            "",
            f"Non-associated FOS at the full size not measured here; at the coarse size's {n} solves and "
            f"the full size's {per} s/solve it would take about {hours(n * per)}.",
        ]
    md += [
        "",
        "## Dynamic steps (per step, mean over the steps; gravity balance separate)",
        "",
        "| backend | max_area m² | triangles | steps | gravity s | s/step | assembly | solve | remesh | map | "
        "non-assoc. its | peak RSS MiB |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r["stage"] == "dynamic":
            if r.get("s_per_step") is None:
                md.append(f"| {r['backend']} | {r['max_area']:g} | – | failed (exit {r['exit']}) | | | | | | | | |")
                continue
            md.append(
                f"| {r['backend']} | {r['max_area']:g} | {r['n_triangles']} | {r['steps']} | {r['gravity_s']} | "
                f"{r['s_per_step']} | {r['assembly_s']} | {r['solve_s']} | {r['remesh_s']} | {r['map_s']} | "
                f"{r['nonassociated_iterations']} | {r['peak_rss_mib']} |"
            )
        if r["stage"] == "coarse run to stop":
            md += [
                "",
                f"Coarse run to the stop ({r['n_triangles']} triangles at the end, {r['backend']}): "
                f"{r['steps']} steps, t = {r['t']:g} s, stopped = {r['stopped']}, max displacement "
                f"{r['max_displacement']:.1f} m, {r['s_per_step']} s/step.",
                "",
            ]
    failed = [r for r in rows if r["stage"] == "dynamic" and r["exit"] != 0]
    md += [""] + [
        f"{r['backend']}: stopped by signal {-r['exit']} after {r.get('steps', 0)} steps (timed above).\n"
        if r["exit"] < 0
        else f"{r['backend']} exited {r['exit']} after {r.get('steps', 0)} of the steps asked (timed above where any): "
        f"`{r.get('error', '')}`\n"
        for r in failed
    ]
    # a numerical failure (exit 3) is no basis for an estimate; an interrupted run's finished steps are
    full = [r for r in rows if r["stage"] == "dynamic" and r.get("s_per_step") is not None and r["exit"] != 3]
    if full and steps_per_run:
        n, why = steps_per_run
        md += [
            "## Estimate: the seed's Fig. 13/14 grid (121 runs, RFC x RFF = 1:2:0.1)",
            "",
            f"Assumed steps per run: {n:.1f} ({why}; coarse-mesh steps taken for the full mesh). Per run = gravity balance + steps x s/step, "
            "as measured above (one job of ours on the shared machine); runs of equal length in waves of the "
            "concurrent slots; a Dask machine is assumed like this one (2 worker processes). "
            "Two workers on 2 cores each get one core, so they run slower than the single measured job: "
            f"the last column multiplies by the slow-down {contention:.2f} measured as s/step of the coarse sweep's "
            "points (2 workers) over s/step of the coarse run alone (1.00: not measured).",
            "",
            "| backend | triangles | per run | where | concurrent runs | wall time | with slow-down |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in full:
            per_run = r["gravity_s"] + n * r["s_per_step"]
            for where, slots, wall in estimate(per_run):
                md.append(
                    f"| {r['backend']} | {r['n_triangles']} | {hours(per_run)} | {where} | {slots} | {hours(wall)} | "
                    f"{hours(wall * contention)} |"
                )
    (out / "real_case.md").write_text("\n".join(md) + "\n")


def grid_assumption(sweep_csv: str | None, stop: dict) -> tuple[tuple[float, str], float]:
    """(assumed steps per grid run, why) and the 2-worker slow-down, from a coarse sweep or run."""
    if not sweep_csv:
        return (stop["steps"], f"steps to the stop of the coarse run at rfc 1.5, rff 2.0, t = {stop['t']:g} s"), 1.0
    with open(sweep_csv, newline="") as fh:
        pts = [r for r in csv.DictReader(fh) if r.get("status") == "done"]
    steps = statistics.fmean(float(r["steps"]) for r in pts)
    # s per step with 2 workers (the gravity balance counted as one step) over the same alone
    swept = sum(float(r["wall_s"]) for r in pts) / sum(float(r["steps"]) + 1 for r in pts)
    contention = max(1.0, swept / (stop["run_wall_s"] / (stop["steps"] + 1)))
    return (steps, f"mean steps of the {len(pts)} points of {sweep_csv}"), contention


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="coarse size only (~900 triangles), a few minutes")
    ap.add_argument("--out", default="bench-real-case")
    ap.add_argument("--steps", type=int, default=3, help="dynamic steps to time (default 3)")
    ap.add_argument("--backends", default="clarabel,newton")
    ap.add_argument("--coarse-run", help="a finished run of dynamic.toml at mesh.max_area=800 (skips stage 3)")
    ap.add_argument("--sweep-csv", help="a finished sweep.csv: its mean steps are the assumed steps per run")
    ap.add_argument("--rebuild", action="store_true", help="only rewrite the CSV/Markdown from DIR/real_case.jsonl")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    size = COARSE if a.quick else FULL
    rows: list[dict] = []
    steps_per_run, contention = None, 1.0

    def done(row: dict) -> None:
        rows.append(row)
        print(json.dumps(row), flush=True)
        with open(out / "real_case.jsonl", "a") as fh:
            fh.write(json.dumps(row) + "\n")
        write(out, rows, steps_per_run, contention)

    if a.rebuild:
        rows = [json.loads(ln) for ln in (out / "real_case.jsonl").read_text().splitlines() if ln.strip()]
        stop = next((r for r in rows if r["stage"] == "coarse run to stop"), None)
        if stop is None and a.coarse_run:
            stop = coarse_stop_row(out, a.coarse_run)
            rows.append(stop)
        if stop is not None:
            steps_per_run, contention = grid_assumption(a.sweep_csv, stop)
        write(out, rows, steps_per_run, contention)
        return
    if (out / "real_case.jsonl").is_file():
        (out / "real_case.jsonl").unlink()  # a fresh benchmark
    for psi in (PHI, 0.0):
        done(fos_row(COARSE, psi, out))
    if not a.quick:
        done(fos_row(FULL, PHI, out))
    for backend in a.backends.split(","):
        if backend == "newton" and not (ROOT / "plugins" / "solver" / "newton.py").is_file():
            continue
        done(dynamic_row(size, backend, a.steps, out))
    stop = coarse_stop_row(out, a.coarse_run)
    steps_per_run, contention = grid_assumption(a.sweep_csv, stop)
    done(stop)
    if not a.quick:
        done(fos_row(FULL, 0.0, out))


if __name__ == "__main__":
    main()
