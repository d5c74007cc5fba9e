"""Case 2 past failure: D, max displacement and time to stop against Δt (0.5, 0.25, 0.125 s).

    python benchmarks/timestep_convergence.py [--out DIR] [--rfc 1.953] [--rff 2.5] [--area A] [--t-end T]
                                              [--dts 0.5,0.25,0.125]

Each Δt is one `pfemkit run examples/case2.toml --set time.dt=..` (remeshing every step, so the
remeshing frequency changes with Δt too). Errors are differences to the smallest Δt; the observed
order from three Δt halving each time is p = log2(|q(Δt1) - q(Δt2)| / |q(Δt2) - q(Δt3)|) (no
reference needed), given only when the three values are monotone. The time to stop is quantized by Δt (the velocity test is made after each step).
Writes OUT/timestep_convergence.csv and OUT/timestep_convergence.png (error against wall time).
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from case2_sensitivity import RF_CRIT, copy_figures, run_point  # noqa: E402

QUANTITIES = (("mean_displacement", "D (m)"), ("max_displacement", "max displacement (m)"), ("t", "time to stop (s)"))


def observed_order(q: list[float]) -> float | None:
    """p from three values at Δt, Δt/2, Δt/4."""
    if len(q) < 3:
        return None
    d1, d2 = q[-3] - q[-2], q[-2] - q[-1]
    if d1 * d2 <= 0:  # not monotone (or exactly converged): no asymptotic order to read off
        return None
    return math.log2(abs(d1) / abs(d2))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench-timestep")
    ap.add_argument("--rfc", type=float, default=RF_CRIT)
    ap.add_argument("--rff", type=float, default=2.5)
    ap.add_argument("--area", type=float, default=0.16, help="mesh.max_area (m²)")
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--dts", default="0.5,0.25,0.125")
    ap.add_argument("--figures", default=None, help="also copy the PNG here")
    a = ap.parse_args()
    out = Path(a.out)
    dts = sorted((float(v) for v in a.dts.split(",")), reverse=True)
    runs = [
        run_point(
            out, a.rfc, a.rff, a.area, dt=dt, t_end=a.t_end, tag=f"dt{dt:g}_rfc{a.rfc:g}_rff{a.rff:g}_a{a.area:g}"
        )
        for dt in dts
    ]
    ref = runs[-1]
    rows = []
    for r in runs:
        row = {
            "dt": r["dt"],
            "steps": r["steps"],
            "stop_reason": r["stop_reason"],
            "wall_s": r["wall_s"],
            "n_triangles": r["n_triangles"],
            "worst_area_change": r["worst_area_change"],
            "load": r["load"],
            "peak_mean_velocity": r["peak_mean_velocity"],
            "t_peak": r["t_peak"],
            "unconverged_steps": r["unconverged_steps"],
        }
        for q, _ in QUANTITIES:
            row[q] = r[q]
            row[f"err_{q}"] = abs(r[q] - ref[q])
        rows.append(row)
    orders = {q: observed_order([r[q] for r in runs]) for q, _ in QUANTITIES}
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "timestep_convergence.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for row in rows:
            w.writerow({k: f"{v:.6g}" if isinstance(v, float) else v for k, v in row.items()})
    for row in rows:
        print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()))
    print("observed order:", {q: (round(p, 2) if p is not None else None) for q, p in orders.items()})
    print("command of the finest run:", ref["command"])

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for q, label in QUANTITIES:
        pts = [(r, r["wall_s"], abs(r[q] - ref[q]) / max(abs(ref[q]), 1e-12)) for r in runs[:-1]]
        pts = [p for p in pts if p[2] > 0]  # an exact match has no place on a log axis
        if not pts:
            continue
        ax1.semilogy(
            [p[1] for p in pts],
            [p[2] for p in pts],
            "o-",
            label=f"{label}" + (f", p = {orders[q]:.2f}" if orders[q] else ", not monotone"),
        )
        for r, x, y in pts:
            ax1.annotate(f"Δt {r['dt']:g}", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax1.set_xlabel("wall time of the run (s)")
    ax1.set_ylabel(f"relative difference to Δt = {ref['dt']:g} s")
    ax1.grid(alpha=0.3, which="both")
    ax1.legend(fontsize=7)
    ax1.set_title(f"Case 2, RFC {a.rfc:g}, RFF {a.rff:g}, max_area {a.area:g} m²", fontsize=9)
    for r in runs:
        h = r["history"]
        ax2.plot(h["t"], h["D"], ".-", ms=3, label=f"Δt = {r['dt']:g} s ({r['stop_reason']})")
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("D (m)")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=7)
    fig.tight_layout()
    png = out / "timestep_convergence.png"
    fig.savefig(png, dpi=100)
    plt.close(fig)
    copy_figures([png], a.figures)


if __name__ == "__main__":
    main()
