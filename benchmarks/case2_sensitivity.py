"""Case 2 past failure (seed §3.2, Figs. 4-6): D/D_c against RFC and RFF, mean velocity, deepest slip.

    python benchmarks/case2_sensitivity.py [--quick] [--out DIR] [--sens-area A] [--t-end T]

Every point is `pfemkit.run("examples/case2.toml", overrides, out=DIR)` in this process (what
`pfemkit run examples/case2.toml --set ... --out DIR` does) at Δt = 0.5 s with its own reduction
factors (`reduction.rfc`, `reduction.rff`) and `time.t_end` as a bound (a run that reaches it did
not stop on the velocity criterion: the table says so). A point whose folder already holds
`run.json` is not run again, so an interrupted benchmark continues where it stopped.

- Fig. 4: D/D_c with RFF held at 1.953 (RFC varied) and RFC held at 1.953 (RFF varied). D_c is D of
  the critical run RFC = RFF = 1.953 *on the same mesh* (the sensitivity points may use the coarser
  `--sens-area`; the critical run is also done at max_area 0.16).
- Fig. 5: mean velocity against time of the critical run and of the post-failure runs.
- Fig. 6: final profiles of RFC = 8 and RFF = 3 at max_area 0.16, coloured by displacement, with
  the slip depth: the largest depth, below the initial ground surface, of the initial positions of
  the particles that moved more than 0.1 m (and of those with PEEQ above 10 % of its peak).
- Area: the worst |area(t) - area(0)| / area(0) over all steps of all runs (issue target 2 %).

Writes OUT/case2_sensitivity.csv, OUT/summary.json and the PNGs into OUT (and `--figures DIR`).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

import pfemkit
from pfemkit.app.history import read as read_history
from pfemkit.engine import checkpoint
from pfemkit.fem.fields import nodal_average

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "examples" / "case2.toml"
RF_CRIT = 1.953
FULL_AREA = 0.16  # the seed's element size for Case 2


def progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def load_average() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def run_point(
    out: Path,
    rfc: float,
    rff: float,
    area: float = FULL_AREA,
    dt: float = 0.5,
    t_end: float = 25.0,
    extra: tuple[str, ...] = (),
    tag: str = "",
) -> dict:
    """`pfemkit.run` of Case 2 at (rfc, rff) into its own folder; reuses a finished one."""
    target = out / f"rfc{rfc:g}_rff{rff:g}_a{area:g}" if not tag else out / tag
    done = target / "run.json"
    sets = [
        f"reduction.rfc={rfc}",
        f"reduction.rff={rff}",
        f"mesh.max_area={area}",
        f"time.dt={dt}",
        f"time.t_end={t_end}",
        "output.vtu=false",
        *extra,
    ]
    # the command line this point is equivalent to, for the log
    args = ["run", str(SCENE), *[x for s in sets for x in ("--set", s)], "--out", str(target)]
    if not done.is_file():
        load = load_average()
        print(f"[{time.strftime('%H:%M:%S')}] load {load}: pfemkit {' '.join(args)}", flush=True)
        try:
            result = pfemkit.run(SCENE, sets, out=target, progress=progress, bar=True)
        except (pfemkit.SceneError, pfemkit.NumericalFailure) as exc:
            raise SystemExit(f"pfemkit run failed for {target}: {exc}") from None
        print(json.dumps(result.summary), flush=True)  # the line `pfemkit run --json` prints
        (target / "load.txt").write_text(load + "\n")
    s = json.loads(done.read_text())
    h = read_history(target / "history.csv")
    area_t = np.asarray(h["area"])
    s.update(
        rfc=rfc,
        rff=rff,
        max_area=area,
        dir=str(target),
        command="pfemkit " + " ".join(args),
        worst_area_change=float(np.max(np.abs(area_t - s["area_initial"])) / s["area_initial"]),
        history=h,
        load=(target / "load.txt").read_text().strip() if (target / "load.txt").is_file() else "",
    )
    return s


# --------------------------------------------------------------------------- slip depth (Fig. 6)


def ground_surface(polygon: np.ndarray):
    """y(x) of the initial ground: the polygon's vertices above its base, in x order."""
    top = polygon[polygon[:, 1] > polygon[:, 1].min() + 1e-9]
    top = top[np.argsort(top[:, 0], kind="stable")]
    return lambda x: np.interp(x, top[:, 0], top[:, 1])


