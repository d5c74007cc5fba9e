"""Cost against problem size: wall time per static solve and per dynamic step, and peak memory.

    python benchmarks/scaling.py [--backends a,b] [--areas 0.64,0.16,...] [--budget S] [--out DIR]

Case 2 geometry (associated flow ψ = φ, so one solve is one conic program or one Newton
solve), over a ladder of mesh sizes up to about 20,000 triangles. Each (backend, size) runs
in its own interpreter (`--worker`), so `resource.getrusage(RUSAGE_SELF).ru_maxrss` is
that point's peak resident memory (interpreter and imports included); the memory exponent is
fitted to the growth over the smallest size's. Per point:

- static: the gravity balance at RF 1.5 (a large plastic zone), one `backend.solve`;
- step: one backward-Euler step (Δt = 0.5 s, RF 1.5) from the gravity state at RF 1.

Fitted exponent: least squares of log wall against log n_triangles over the sizes that
solved, per backend (cost ∝ n^k). A backend stops climbing once one point exceeded
`--budget` seconds. Writes DIR/scaling.csv, DIR/scaling.png and prints the exponents.
"""

from __future__ import annotations

import argparse
import csv
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
BACKENDS = ["clarabel", "cvxpy", "newton", "osqp"]
AREAS = [0.64, 0.16, 0.04, 0.02, 0.01]  # Case 2: about 230 to 22,000 triangles
RF = 1.5


def worker(backend: str, max_area: float) -> dict:
    import tomllib

    from pfemkit.app.build import build_model
    from pfemkit.app.scene import apply_overrides, loaded_for_backend
    from pfemkit.errors import NumericalFailure

    data = tomllib.loads((REPO / "examples" / "case2.toml").read_text())
    data = apply_overrides(data, ["material.psi=30.0", f"mesh.max_area={max_area:g}"])
    t0 = time.perf_counter()
    m = build_model(loaded_for_backend(data, "case2", backend))
    out = {
        "backend": backend,
        "max_area": max_area,
        "n_triangles": m.mesh.n_triangles,
        "build_s": time.perf_counter() - t0,
    }
    try:
        t0 = time.perf_counter()
        r = m.backend.solve(m.increment(RF, RF))
        out.update(static_s=time.perf_counter() - t0, static_status=r.status, static_iterations=r.iterations)
        grav = m.backend.solve(m.increment(1.0, 1.0))
        t0 = time.perf_counter()
        r = m.backend.solve(m.increment(RF, RF, sigma0=grav.sigma, dt=0.5, v0=np.zeros_like(grav.du)))
        out.update(step_s=time.perf_counter() - t0, step_status=r.status, step_iterations=r.iterations)
    except NumericalFailure as exc:
        out["error"] = str(exc)[:300]
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux
    return out


def exponent(n, t) -> float | None:
    n, t = np.asarray(n, float), np.asarray(t, float)
    ok = np.isfinite(t) & (t > 0)
    if ok.sum() < 2:
        return None
    return float(np.polyfit(np.log(n[ok]), np.log(t[ok]), 1)[0])


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4))
    for be in sorted({r["backend"] for r in rows}):
        rr = [r for r in rows if r["backend"] == be]
        for ax, key in zip(axes, ("static_s", "step_s", "peak_rss_mb")):
            pts = [(r["n_triangles"], r[key]) for r in rr if r.get(key)]
            if pts:
                x, y = zip(*pts)
                ax.loglog(x, y, "o-", label=be)
    for ax, title in zip(axes, ("static solve (s)", "dynamic step (s)", "peak RSS (MB)")):
        ax.set_xlabel("triangles")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worker", nargs=2, metavar=("BACKEND", "MAX_AREA"), help=argparse.SUPPRESS)
    ap.add_argument("--backends", default=",".join(BACKENDS))
    ap.add_argument("--areas", default=",".join(map(str, AREAS)), help="Case 2 mesh.max_area ladder (m²)")
    ap.add_argument("--budget", type=float, default=120.0, help="stop a backend after a point slower than this (s)")
    ap.add_argument("--timeout", type=float, default=900.0, help="kill a point after this many seconds")
    ap.add_argument("--out", default="benchmarks/out")
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(args.worker[0], float(args.worker[1]))))
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for be in [b for b in args.backends.split(",") if b]:
        for a in [float(x) for x in args.areas.split(",")]:
            t0 = time.perf_counter()
            try:
                p = subprocess.run(
                    [sys.executable, __file__, "--worker", be, str(a)],
                    capture_output=True,
                    text=True,
                    timeout=args.timeout,
                )
                lines = p.stdout.strip().splitlines()
                row = (
                    json.loads(lines[-1])
                    if p.returncode == 0 and lines
                    else {"backend": be, "max_area": a, "error": (p.stderr.strip().splitlines() or ["?"])[-1][:300]}
                )
            except subprocess.TimeoutExpired:
                row = {"backend": be, "max_area": a, "error": f"timeout after {args.timeout:g} s"}
            rows.append(row)
            print(json.dumps(row), flush=True)
            if "error" in row or time.perf_counter() - t0 > args.budget:
                break
    keys = [
        "backend",
        "max_area",
        "n_triangles",
        "build_s",
        "static_s",
        "static_iterations",
        "static_status",
        "step_s",
        "step_iterations",
        "step_status",
        "peak_rss_mb",
        "error",
    ]
    with open(out / "scaling.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    plot([r for r in rows if "n_triangles" in r], out / "scaling.png")
    print("backend    k_static  k_step  k_memory  largest n  (cost ∝ n^k, log-log least squares)")
    for be in dict.fromkeys(r["backend"] for r in rows):
        rr = [r for r in rows if r["backend"] == be and r.get("static_s")]
        if not rr:
            continue
        n = [r["n_triangles"] for r in rr]
        ks, kd = exponent(n, [r["static_s"] for r in rr]), exponent(n, [r.get("step_s", np.nan) for r in rr])
        base = rr[0]["peak_rss_mb"]  # the smallest size: interpreter and imports
        km = exponent(n[1:], [r["peak_rss_mb"] - base for r in rr[1:]]) if len(rr) > 2 else None
        fmt = lambda k: "   -  " if k is None else f"{k:6.2f}"  # noqa: E731
        print(f"{be:10s} {fmt(ks)}    {fmt(kd)}  {fmt(km)}    {max(n)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
