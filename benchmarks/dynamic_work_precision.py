"""Error against wall time per dynamic step, for each backend, on the increments of one Case 2 run.

    python benchmarks/dynamic_work_precision.py [--quick] [--out DIR] [--area 0.16] [--psi 0]

Every backend must solve the *same* sequence of problems, or trajectories part and errors
compound: the increments (mesh, σ₀, v₀, factors, Δt) of a default clarabel run of
examples/case2.toml at RF 1.953 are captured (the run's backend is wrapped), and every
dynamic step is then solved again by each backend at each setting of a ladder:

- clarabel, cvxpy (CLARABEL underneath): the non-associated iteration tolerance
  `nonassociated_tol` (ψ < φ; default 2e-3), or the interior-point gap (ψ = φ; default 1e-8);
- newton: the residual and correction tolerances (`tol`, `du_tol`; default 1e-8, 1e-6).

Reference per step: Newton at tol 1e-10 / du_tol 1e-9; it is checked against clarabel at
nonassociated_tol 1e-6 (or gap 1e-10), and the difference is printed (about 5e-6 of max|Δu|,
docs/benchmarks.md).
Error of a step: max|Δu − Δu_ref| / u and max|σ − σ_ref| / S, u the largest |Δu_ref| of all
the steps (as in tests/unit/test_backend_agreement.py: a step near rest has a tiny Δu, and the conic
backends' Δu, the equilibrium multipliers, an absolute error floor) and S the stress scale.
Per setting: mean wall per step and the largest error over the steps. "At equal error" is read
off the ladders: for an error level e, each backend's wall per step interpolated (log-log)
between its two settings around e (`time_at_error`).

Writes DIR/dynamic_work_precision.csv (one row per backend, setting and step; columns
backend, setting, step, n_triangles, error_u, error_sigma, wall_s, iterations, status),
DIR/dynamic_work_precision_summary.csv and DIR/dynamic_work_precision.png. `--quick`: a coarse
mesh (max_area 0.64), 4 steps, short ladders (about a minute).
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


class Recorder:
    """A backend wrapper that keeps every increment the run asks it to solve."""

    def __init__(self, backend):
        self._backend = backend
        self.increments = []

    def __getattr__(self, name):
        return getattr(self._backend, name)

    def solve(self, problem):
        self.increments.append(problem)
        return self._backend.solve(problem)


def record(area: float, psi: float, t_end: float):
    from pfemkit.app.build import build_loop
    from pfemkit.app.scene import load_scene
    from pfemkit.engine import dynamics

    overrides = [f"mesh.max_area={area:g}", f"material.psi={psi:g}", f"time.t_end={t_end:g}"]
    loop = build_loop(load_scene(str(REPO / "examples" / "case2.toml"), overrides))
    rec = Recorder(loop.model.backend)
    loop.model.backend = rec
    state, _ = dynamics.gravity_balance(loop)
    for state, _ in dynamics.run(loop, state):  # noqa: B007, B020 - runs to the end; the first state seeds it
        pass
    return [p for p in rec.increments if p.dt is not None], loop.model.law.associated


def backend(name: str, **settings):
    from pfemkit.plugin.registry import load

    cls = load("solver", name)
    return cls(cls.Settings(**settings))


def ladders(associated: bool, quick: bool) -> dict:
    if associated:
        gaps = [1e-4, 1e-6, 1e-8] if quick else [1e-4, 1e-5, 1e-6, 1e-7, 1e-8]
        conic = [(f"gap {g:g}", {"tol_gap_abs": g, "tol_gap_rel": g, "tol_feas": g}) for g in gaps]
        cvx = [(f"gap {g:g}", {"solver_options": {"tol_gap_abs": g, "tol_gap_rel": g, "tol_feas": g}}) for g in gaps]
    else:
        tols = [2e-3, 2e-5] if quick else [2e-3, 2e-4, 2e-5, 2e-6]
        conic = [(f"na_tol {t:g}", {"nonassociated_tol": t, "nonassociated_max_iter": 200}) for t in tols]
        cvx = conic
    newton_pairs = [(1e-3, 1e-2), (1e-8, 1e-6)] if quick else [(1e-3, 1e-2), (1e-4, 1e-3), (1e-6, 1e-4), (1e-8, 1e-6)]
    newton = [(f"tol {t:g}/{d:g}", {"tol": t, "du_tol": d}) for t, d in newton_pairs]
    return {"clarabel": conic, "cvxpy": cvx, "newton": newton}


def solve_all(b, increments):
    from pfemkit.errors import NumericalFailure

    out = []
    for p in increments:
        t0 = time.perf_counter()
        try:
            r = b.solve(p)
            out.append((r, time.perf_counter() - t0, r.status))
        except NumericalFailure as exc:
            out.append((None, time.perf_counter() - t0, f"failed: {str(exc)[:80]}"))
    return out


def errors(r, ref, problem, u_scale):
    if r is None or r.du is None:
        return np.nan, np.nan
    eu = float(np.max(np.abs(r.du - ref.du)) / u_scale)
    es = float(np.max(np.abs(r.sigma - ref.sigma)) / problem.stress_scale)
    return eu, es


def time_at_error(points: list[tuple[float, float]], e: float) -> float:
    """Wall per step of a backend at error e, from its ladder [(error, wall)]: log-log interpolation
    between the two settings around e; the cheapest setting if even the loosest is below e; NaN if
    no setting reaches e."""
    pts = sorted((err, wall) for err, wall in points if np.isfinite(err) and err > 0)
    if not pts or e < pts[0][0]:
        return np.nan
    ok = [wall for err, wall in pts if err <= e]
    if e >= pts[-1][0]:
        return min(ok)
    for (e0, w0), (e1, w1) in zip(pts, pts[1:]):
        if e0 <= e <= e1:
            f = (np.log(e) - np.log(e0)) / (np.log(e1) - np.log(e0))
            return min(float(np.exp(np.log(w0) + f * (np.log(w1) - np.log(w0)))), min(ok))
    return min(ok)


def equal_error_table(summary: list[dict], levels) -> list[dict]:
    """For each error level: each backend's wall per step there (`time_at_error`)."""
    rows = []
    for e in levels:
        row = {"error_level": e}
        for name in ("clarabel", "cvxpy", "newton"):
            pts = [(s["error_u"], s["wall_per_step_s"]) for s in summary if s["backend"] == name and s["failed"] == 0]
            row[name] = time_at_error(pts, e)
        rows.append(row)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench-dynamic-wp")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--area", type=float, default=None, help="mesh.max_area (default 0.16; 0.64 with --quick)")
    ap.add_argument("--psi", type=float, default=0.0, help="dilation angle, degrees (30: associated)")
    ap.add_argument("--t-end", type=float, default=None, help="time.t_end of the recorded run (s)")
    ap.add_argument("--backends", default="clarabel,cvxpy,newton")
    ap.add_argument("--table", action="store_true", help="only print the equal-error table of DIR's summary CSV")
    a = ap.parse_args()
    if a.table:
        with open(Path(a.out) / "dynamic_work_precision_summary.csv") as fh:
            rows = [
                {k: (float(v) if k not in ("backend", "setting") else v) for k, v in r.items()}
                for r in csv.DictReader(fh)
            ]
        print_table(rows)
        return
    area = a.area or (0.64 if a.quick else 0.16)
    t_end = a.t_end or (2.0 if a.quick else 60.0)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    increments, associated = record(area, a.psi, t_end)
    print(
        f"recorded {len(increments)} dynamic steps at max_area {area:g} (psi {a.psi:g}) in "
        f"{time.perf_counter() - t0:.1f} s; load average {load:.2f}",
        flush=True,
    )

    refs = solve_all(backend("newton", tol=1e-10, du_tol=1e-9), increments)
    if any(r is None or r.status != "solved" for r, _, _ in refs):
        sys.exit("the Newton reference did not converge on every step")
    check_settings = (
        {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
        if associated
        else {"nonassociated_tol": 1e-6, "nonassociated_max_iter": 200}
    )
    check = solve_all(backend("clarabel", **check_settings), increments)
    u_scale = max(float(np.max(np.abs(ref.du))) for ref, _, _ in refs)
    gap = max(errors(r, ref, p, u_scale)[0] for (r, _, _), (ref, _, _), p in zip(check, refs, increments))
    print(
        f"reference: Newton at 1e-10; clarabel at {list(check_settings.values())[0]:g} differs by "
        f"{gap:.2e} of max|du| (largest over the steps)",
        flush=True,
    )

    rows, summary = [], []
    chosen = set(a.backends.split(","))
    for name, ladder in ladders(associated, a.quick).items():
        if name not in chosen:
            continue
        for label, settings in ladder:
            res = solve_all(backend(name, **settings), increments)
            eu_all, es_all, walls, failed = [], [], [], 0
            for k, ((r, wall, status), (ref, _, _), p) in enumerate(zip(res, refs, increments)):
                eu, es = errors(r, ref, p, u_scale)
                failed += r is None
                eu_all.append(eu)
                es_all.append(es)
                walls.append(wall)
                rows.append(
                    {
                        "backend": name,
                        "setting": label,
                        "step": k + 1,
                        "n_triangles": p.ops.areas.size,
                        "error_u": eu,
                        "error_sigma": es,
                        "wall_s": round(wall, 4),
                        "iterations": r.iterations if r is not None else "",
                        "status": status,
                    }
                )
            s = {
                "backend": name,
                "setting": label,
                "steps": len(res),
                "failed": failed,
                "wall_per_step_s": float(np.mean(walls)),
                "error_u": float(np.nanmax(eu_all)),
                "error_sigma": float(np.nanmax(es_all)),
            }
            summary.append(s)
            print(
                f"{name:9s} {label:22s} {s['wall_per_step_s']:7.3f} s/step  error du {s['error_u']:.2e}  "
                f"sigma {s['error_sigma']:.2e}  failed {failed}",
                flush=True,
            )

    with open(out / "dynamic_work_precision.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    with open(out / "dynamic_work_precision_summary.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(summary[0]))
        w.writeheader()
        w.writerows(summary)
    print_table(summary)
    plot(summary, out / "dynamic_work_precision.png", area, a.psi, increments[0].ops.areas.size)
    print(f"\nwrote {out}/dynamic_work_precision.csv, _summary.csv, .png; {time.perf_counter() - t0:.0f} s in all")


def print_table(summary, levels=(1e-2, 3e-3, 1e-3, 1e-4, 1e-5)) -> None:
    print("\ntime per step at equal error (log-log interpolation along each ladder; max|du| error = level):")
    print(
        f"{'level':>8s} {'clarabel':>9s} {'cvxpy':>9s} {'newton':>9s} {'newton/clarabel':>16s} {'cvxpy/clarabel':>15s}"
    )
    for row in equal_error_table(summary, levels):
        c, v, n = row["clarabel"], row["cvxpy"], row["newton"]
        print(f"{row['error_level']:8.0e} {c:9.3f} {v:9.3f} {n:9.3f} {n / c:16.2f} {v / c:15.2f}")


def plot(summary, path, area, psi, n_tri):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.2))
    for name, marker in (("clarabel", "o"), ("cvxpy", "s"), ("newton", "^")):
        pts = [s for s in summary if s["backend"] == name and s["failed"] == 0]
        if pts:
            ax.loglog(
                [s["wall_per_step_s"] for s in pts], [max(s["error_u"], 1e-12) for s in pts], marker + "-", label=name
            )
            for s in pts:
                ax.annotate(s["setting"], (s["wall_per_step_s"], max(s["error_u"], 1e-12)), fontsize=6)
    ax.set_xlabel("wall time per dynamic step (s)")
    ax.set_ylabel("max |Δu − Δu_ref| / max_steps |Δu_ref|")
    ax.set_title(f"Case 2 dynamic steps, ψ = {psi:g}°, {n_tri} triangles (max_area {area:g})", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=130)


if __name__ == "__main__":
    main()