def slip_depth(run_dir: str | Path, moved: float = 0.1, peeq_fraction: float = 0.1) -> dict:
    """Deepest initial position, below the initial surface, of particles that moved > `moved` m
    and of particles whose (nodal) PEEQ exceeds `peeq_fraction` of its peak."""
    state, _, _ = checkpoint.read(run_dir)
    k = state.mesh.n_corners
    u = state.displacement[:k]
    x0 = state.mesh.nodes[:k] - u  # where each particle started
    depth = ground_surface(state.initial_polygon)(x0[:, 0]) - x0[:, 1]
    d = np.linalg.norm(u, axis=1)
    peeq = nodal_average(state.mesh, state.peeq)[:k]
    sel_u = d > moved
    sel_p = peeq > peeq_fraction * peeq.max() if peeq.max() > 0 else np.zeros(k, bool)
    return {
        "depth_moved_m": float(depth[sel_u].max()) if sel_u.any() else 0.0,
        "depth_peeq_m": float(depth[sel_p].max()) if sel_p.any() else 0.0,
        "n_moved": int(sel_u.sum()),
        "front_x_m": float(state.mesh.nodes[:k][sel_u, 0].max()) if sel_u.any() else None,
        "x_max_m": float(state.bounds[1]),
        "peeq_peak": float(peeq.max()),
    }


# --------------------------------------------------------------------------- figures


