"""Dynamic runs at the critical strength (seed §3.1): Case 2 at RF = 1.953, Case 1 at RF = 1.40.

    python benchmarks/dynamic_case2.py [--case 2|1|both] [--out DIR] [--set KEY=VALUE]...

Runs `pfemkit.run` on `examples/case{1,2}.toml` (Δt = 0.5 s, remeshing every step with the
scene's defaults) and prints steps, time to stop, max displacement, D, area change and the
wall time per step split into assembly / solve / remesh / map, from the run's summary and
history. Minutes per case on 2 cores; not part of the test suite.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import pfemkit

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
CASES = {"2": ("case2.toml", 1.953), "1": ("case1.toml", 1.40)}


def run_case(case: str, out: Path, extra: list[str]) -> dict:
    scene, rf = CASES[case]
    target = out / f"case{case}"
    overrides = [f"reduction.rfc={rf}", f"reduction.rff={rf}", "time.dt=0.5", *extra]
    result = pfemkit.run(EXAMPLES / scene, overrides, out=target)
    summary, h = result.summary, result.history
    steps = h[1:]  # record 0 is the gravity balance
    per_step = {
        k: statistics.fmean(r[k] for r in steps) if steps else 0.0
        for k in ("wall_s", "assembly_s", "solve_s", "remesh_s", "map_s")
    }
    command = f"pfemkit run {EXAMPLES / scene} " + " ".join(f"--set {o}" for o in overrides) + f" --out {target}"
    return {
        "case": case,
        "rf": rf,
        "command": command,
        **summary,
        "gravity_s": h[0]["wall_s"],
        "per_step_s": per_step,
        "area_change": summary["area_final"] - summary["area_initial"],
    }


def report(r: dict) -> str:
    p = r["per_step_s"]
    return "\n".join(
        [
            f"Case {r['case']} at RF = {r['rf']}: {r['n_triangles']} triangles at the end, remesh: {r['remesh']}",
            f"  {r['command']}",
            f"  steps {r['steps']}, t = {r['t']:g} s ({r['stop_reason']}), peak mean velocity "
            f"{r['peak_mean_velocity']:.3g} m/s at t = {r['t_peak']:g} s",
            f"  max displacement {r['max_displacement']:.4g} m, D = {r['mean_displacement']:.4g} m, area "
            f"{r['area_initial']:.4g} -> {r['area_final']:.4g} m² ({100 * r['area_change'] / r['area_initial']:+.3f} %)",
            f"  wall {r['wall_s']:.1f} s (gravity balance {r['gravity_s']:.1f} s); per step {p['wall_s']:.2f} s = "
            f"assembly {p['assembly_s']:.3f} + solve {p['solve_s']:.2f} + remesh {p['remesh_s']:.3f} + map {p['map_s']:.3f}",
        ]
    )


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=["1", "2", "both"], default="2")
    ap.add_argument("--out", default="bench-dynamic")
    ap.add_argument("--set", dest="extra", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args()
    for c in ["2", "1"] if a.case == "both" else [a.case]:
        print(report(run_case(c, Path(a.out), a.extra)), flush=True)
