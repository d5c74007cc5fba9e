"""Dynamic runs at the critical strength (seed §3.1): Case 2 at RF = 1.953, Case 1 at RF = 1.40.

    python benchmarks/dynamic_case2.py [--case 2|1|both] [--out DIR] [--set KEY=VALUE]...

Runs `pfemkit run` on `examples/case{1,2}.toml` (Δt = 0.5 s, remeshing every step with the
scene's defaults) and prints steps, time to stop, max displacement, D, area change and the
wall time per step split into assembly / solve / remesh / map, from the run's `run.json`
and `history.csv`. Minutes per case on 2 cores; not part of the test suite.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

from pfemkit.app.cli import main as pfemkit
from pfemkit.app.history import read as read_history

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
CASES = {"2": ("case2.toml", 1.953), "1": ("case1.toml", 1.40)}


def run_case(case: str, out: Path, extra: list[str]) -> dict:
    scene, rf = CASES[case]
    target = out / f"case{case}"
    args = ["run", str(EXAMPLES / scene), "--set", f"reduction.rfc={rf}", "--set", f"reduction.rff={rf}",
            "--set", "time.dt=0.5", "--out", str(target), "--json"]
    for item in extra:
        args += ["--set", item]
    code = pfemkit(args)
    if code != 0:
        raise SystemExit(f"case {case}: pfemkit run exited {code}")
    summary = json.loads((target / "run.json").read_text())
    h = read_history(target / "history.csv")
    steps = slice(1, None)  # row 0 is the gravity balance
    per_step = {k: statistics.fmean(h[k][steps]) if len(h[k]) > 1 else 0.0
                for k in ("wall_s", "assembly_s", "solve_s", "remesh_s", "map_s")}
    return {"case": case, "rf": rf, "command": "pfemkit " + " ".join(args), **summary,
            "gravity_s": h["wall_s"][0], "per_step_s": per_step,
            "area_change": summary["area_final"] - summary["area_initial"]}


def report(r: dict) -> str:
    p = r["per_step_s"]
    return "\n".join([
        f"Case {r['case']} at RF = {r['rf']}: {r['n_triangles']} triangles at the end, remesh: {r['remesh']}",
        f"  {r['command']}",
        f"  steps {r['steps']}, t = {r['t']:g} s ({r['stop_reason']}), peak mean velocity "
        f"{r['peak_mean_velocity']:.3g} m/s at t = {r['t_peak']:g} s",
        f"  max displacement {r['max_displacement']:.4g} m, D = {r['mean_displacement']:.4g} m, area "
        f"{r['area_initial']:.4g} -> {r['area_final']:.4g} m² ({100 * r['area_change'] / r['area_initial']:+.3f} %)",
        f"  wall {r['wall_s']:.1f} s (gravity balance {r['gravity_s']:.1f} s); per step {p['wall_s']:.2f} s = "
        f"assembly {p['assembly_s']:.3f} + solve {p['solve_s']:.2f} + remesh {p['remesh_s']:.3f} + map {p['map_s']:.3f}",
    ])


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=["1", "2", "both"], default="2")
    ap.add_argument("--out", default="bench-dynamic")
    ap.add_argument("--set", dest="extra", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args()
    for c in (["2", "1"] if a.case == "both" else [a.case]):
        print(report(run_case(c, Path(a.out), a.extra)), flush=True)
