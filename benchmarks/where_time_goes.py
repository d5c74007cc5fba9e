"""Where the time of a strength-reduction FOS goes: solves, interior-point iterations, seconds per phase, peak memory.

    python benchmarks/where_time_goes.py [--scenes case1,case1-assoc,case2,case2-assoc] [--out DIR]

Each scene runs in its own process (so that peak memory is its own) with the clarabel backend,
whose methods are wrapped to attribute every conic solve to a phase:

  setup        mesh, assembly, model (no solve)
  gravity      the gravity-balanced state of a non-associated search (`backend.solve`, its passes)
  assoc        limit analyses of the associated search (the bracket top of a non-associated one)
  passes       the non-associated fixed-point passes of the trials (substitute problems)
  substitute   the limit analyses of the substitute cones (λ*, the search's margin)
  search       the rest of the search (cone and program building outside the solves, bookkeeping)

Per phase: conic solves, interior-point iterations, seconds inside Clarabel's solve, and seconds
in the phase outside it (building cones and programs). Prints a Markdown table and writes
DIR/where_time_goes.json.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENES = {
    "case1": (ROOT / "examples" / "case1.toml", []),
    "case1-assoc": (ROOT / "examples" / "case1.toml", ["material.psi=20"]),
    "case2": (ROOT / "examples" / "case2.toml", []),
    "case2-assoc": (ROOT / "examples" / "case2.toml", ["material.psi=30"]),
}
PHASES = ("setup", "gravity", "assoc", "passes", "substitute", "search")


def profile(scene: str, extra: list[str]) -> dict:
    """FOS of one scene with every clarabel solve attributed to a phase (in this process)."""
    from pfemkit.app.build import build_model
    from pfemkit.app.scene import load_scene
    from pfemkit.engine.strength_reduction import factor_of_safety

    path, overrides = SCENES[scene]
    stats = {p: {"solves": 0, "ipm_iterations": 0, "solver_s": 0.0, "wall_s": 0.0} for p in PHASES}
    t0 = time.perf_counter()
    # one solve at a time: the phases are attributed through this backend instance's methods, and the
    # spare instances of `strength_reduction.workers` > 1 would solve outside them
    model = build_model(load_scene(path, overrides + extra + ["strength_reduction.workers=1"]))
    stats["setup"]["wall_s"] = time.perf_counter() - t0
    backend = model.backend
    if backend.name != "clarabel":
        raise SystemExit(f"{scene}: only the clarabel backend is instrumented, not {backend.name}")
    stack: list[str] = []
    nested: list[float] = [0.0]  # wall time of phases nested in the current one, to keep phases exclusive

    def phased(method, label):
        def wrapper(*args, **kwargs):
            name = label(*args) if callable(label) else label
            stack.append(name)
            nested.append(0.0)
            t = time.perf_counter()
            try:
                return method(*args, **kwargs)
            finally:
                wall = time.perf_counter() - t
                inner = nested.pop()
                stack.pop()
                stats[name]["wall_s"] += wall - inner
                nested[-1] += wall

        return wrapper

    run = backend._run

    def counted_run(prog, *args, **kwargs):
        answer = run(prog, *args, **kwargs)
        s = stats[stack[-1] if stack else "search"]
        s["solves"] += 1
        s["ipm_iterations"] += int(answer.iterations)
        s["solver_s"] += answer.info["solve_s"]
        return answer

    backend._run = counted_run
    backend.solve = phased(backend.solve, "gravity")
    backend.stability = phased(backend.stability, lambda p: "assoc" if p.law.associated else "passes")
    load_multiplier = backend.load_multiplier
    backend.load_multiplier = phased(
        load_multiplier,
        lambda *a: "substitute" if stack and stack[-1] == "passes" else (stack[-1] if stack else "assoc"),
    )
    t1, c1 = time.perf_counter(), time.process_time()
    res = factor_of_safety(model)
    search_wall, search_cpu = time.perf_counter() - t1, time.process_time() - c1
    stats["search"]["wall_s"] = search_wall - sum(stats[p]["wall_s"] for p in PHASES if p not in ("setup", "search"))
    for s in stats.values():
        s["build_s"] = round(s["wall_s"] - s["solver_s"], 2)
        s["solver_s"] = round(s["solver_s"], 2)
        s["wall_s"] = round(s["wall_s"], 2)
    return {
        "scene": scene,
        "overrides": overrides + extra,
        "n_triangles": model.mesh.n_triangles,
        "fos": round(res.fos, 4),
        "bracket": [round(b, 4) for b in res.bracket],
        "search_solves": res.solves,
        "conic_solves": sum(s["solves"] for s in stats.values()),
        "ipm_iterations": sum(s["ipm_iterations"] for s in stats.values()),
        "search_s": round(search_wall, 2),
        "search_cpu_s": round(search_cpu, 2),  # less sensitive than wall time to the other jobs on the machine
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "loadavg": Path("/proc/loadavg").read_text().split()[0],
        "trials": [{"rf": round(t["rf"], 5), "stable": t["stable"], "detail": t["detail"]} for t in res.trials],
        "phases": stats,
    }


def table(rows: list[dict]) -> str:
    head = (
        "| scene | tree | triangles | FOS | bracket | conic solves | IPM iterations | search s (CPU s) | peak MB "
        "| per phase: solves / IPM iterations / s in Clarabel / s building |"
    )
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        phases = "; ".join(
            f"{p} {s['solves']} / {s['ipm_iterations']} / {s['solver_s']:.1f} / {s['build_s']:.1f}"
            for p, s in r["phases"].items()
            if s["solves"] or s["wall_s"] >= 0.05
        )
        lo, hi = r["bracket"]
        lines.append(
            f"| {r['scene']} | {r.get('tree', '')} | {r['n_triangles']} | {r['fos']:.4f} | [{lo:.4f}, {hi:.4f}] "
            f"| {r['conic_solves']} | {r['ipm_iterations']} | {r['search_s']:.1f} ({r['search_cpu_s']:.1f}) "
            f"| {r['peak_rss_mb']:.0f} | {phases} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default=",".join(SCENES))
    ap.add_argument("--set", action="append", default=[], help="extra scene override for every scene")
    ap.add_argument("--out", default="bench-where-time-goes")
    ap.add_argument(
        "--src",
        action="append",
        default=[],
        help="LABEL=DIR: also run the scenes with the pfemkit source tree DIR first on the path "
        "(e.g. an exported older commit), interleaved with this tree, for before/after in one run",
    )
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)  # child process: one scene, JSON on stdout
    a = ap.parse_args()
    if a.one:
        print(json.dumps(profile(a.one, a.set)))
        return
    trees = [tuple(s.split("=", 1)) for s in a.src] + [("this tree", str(ROOT))]
    rows = []
    for scene in a.scenes.split(","):
        for label, src in trees:
            cmd = [sys.executable, __file__, "--one", scene] + [x for s in a.set for x in ("--set", s)]
            env = dict(os.environ, PYTHONPATH=os.pathsep.join([src, os.environ.get("PYTHONPATH", "")]))
            out = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env, cwd=src).stdout
            row = json.loads(out.strip().splitlines()[-1])
            row["tree"] = label
            print(
                f"{scene} ({label}): FOS {row['fos']} {row['bracket']}, {row['conic_solves']} conic solves, "
                f"{row['ipm_iterations']} IPM iterations, {row['search_s']} s ({row['search_cpu_s']} s CPU)",
                flush=True,
            )
            rows.append(row)
    out_dir = Path(a.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "where_time_goes.json").write_text(json.dumps(rows, indent=1))
    print(table(rows))


if __name__ == "__main__":
    main()
