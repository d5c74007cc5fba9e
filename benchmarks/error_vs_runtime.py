"""Work–precision of the solver backends: error against a reference versus wall time.

    python benchmarks/error_vs_runtime.py [--quick] [--out DIR] [--backends a,b]

Cases (rows of `DIR/error_vs_runtime.csv`, plot `DIR/error_vs_runtime.png`):

- `column`: the elastic gravity column (4 m × 10 m, rollers on the sides, fixed base) over
  a ladder of mesh sizes, and at one mesh over a ladder of solver tolerances. Reference:
  the closed form σy = −ρg(h − y), σx = ν/(1−ν) σy; error = max |σ − σ_exact| / (ρgh).
  σ is linear, so the T6/3 element holds it exactly: the error is the solver's alone, and
  the ladder shows how each backend's accuracy and cost move with size and tolerance.
- `case2_static`: the plastic gravity balance of Case 2 (associated, RF 1.5: a large plastic
  zone) at one mesh (max_area 0.16, the seed's), over each backend's tolerance ladder (and
  n_sides for osqp). Reference: Newton at residual 1e-12 on the same mesh (it converges
  quadratically; Clarabel stops "AlmostSolved" below a gap of about 1e-9 here, and the two
  agree to 4e-6), clarabel at 1e-10 if newton is not installed; error =
  max |σ − σ_ref| / stress scale. Here the tolerance matters (the elastic column is solved
  to round-off at any tolerance: no cone is near active).
- `case1_fos`: the Case 1 FOS (Griffiths & Lane slope, associated flow ψ = φ = 20° to keep
  one limit analysis per trial) over a ladder of mesh sizes, and for osqp over n_sides.
  Reference: a Richardson estimate from the three finest meshes of the reference backend
  (clarabel), FOS(h) = FOS* + C h^p with h = √max_area (ratio r = √2 between rungs):
  p = ln((F1 − F2)/(F2 − F3)) / ln r, FOS* = F3 + (F3 − F2)/(r^p − 1). If p is not
  plausible (outside 0.5–4: Triangle's meshes are not nested, so FOS(h) scatters) a
  first-order least-squares fit FOS* + C h over all rungs is the reference; the CSV's
  `reference` column and the printed summary say which. The error then mixes
  discretisation (mesh), bisection (tolerance 0.005 unless --fos-tol) and, for osqp, the
  n-gon bound. Each row's wall time is the whole strength-reduction search.

A backend whose import fails, or that raises NumericalFailure at a point, gets a row with
`status` saying so. A backend stops climbing a ladder once one point exceeded `--budget`
seconds (the machine is shared; the next rung costs several times more).
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from pathlib import Path

import numpy as np

from pfemkit.app.build import build_model
from pfemkit.app.scene import loaded_for_backend
from pfemkit.engine.strength_reduction import factor_of_safety
from pfemkit.errors import NumericalFailure, SceneError

REPO = Path(__file__).resolve().parents[1]
BACKENDS = ["clarabel", "cvxpy", "newton", "osqp"]
RHO, G, H, NU = 2000.0, 9.81, 10.0, 0.3
COLUMN = {
    "name": "column",
    "geometry": {"polygon": [[0, 0], [4, 0], [4, H], [0, H]]},
    "mesh": {"max_area": 0.5},
    "material": {"law": "mohr-coulomb", "E": 1.0e7, "nu": NU, "rho": RHO, "c": 1.0e9, "phi": 0.0},
    "gravity": {"g": G},
}
# the tolerance keys each backend exposes, and the ladder of values
TOLERANCES = {
    "clarabel": (["tol_gap_abs", "tol_gap_rel", "tol_feas"], [1e-4, 1e-6, 1e-8, 1e-10]),
    "cvxpy": (["solver_options"], [1e-4, 1e-6, 1e-8, 1e-10]),
    "newton": (["tol"], [1e-4, 1e-6, 1e-8, 1e-10]),
    "osqp": (["eps_abs", "eps_rel"], [1e-2, 1e-3, 1e-4, 1e-5]),
}
FIELDS = [
    "backend",
    "case",
    "n_triangles",
    "max_area",
    "n_sides",
    "tol",
    "error",
    "wall_s",
    "iterations",
    "status",
    "value",
    "reference",
]


def tol_overrides(backend: str, tol: float | None) -> list[str]:
    if tol is None:
        return []
    keys, _ = TOLERANCES[backend]
    if backend == "cvxpy":
        return [f"solver.solver_options={{tol_gap_abs = {tol:g}, tol_gap_rel = {tol:g}, tol_feas = {tol:g}}}"]
    return [f"solver.{k}={tol:g}" for k in keys]


def case1_data() -> dict:
    import tomllib

    data = tomllib.loads((REPO / "examples" / "case1.toml").read_text())
    data["material"]["psi"] = data["material"]["phi"]  # associated: one limit analysis per trial
    return data


def available(backend: str) -> str | None:
    """None if the backend loads, else why not."""
    try:
        loaded_for_backend(COLUMN, "<column>", backend)
    except SceneError as exc:
        return str(exc)
    return None


# --------------------------------------------------------------------------- one point each


def column_point(backend: str, max_area: float, tol: float | None) -> dict:
    data = dict(COLUMN, mesh={"max_area": max_area})
    m = build_model(loaded_for_backend(data, "<column>", backend, tol_overrides(backend, tol)))
    t0 = time.perf_counter()
    res = m.backend.solve(m.increment(1.0, 1.0))
    wall = time.perf_counter() - t0
    row = {"n_triangles": m.mesh.n_triangles, "wall_s": wall, "iterations": res.iterations, "status": res.status}
    if res.status == "solved":
        y = m.mesh.stress_node_coordinates()[:, 1]
        sy = -RHO * G * (H - y)
        err = max(
            np.max(np.abs(res.sigma[:, 1] - sy)),
            np.max(np.abs(res.sigma[:, 0] - NU / (1 - NU) * sy)),
            np.max(np.abs(res.sigma[:, 2])),
        )
        row["error"] = float(err / (RHO * G * H))
        if not np.isfinite(row["error"]):
            row["status"] = "non-finite"
    return row


def case2_model(backend: str, over: list[str]):
    import tomllib

    from pfemkit.app.scene import apply_overrides

    data = tomllib.loads((REPO / "examples" / "case2.toml").read_text())
    data = apply_overrides(data, ["material.psi=30.0", f"mesh.max_area={CASE2_AREA:g}"])
    return build_model(loaded_for_backend(data, "case2", backend, over))


CASE2_AREA, CASE2_RF = 0.16, 1.5


def case2_reference() -> tuple[np.ndarray, str]:
    if available("newton") is None:
        m, how = case2_model("newton", ["solver.tol=1e-12"]), "newton at residual 1e-12"
    else:
        m, how = case2_model("clarabel", tol_overrides("clarabel", 1e-10)), "clarabel at tolerance 1e-10"
    return m.backend.solve(m.increment(CASE2_RF, CASE2_RF)).sigma, how


def static_point(backend: str, tol: float | None, n_sides: int | None, ref: np.ndarray) -> dict:
    over = tol_overrides(backend, tol) + ([f"solver.n_sides={n_sides}"] if n_sides else [])
    m = case2_model(backend, over)
    t0 = time.perf_counter()
    res = m.backend.solve(m.increment(CASE2_RF, CASE2_RF))
    row = {
        "n_triangles": m.mesh.n_triangles,
        "wall_s": time.perf_counter() - t0,
        "iterations": res.iterations,
        "status": res.status,
    }
    if res.status == "solved":
        row["error"] = float(np.max(np.abs(res.sigma - ref)) / m.stress_scale)
    return row


def fos_point(backend: str, max_area: float, n_sides: int | None, fos_tol: float) -> dict:
    data = case1_data()
    over = [f"mesh.max_area={max_area:g}", f"strength_reduction.tolerance={fos_tol:g}"]
    if n_sides is not None:
        over.append(f"solver.n_sides={n_sides}")
    from pfemkit.app.scene import apply_overrides

    m = build_model(loaded_for_backend(apply_overrides(data, over[:2]), "case1", backend, over[2:]))
    r = factor_of_safety(m)
    return {
        "n_triangles": m.mesh.n_triangles,
        "wall_s": r.wall_s,
        "iterations": r.solves,
        "status": "solved" if r.found else "not found",
        "value": r.fos if r.found else None,
    }


def guarded(fn, *a) -> dict:
    t0 = time.perf_counter()
    try:
        return fn(*a)
    except NumericalFailure as exc:
        return {"status": f"NumericalFailure: {exc}"[:300], "wall_s": time.perf_counter() - t0}


# --------------------------------------------------------------------------- reference


def richardson(areas: list[float], values: list[float]) -> tuple[float, str]:
    """FOS* from the finest meshes (h = √area); text saying how.

    The observed order p = ln(d1/d2)/ln r of the three finest is used when it is plausible
    (0.5 ≤ p ≤ 4). Otherwise the meshes are not in the asymptotic range, or (Triangle's
    meshes at different max_area are not nested) the values scatter by more than they
    converge: then FOS = FOS* + C h (first order) is fitted by least squares to all rungs."""
    pts = sorted(zip(areas, values), reverse=True)
    (a1, f1), (a2, f2), (a3, f3) = pts[-3:]
    r = math.sqrt(a1 / a2)
    d1, d2 = f1 - f2, f2 - f3
    p = math.log(d1 / d2) / math.log(r) if d1 * d2 > 0 else float("nan")
    head = f"max_area {a1:g}, {a2:g}, {a3:g}: FOS {f1:.4f}, {f2:.4f}, {f3:.4f}"
    if 0.5 <= p <= 4:
        return f3 + (f3 - f2) / (r**p - 1), f"Richardson from {head}, observed order p = {p:.2f}"
    h = np.sqrt([a for a, _ in pts])
    slope, est = np.polyfit(h, [f for _, f in pts], 1)
    return float(est), (
        f"{head} give order {p:.2f} (not plausible): FOS* + C·h fitted to all {len(pts)} rungs "
        f"(max_area {', '.join(f'{a:g}' for a, _ in pts)}), C = {slope:.4f}"
    )


def score(rows: list[dict], backends: list[str]) -> None:
    """Errors of the FOS rows against the Richardson estimate of the first backend with 3 mesh rows."""
    ref_rows = [
        r for r in rows if r["case"] == "case1_fos" and r.get("ladder") == "mesh" and r.get("value") not in (None, "")
    ]
    ref_backend = next((b for b in backends if len([r for r in ref_rows if r["backend"] == b]) >= 3), None)
    if not ref_backend:
        return
    pts = [(float(r["max_area"]), float(r["value"])) for r in ref_rows if r["backend"] == ref_backend]
    fos_star, how = richardson(*zip(*pts))
    how = f"{ref_backend}: {how}; FOS* = {fos_star:.4f}"
    for r in rows:
        if r["case"] == "case1_fos" and r.get("value") not in (None, ""):
            r["error"] = abs(float(r["value"]) - fos_star)
            r["reference"] = how
    print(f"case1_fos reference: {how}", flush=True)


def write(rows: list[dict], out: Path) -> None:
    with open(out / "error_vs_runtime.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS + ["ladder"], extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in FIELDS + ["ladder"]})
    plot(rows, out / "error_vs_runtime.png")
    print(f"wrote {out / 'error_vs_runtime.csv'} and {out / 'error_vs_runtime.png'}", flush=True)


# --------------------------------------------------------------------------- driver


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = sorted({r["case"] for r in rows})
    fig, axes = plt.subplots(1, len(cases), figsize=(6 * len(cases), 4.6), squeeze=False)
    markers = dict(zip(BACKENDS, "osD^v<>"))
    for ax, case in zip(axes[0], cases):
        for be in BACKENDS:
            for ladder, ls in (("mesh", "-"), ("tol", ":"), ("n_sides", "--")):
                pts = [
                    (r["wall_s"], r["error"])
                    for r in rows
                    if r["case"] == case
                    and r["backend"] == be
                    and r.get("ladder") == ladder
                    and r.get("error") not in (None, "")
                    and r["error"] > 0
                ]
                if pts:
                    x, y = zip(*sorted(pts))
                    ax.loglog(x, y, ls, marker=markers.get(be, "o"), label=f"{be} ({ladder})")
        ax.set_xlabel("wall time (s)")
        ax.set_ylabel({"column": "max|σ−σ_exact|/ρgh", "case2_static": "max|σ−σ_ref|/S"}.get(case, "|FOS − FOS*|"))
        ax.set_title(case)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small ladders (about 2 minutes)")
    ap.add_argument("--out", default="benchmarks/out", help="output folder")
    ap.add_argument("--backends", default=",".join(BACKENDS))
    ap.add_argument("--budget", type=float, default=None, help="stop a ladder after a point slower than this (s)")
    ap.add_argument("--fos-tol", type=float, default=0.005, help="strength_reduction.tolerance")
    ap.add_argument("--column-areas", help="override the column's max_area ladder (comma-separated, m²)")
    ap.add_argument("--fos-areas", help="override the Case 1 max_area ladder (comma-separated, m²)")
    ap.add_argument(
        "--rescore",
        metavar="CSV",
        help="recompute the FOS reference and errors of an earlier CSV and redraw the plot (no solves)",
    )
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.rescore:
        rows = list(csv.DictReader(open(args.rescore)))
        for r in rows:
            for k in ("error", "wall_s"):
                r[k] = float(r[k]) if r.get(k) not in (None, "") else None
        score(rows, args.backends.split(","))
        write(rows, out)
        return 0
    if args.quick:
        col_areas, col_tol_area, fos_areas, sides, sides_area = [1.0, 0.25, 0.0625], 0.25, [4.0, 2.0, 1.0], [8, 48], 4.0
        budget = args.budget or 10.0
        tol_ladder = slice(1, 3)
    else:
        col_areas, col_tol_area = [1.0, 0.25, 0.0625, 0.015625, 0.00390625], 0.0625
        fos_areas, sides, sides_area = [2.0, 1.0, 0.5, 0.25], [8, 24, 96], 2.0
        budget = args.budget or 100.0
        tol_ladder = slice(0, 4)
    if args.column_areas:
        col_areas = [float(x) for x in args.column_areas.split(",")]
    if args.fos_areas:
        fos_areas = [float(x) for x in args.fos_areas.split(",")]
    backends = [b for b in args.backends.split(",") if b]
    rows: list[dict] = []
    ref2, ref2_how = case2_reference()

    def add(be, case, ladder, extra, res):
        row = {"backend": be, "case": case, "ladder": ladder, **extra, **res}
        rows.append(row)
        print(
            f"{be:9s} {case:10s} {ladder:8s} "
            + " ".join(
                f"{k}={row.get(k)}"
                for k in (
                    "n_triangles",
                    "max_area",
                    "n_sides",
                    "tol",
                    "error",
                    "value",
                    "wall_s",
                    "iterations",
                    "status",
                )
            ),
            flush=True,
        )
        return row

    for be in backends:
        why = available(be)
        if why:
            add(be, "column", "mesh", {}, {"status": f"unavailable: {why}"})
            continue
        for a in col_areas:  # mesh ladder at the default tolerance
            r = add(be, "column", "mesh", {"max_area": a}, guarded(column_point, be, a, None))
            if r["wall_s"] > budget:
                break
        for tol in TOLERANCES[be][1][tol_ladder]:
            add(
                be,
                "column",
                "tol",
                {"max_area": col_tol_area, "tol": tol},
                guarded(column_point, be, col_tol_area, tol),
            )
        for tol in TOLERANCES[be][1][tol_ladder]:
            add(
                be,
                "case2_static",
                "tol",
                {"max_area": CASE2_AREA, "tol": tol},
                guarded(static_point, be, tol, None, ref2),
            )
        if be == "osqp":
            for n in sides:
                add(
                    be,
                    "case2_static",
                    "n_sides",
                    {"max_area": CASE2_AREA, "n_sides": n},
                    guarded(static_point, be, None, n, ref2),
                )
        for a in fos_areas:
            r = add(be, "case1_fos", "mesh", {"max_area": a}, guarded(fos_point, be, a, None, args.fos_tol))
            if r["wall_s"] > budget:
                break
        if be == "osqp":
            for n in sides:
                add(
                    be,
                    "case1_fos",
                    "n_sides",
                    {"max_area": sides_area, "n_sides": n},
                    guarded(fos_point, be, sides_area, n, args.fos_tol),
                )

    score(rows, backends)
    for r in rows:
        if r["case"] == "column":
            r["reference"] = "closed form"
        if r["case"] == "case2_static":
            r["reference"] = ref2_how
    write(rows, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
