"""FOS against triangles: uniform meshes against meshes adapted to the collapse mechanism (`[mesh.adapt]`).

    python benchmarks/adaptive_mesh.py [--out DIR] [--cases case1,gl_ex1] [--areas 4,2,1,0.5,0.25,0.125,0.0625]
                                       [--start 8] [--cycles 5] [--psi0-areas 0.25] [--psi0-cycles 3]

Cases (clarabel, associated flow ψ = φ = 20°: one limit analysis a trial):

  case1    examples/case1.toml: the Griffiths & Lane (1999) Example 1 slope (H = 10 m, 2:1, c = 10 kPa,
           φ = 20°) on a 5 m foundation, the seed's Case 1 (benchmarks/speed.py runs it as "G&L Ex. 1")
  gl_ex1   Griffiths & Lane's Example 1 as published: no foundation layer (depth factor D = 1), the
           rigid rough base at the toe; our reading of their Fig. 3, with the 12 m crest of Case 1:
           polygon (0,0) (32,0) (12,10) (0,10); published FOS 1.4 (FE), about 1.38 (Bishop–Morgenstern)

For each case: the uniform ladder `--areas` (max_area, m²), then one adaptive run from `--start` m²
with `--cycles` refinements; its rows are the meshes of the cycles, each with the solves and wall
seconds spent up to it (a run with `mesh.adapt.cycles = k` is the first k + 1 rows: the same meshes).
`--psi0-areas` / `--psi0-cycles` add Case 1 as shipped (ψ = 0, non-associated): uniform at those areas
and an adaptive run (empty: skipped). Every run is `pfemkit fos --json --no-files` in its own process
(CPU seconds of that process: the figure to read on a shared machine).

Prints a table and, from each case's finest uniform mesh, the first adaptive mesh within 0.5 % of its
FOS and the ratio of triangles; writes DIR/adaptive_mesh.json, DIR/adaptive_mesh.md,
DIR/adaptive_mesh_fos.png (FOS against triangles) and DIR/adaptive_mesh_<case>.png (the last
adaptive mesh over its mechanism's plastic strain). `--merge A.json B.json ...` rewrites the table,
verdicts and plot from earlier runs' JSON, solving nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASE1 = ROOT / "examples" / "case1.toml"
CASES = {
    "case1": ["material.psi=20"],
    "gl_ex1": ["material.psi=20", "geometry.polygon=[[0, 0], [32, 0], [12, 10], [0, 10]]"],
    "case1_psi0": [],
}
TARGET = 0.005  # the issue's: within 0.5 % of the finest uniform FOS


def fos_run(overrides: list[str], out: Path | None = None) -> dict:
    """`pfemkit fos` of Case 1 with `overrides` in a child process: its JSON, wall and CPU seconds."""
    cmd = [sys.executable, "-m", "pfemkit", "fos", str(CASE1), "--json"]
    cmd += ["--out", str(out)] if out is not None else ["--no-files"]
    for o in overrides:
        cmd += ["--set", o]
    with tempfile.TemporaryFile("w+") as fout, tempfile.TemporaryFile("w+") as ferr:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=fout, stderr=ferr, text=True, cwd=ROOT)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        fout.seek(0)
        ferr.seek(0)
        stdout, stderr = fout.read(), ferr.read()
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{stderr[-2000:]}")
    out_json = json.loads(stdout.strip().splitlines()[-1])
    out_json.update(command_s=round(wall, 2), cpu_s=round(usage.ru_utime + usage.ru_stime, 2))
    return out_json


def uniform_row(case: str, area: float) -> dict:
    r = fos_run([*CASES[case], f"mesh.max_area={area}"])
    return {
        "case": case,
        "mesh": f"uniform {area:g} m²",
        "n_triangles": r["n_triangles"],
        "fos": r["fos"],
        "solves": r["solves"],
        "wall_s": r["wall_s"],
        "cpu_s": r["cpu_s"],
    }


def adaptive_rows(case: str, start: float, cycles: int, out: Path) -> list[dict]:
    """The rows of one adaptive run: solves and search + refinement seconds spent up to each mesh."""
    folder = out / f"fos_{case}_adaptive"
    r = fos_run([*CASES[case], f"mesh.max_area={start}", f"mesh.adapt.cycles={cycles}"], out=folder)
    rows, solves, wall = [], 0, 0.0
    for k, c in enumerate(r["adapt"]["cycles"]):
        solves += c["solves"]
        wall += c["wall_s"]
        rows.append(
            {
                "case": case,
                "mesh": f"adaptive from {start:g} m², cycle {c['cycle']}",
                "n_triangles": c["n_triangles"],
                "fos": c["fos"],
                "associated": c["associated"],
                "solves": solves,
                "wall_s": round(wall, 2),
                # the process's CPU seconds cover the whole run: only the last row's are its own
                "cpu_s": r["cpu_s"] if k == len(r["adapt"]["cycles"]) - 1 else None,
            }
        )
        wall += c.get("refine_s", 0.0)
    if r["adapt"]["detail"]:
        print(f"  {case}: refinement stopped: {r['adapt']['detail']}", flush=True)
    plot_mesh(folder / "mechanism.vtu", out / f"adaptive_mesh_{case}.png", rows[-1])
    return rows


def plot_mesh(vtu: Path, png: Path, row: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import meshio

    m = meshio.read(vtu)
    xy = m.points[:, :2]
    tri = m.cells_dict["triangle6"][:, :3]
    fig, ax = plt.subplots(figsize=(9, 3.6))
    strain = m.point_data["plastic_strain"]
    ax.tripcolor(xy[:, 0], xy[:, 1], tri, strain / (strain.max() or 1.0), shading="gouraud", cmap="Reds")
    ax.triplot(xy[:, 0], xy[:, 1], tri, color="0.35", lw=0.15)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{row['case']}: {row['mesh']}, {row['n_triangles']} triangles, FOS {row['fos']:.4f}")
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


def verdict(rows: list[dict], case: str) -> str:
    uni = [r for r in rows if r["case"] == case and r["mesh"].startswith("uniform")]
    ada = [r for r in rows if r["case"] == case and r["mesh"].startswith("adaptive")]
    if not uni or not ada:
        return f"{case}: no uniform or no adaptive rows"
    ref = max(uni, key=lambda r: r["n_triangles"])
    hits = [r for r in ada if abs(r["fos"] - ref["fos"]) <= TARGET * ref["fos"]]
    if not hits:
        return f"{case}: no adaptive mesh within 0.5 % of the finest uniform FOS {ref['fos']:.4f} ({ref['n_triangles']} triangles)"
    best = min(hits, key=lambda r: r["n_triangles"])
    ratio = ref["n_triangles"] / best["n_triangles"]
    return (
        f"{case}: finest uniform {ref['fos']:.4f} on {ref['n_triangles']} triangles; adaptive {best['fos']:.4f} "
        f"({100 * (best['fos'] / ref['fos'] - 1):+.2f} %) on {best['n_triangles']} ({best['mesh']}): "
        f"{ratio:.1f}x fewer triangles, {best['solves']} against {ref['solves']} solves, "
        f"{best['wall_s']:.1f} against {ref['wall_s']:.1f} s ({'met' if ratio >= 4 else 'not met'})"
    )


def plot_curves(rows: list[dict], png: Path) -> None:
    """FOS against triangles (log), one panel per case: the uniform ladder, the adaptive meshes and
    the ±0.5 % band around the finest uniform FOS."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = list(dict.fromkeys(r["case"] for r in rows))
    fig, axes = plt.subplots(1, len(cases), figsize=(4.2 * len(cases), 3.6), squeeze=False)
    for ax, case in zip(axes[0], cases):
        for kind, style in (("uniform", "o-"), ("adaptive", "s-")):
            pts = sorted((r["n_triangles"], r["fos"]) for r in rows if r["case"] == case and r["mesh"].startswith(kind))
            if pts:
                ax.plot(*zip(*pts), style, ms=4, label=kind)
        uni = [r for r in rows if r["case"] == case and r["mesh"].startswith("uniform")]
        if uni:
            ref = max(uni, key=lambda r: r["n_triangles"])["fos"]
            ax.axhspan(ref * (1 - TARGET), ref * (1 + TARGET), color="0.85", label="finest uniform ± 0.5 %")
        ax.set_xscale("log")
        ax.set_xlabel("triangles")
        ax.set_ylabel("FOS")
        ax.set_title(case)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=150)
    plt.close(fig)