def plot_ratio(path: Path, crit: dict, rfc_runs: list[dict], rff_runs: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4))
    for runs, label, m in ((rfc_runs, f"RFC (RFF = {RF_CRIT})", "o-"), (rff_runs, f"RFF (RFC = {RF_CRIT})", "s-")):
        runs = sorted(runs, key=lambda r: r["rfc"] if label.startswith("RFC") else r["rff"])
        x = [r["rfc"] if label.startswith("RFC") else r["rff"] for r in runs]
        y = [r["mean_displacement"] / crit["mean_displacement"] for r in runs]
        ax.plot(x, y, m, label=label)
        for xi, yi, r in zip(x, y, runs):
            if r["stop_reason"] != "velocity":
                ax.annotate("t_end", (xi, yi), textcoords="offset points", xytext=(4, -10), fontsize=7)
    ax.set_xlabel("reduction factor")
    ax.set_ylabel("D / D_c")
    ax.set_title(
        f"Case 2, Δt = 0.5 s, max_area {crit['max_area']:g} m² (D_c = {crit['mean_displacement']:.3g} m)", fontsize=9
    )
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_velocity(path: Path, runs: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4))
    for r in runs:
        h = r["history"]
        ax.plot(h["t"], h["mean_velocity"], ".-", label=f"RFC {r['rfc']:g}, RFF {r['rff']:g}, a {r['max_area']:g}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("mean velocity of moving nodes (m/s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("Case 2, Δt = 0.5 s (seed Fig. 5: peak at 1.5 s, still by 4 s)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_profiles(path: Path, runs: list[dict]) -> None:
    """Final meshes side by side, displacement > 0.1 m coloured, initial profile dashed (seed Fig. 6)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.tri as mtri

    fig, axes = plt.subplots(1, len(runs), figsize=(5.2 * len(runs) + 1, 2.9), constrained_layout=True)
    vmax = 0.0
    states = [checkpoint.read(r["dir"])[0] for r in runs]
    for s in states:
        vmax = max(vmax, float(np.linalg.norm(s.displacement[: s.mesh.n_corners], axis=1).max()))
    cmap = plt.get_cmap("viridis").copy()
    cmap.set_under("lightgrey")
    for ax, r, s in zip(np.atleast_1d(axes), runs, states):
        k = s.mesh.n_corners
        d = np.linalg.norm(s.displacement[:k], axis=1)
        tri = mtri.Triangulation(s.mesh.nodes[:k, 0], s.mesh.nodes[:k, 1], s.mesh.corner_triangles)
        tc = ax.tripcolor(tri, d, shading="gouraud", cmap=cmap, vmin=0.1, vmax=vmax)
        ax.triplot(tri, color="k", lw=0.1, alpha=0.3)
        o = np.vstack([s.initial_polygon, s.initial_polygon[:1]])
        ax.plot(o[:, 0], o[:, 1], "k--", lw=0.8)
        # the initial positions of the moved particles: the failure surface is their lower envelope
        x0 = s.mesh.nodes[:k] - s.displacement[:k]
        ax.plot(x0[d > 0.1, 0], x0[d > 0.1, 1], ".", ms=1.2, color="tab:red", alpha=0.5)
        sd = r["slip"]
        ax.set_title(
            f"RFC {r['rfc']:g}, RFF {r['rff']:g}: t = {s.t:g} s ({r['stop_reason']}), "
            f"max |u| {d.max():.2f} m\nslip depth {sd['depth_moved_m']:.2f} m (|u| > 0.1 m), "
            f"{sd['depth_peeq_m']:.2f} m (PEEQ > 10 % peak)",
            fontsize=8,
        )
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
    fig.colorbar(tc, ax=axes, label="|u| (m), grey < 0.1 m", shrink=0.9, extend="min")
    fig.savefig(path, dpi=100)
    plt.close(fig)


# --------------------------------------------------------------------------- main


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--quick",
        action="store_true",
        help="max_area 0.24 for every run (D_c 0.176 m there; 0.32 has D_c = 0), RFC 4, 8, RFF 2.5, 3, t_end 10 s",
    )
    ap.add_argument("--out", default="bench-case2-sensitivity")
    ap.add_argument("--figures", default=None, help="also copy the PNGs here (e.g. docs/figures)")
    ap.add_argument("--sens-area", type=float, default=None, help="max_area of the sensitivity points (default 0.16)")
    ap.add_argument("--t-end", type=float, default=None, help="time.t_end bound (default 25 s)")
    ap.add_argument(
        "--fig6-t-end", type=float, default=None, help="time.t_end of the two Fig. 6 runs (default --t-end)"
    )
    ap.add_argument("--rfc", default="3,4,6,8")
    ap.add_argument("--rff", default="2.2,2.5,3")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    sens_area = a.sens_area or (0.24 if a.quick else FULL_AREA)
    t_end = a.t_end or (10.0 if a.quick else 25.0)
    rfcs = [float(v) for v in ("4,8" if a.quick else a.rfc).split(",")]
    rffs = [float(v) for v in ("2.5,3" if a.quick else a.rff).split(",")]
    fig6_area = sens_area if a.quick else FULL_AREA

    # cheap points first, the two full-size Fig. 6 runs last
    crit_full = run_point(out, RF_CRIT, RF_CRIT, FULL_AREA if not a.quick else sens_area, t_end=t_end)
    crit = crit_full if sens_area == crit_full["max_area"] else run_point(out, RF_CRIT, RF_CRIT, sens_area, t_end=t_end)
    rfc_runs = [crit] + [run_point(out, v, RF_CRIT, sens_area, t_end=t_end) for v in rfcs]
    rff_runs = [crit] + [run_point(out, RF_CRIT, v, sens_area, t_end=t_end) for v in rffs]
    fig6 = [
        run_point(out, 8.0, RF_CRIT, fig6_area, t_end=a.fig6_t_end or t_end),
        run_point(out, RF_CRIT, 3.0, fig6_area, t_end=a.fig6_t_end or t_end),
    ]
    if not crit["mean_displacement"] > 0:
        raise SystemExit(
            f"D_c = 0 at max_area {sens_area:g}: no particle of the critical run moved 0.1 m "
            "(a coarse mesh is stiffer); use a finer --sens-area"
        )
    for r in fig6:
        r["slip"] = slip_depth(r["dir"])

    runs = {r["dir"]: r for r in [crit_full, *fig6, *rfc_runs, *rff_runs]}
    cols = [
        "rfc",
        "rff",
        "max_area",
        "steps",
        "t",
        "stop_reason",
        "mean_displacement",
        "D_over_Dc",
        "max_displacement",
        "peak_mean_velocity",
        "t_peak",
        "worst_area_change",
        "detached",
        "projected",
        "unconverged_steps",
        "n_triangles",
        "wall_s",
        "load",
        "dir",
    ]
    with open(out / "case2_sensitivity.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in runs.values():
            dc = crit_full if r["max_area"] == crit_full["max_area"] else crit
            r["D_over_Dc"] = r["mean_displacement"] / dc["mean_displacement"]
            w.writerow([f"{r[c]:.6g}" if isinstance(r[c], float) else r[c] for c in cols])
            print(" ".join(f"{c}={r[c]:.4g}" if isinstance(r[c], float) else f"{c}={r[c]}" for c in cols[:-1]))
    worst = max(runs.values(), key=lambda r: r["worst_area_change"])
    summary = {
        "D_c": crit["mean_displacement"],
        "D_c_full": crit_full["mean_displacement"],
        "sens_area": sens_area,
        "t_end": t_end,
        "worst_area_change": worst["worst_area_change"],
        "worst_area_run": worst["dir"],
        "slip": {f"rfc{r['rfc']:g}_rff{r['rff']:g}": r["slip"] for r in fig6},
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))

    tag = "_quick" if a.quick else ""
    pngs = [out / f"case2_D_ratio{tag}.png", out / f"case2_velocity{tag}.png", out / f"case2_fig6_profiles{tag}.png"]
    plot_ratio(pngs[0], crit, rfc_runs, rff_runs)
    post = sorted([*rfc_runs[1:], *rff_runs[1:]], key=lambda r: (r["rff"], r["rfc"]))
    plot_velocity(pngs[1], [crit_full, *post])
    plot_profiles(pngs[2], fig6)
    copy_figures(pngs, a.figures)


def copy_figures(pngs, figures: str | None) -> None:
    """Copy the plots into the docs' figure folder (`--figures`), if one was given."""
    if not figures:
        return
    fig_dir = Path(figures)
    fig_dir.mkdir(parents=True, exist_ok=True)
    for p in pngs:
        (fig_dir / p.name).write_bytes(p.read_bytes())


if __name__ == "__main__":
    main()
