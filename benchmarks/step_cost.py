"""Wall time per dynamic step against the number of triangles, split into assembly / solve / remesh / map.

    python benchmarks/step_cost.py [--out DIR] [--areas 0.32,0.16,0.08] [--t-end 1.5] [--no-full]

Case 2 at the critical RF = 1.953, Δt = 0.5 s, a few steps (`time.t_end`), three variants:
  iterated   the default non-associated Mohr-Coulomb (ψ = 0): passes of the frozen-stress cone
             until converged (solver.dynamic_passes = 0);
  one-pass   `--set solver.dynamic_passes=1` (σ̃ = σ₀, one solve per step);
  associated `--set material.psi=30` (ψ = φ: one conic solve per step).
Per-step figures are means over the history rows after the gravity balance (row 0); the load
average (/proc/loadavg) before each run is recorded with it, as the machine is shared. Unless
`--no-full`, the one-pass and associated variants are also run to rest at max_area 0.16 to
compare their D with the iterated run (`--reference DIR`: a finished iterated run to reuse, e.g.
the critical run of case2_sensitivity.py). Writes OUT/step_cost.csv, OUT/step_cost_full.csv and
OUT/step_cost.png.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from case2_sensitivity import FULL_AREA, RF_CRIT, copy_figures, run_point  # noqa: E402

VARIANTS = {"iterated": (), "one-pass": ("solver.dynamic_passes=1",), "associated": ("material.psi=30",)}
PARTS = ("assembly_s", "solve_s", "remesh_s", "map_s")


def per_step(r: dict) -> dict:
    h = r["history"]
    rows = slice(1, None)
    out = {k: statistics.fmean(h[k][rows]) for k in ("wall_s", *PARTS, "solver_iterations", "nonassociated_iterations")}
    out["gravity_s"] = h["wall_s"][0]
    out["n_triangles_0"] = int(h["n_triangles"][0])
    out["steps_measured"] = len(h["t"]) - 1
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench-step-cost")
    ap.add_argument("--areas", default="0.32,0.16,0.08")
    ap.add_argument("--t-end", type=float, default=1.5, help="time.t_end of the cost runs (s): t_end/0.5 steps")
    ap.add_argument("--full-t-end", type=float, default=25.0)
    ap.add_argument("--no-full", action="store_true")
    ap.add_argument("--reference", default=None, help="finished iterated run at max_area 0.16 to compare D with")
    ap.add_argument("--figures", default=None)
    a = ap.parse_args()
    out = Path(a.out)
    areas = [float(v) for v in a.areas.split(",")]
    rows = []
    for area in areas:
        for name, extra in VARIANTS.items():
            r = run_point(out, RF_CRIT, RF_CRIT, area, t_end=a.t_end, extra=extra, tag=f"cost_{name}_a{area:g}")
            p = per_step(r)
            rows.append({"variant": name, "max_area": area, **p, "load": r["load"]})
            print(
                " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in rows[-1].items()),
                flush=True,
            )
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "step_cost.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for row in rows:
            w.writerow({k: f"{v:.6g}" if isinstance(v, float) else v for k, v in row.items()})

    full = []
    if not a.no_full:
        ref_dir = Path(a.reference) if a.reference else None
        for name, extra in VARIANTS.items():
            if name == "iterated" and ref_dir and (ref_dir / "run.json").is_file():
                s = json.loads((ref_dir / "run.json").read_text())
                s["dir"] = str(ref_dir)
            else:
                s = run_point(out, RF_CRIT, RF_CRIT, FULL_AREA, t_end=a.full_t_end, extra=extra, tag=f"full_{name}")
            full.append(
                {
                    "variant": name,
                    **{
                        k: s[k]
                        for k in (
                            "steps",
                            "t",
                            "stop_reason",
                            "mean_displacement",
                            "max_displacement",
                            "peak_mean_velocity",
                            "t_peak",
                            "wall_s",
                            "unconverged_steps",
                        )
                    },
                    "dir": s["dir"],
                }
            )
            print(full[-1], flush=True)
        with open(out / "step_cost_full.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(full[0]))
            w.writeheader()
            w.writerows(full)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for name, m in zip(VARIANTS, ("o-", "s--", "^:")):
        sel = [r for r in rows if r["variant"] == name]
        ax1.loglog([r["n_triangles_0"] for r in sel], [r["wall_s"] for r in sel], m, label=f"{name}: wall per step")
    sel = [r for r in rows if r["variant"] == "iterated"]
    n = [r["n_triangles_0"] for r in sel]
    for part, m in zip(PARTS, ("x-", "o-", "+-", "d-")):
        ax2.loglog(n, [max(r[part], 1e-5) for r in sel], m, label=part[:-2])
    for ax, title in ((ax1, "wall time per step by variant"), (ax2, "iterated variant, split")):
        ax.set_xlabel("triangles")
        ax.set_ylabel("s per step")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
        ax.set_title(f"Case 2, RF {RF_CRIT}, Δt 0.5 s: {title}", fontsize=9)
    fig.tight_layout()
    png = out / "step_cost.png"
    fig.savefig(png, dpi=100)
    plt.close(fig)
    copy_figures([png], a.figures)


if __name__ == "__main__":
    main()