def order(rows: list[dict]) -> list[dict]:
    """Rows by case (first seen), the uniform ones coarse to fine, then the adaptive ones; one per mesh."""
    cases = list(dict.fromkeys(r["case"] for r in rows))
    unique = {(r["case"], r["mesh"]): r for r in rows}
    return sorted(
        unique.values(),
        key=lambda r: (cases.index(r["case"]), not r["mesh"].startswith("uniform"), r["n_triangles"]),
    )


def write(rows: list[dict], out: Path, meta: dict) -> None:
    rows = order(rows)
    verdicts = [verdict(rows, c) for c in dict.fromkeys(r["case"] for r in rows)]
    (out / "adaptive_mesh.json").write_text(json.dumps({**meta, "rows": rows, "verdicts": verdicts}, indent=1))
    (out / "adaptive_mesh.md").write_text(markdown(rows) + "\n" + "\n".join(f"- {v}" for v in verdicts) + "\n")
    plot_curves(rows, out / "adaptive_mesh_fos.png")
    print(markdown(rows))
    print("\n".join(verdicts))
    print(f"wrote {out / 'adaptive_mesh.json'}, {out / 'adaptive_mesh.md'}, {out / 'adaptive_mesh_fos.png'}")


def markdown(rows: list[dict]) -> str:
    lines = [
        "| case | mesh | triangles | FOS | solves | wall s | CPU s |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        cpu = "" if r.get("cpu_s") is None else f"{r['cpu_s']:.1f}"
        lines.append(
            f"| {r['case']} | {r['mesh']} | {r['n_triangles']:,} | {r['fos']:.4f} | {r['solves']} | "
            f"{r['wall_s']:.1f} | {cpu} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench-adaptive-mesh")
    ap.add_argument("--cases", default="case1,gl_ex1", help="comma-separated: case1, gl_ex1 (empty: none)")
    ap.add_argument("--areas", default="4,2,1,0.5,0.25,0.125,0.0625", help="uniform max_area ladder, m²")
    ap.add_argument("--start", type=float, default=8.0, help="max_area of the adaptive runs' first mesh, m²")
    ap.add_argument("--cycles", type=int, default=5, help="mesh.adapt.cycles of the adaptive runs (0: none)")
    ap.add_argument("--psi0-areas", default="", help="Case 1 as shipped (ψ = 0): uniform max_area values, m²")
    ap.add_argument("--psi0-cycles", default="", help="Case 1 as shipped (ψ = 0): mesh.adapt.cycles values")
    ap.add_argument("--merge", nargs="+", default=None, help="only rewrite table and plot from these JSON files")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.merge:
        merged = [json.loads(Path(f).read_text()) for f in a.merge]
        write([r for m in merged for r in m["rows"]], out, {"merged": a.merge})
        return
    rows: list[dict] = []
    runs: list[tuple[str, str, float]] = []  # (case, kind, max_area or cycles)
    for case in [c for c in a.cases.split(",") if c]:
        runs += [(case, "uniform", float(x)) for x in a.areas.split(",") if x]
        if a.cycles > 0:
            runs.append((case, "adaptive", a.cycles))
    runs += [("case1_psi0", "uniform", float(x)) for x in a.psi0_areas.split(",") if x]
    runs += [("case1_psi0", "adaptive", int(k)) for k in a.psi0_cycles.split(",") if k]
    meta = {"loadavg_start": Path("/proc/loadavg").read_text().split()[:3], "args": vars(a)}
    for case, kind, value in runs:
        print(f"{case} {kind} {value} ...", flush=True)
        if kind == "uniform":
            new = [uniform_row(case, value)]
        elif case == "case1_psi0":
            # ψ = 0: each cycle count is its own run (its final search is the non-associated one)
            new = adaptive_rows(case, a.start, int(value), out)[-1:]
        else:
            new = adaptive_rows(case, a.start, int(value), out)
        for r in new:
            print(
                f"  {r['mesh']:<34} {r['n_triangles']:>7,} triangles  FOS {r['fos']:.4f}  {r['solves']:>4} solves  "
                f"{r['wall_s']:8.1f} s" + ("" if r.get("cpu_s") is None else f"  CPU {r['cpu_s']:.1f} s"),
                flush=True,
            )
        rows += new
        (out / "adaptive_mesh.json").write_text(json.dumps({**meta, "rows": rows}, indent=1))
    meta["loadavg_end"] = Path("/proc/loadavg").read_text().split()[:3]
    write(rows, out, meta)


if __name__ == "__main__":
    main()
