"""Side-by-side speed: pfemkit's FOS and runs against xslope's FE strength reduction, in one process run.

    python benchmarks/speed.py [--out DIR] [--only gl_pfemkit,gl_xslope,...] [--real-case]
                               [--gl-area 2.0] [--xslope-size 2.0] [--xslope-tol 0.005]

Items, each in its own subprocess (wall and CPU seconds of that child, its peak memory):

  gl_pfemkit    Griffiths & Lane (1999) Example 1 (examples/case1.toml: H = 10 m, 2:1, c = 10 kPa,
                φ = 20°, ψ = 0, on a 5 m foundation) at `mesh.max_area = --gl-area` (T6/3 triangles)
  gl_xslope     the same slope in xslope's `solve_ssrm` (viscoplastic FE strength reduction, tri6
                elements from its gmsh mesher at target size --xslope-size, bracket [1, 2], bracket
                width --xslope-tol like pfemkit's 0.005); needs `pip install -e ".[bench]"`
  case1         `pfemkit fos examples/case1.toml` (ψ = 0, 2,824 triangles)
  gl_pfemkit_w1, case1_w1
                the same with `strength_reduction.workers=1` (one solve at a time; the default 2
                solves the gravity balance and some trials beside the search), for the ratio
  case1_assoc   the same with `material.psi=20` (associated)
  readme_run    `pfemkit run examples/case2.toml`, the README's run
  real_step     (--real-case only: ~20k triangles, 1.3 GB) one dynamic step of
                examples/ca_mengoni_synthetic/dynamic.toml

Prints each time, FOS and the xslope/pfemkit ratios on G&L Ex. 1 (solve wall time, whole command,
CPU seconds of the child: the one to read on a shared machine), and writes DIR/speed.json.
xslope's units are kN, kPa and kN/m³; the scene's are N, Pa and kg/m³ with g = 9.81 m/s².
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
ITEMS = ("gl_pfemkit", "gl_pfemkit_w1", "gl_xslope", "case1", "case1_w1", "case1_assoc", "readme_run", "real_step")
ONE_WORKER = ["--set", "strength_reduction.workers=1"]


def xslope_gl_ex1(target_size: float, tol: float) -> dict:
    """xslope's SSRM FOS of G&L Ex. 1 (run in a child process: `--xslope-child`)."""
    import matplotlib

    matplotlib.use("Agg")
    import tomllib

    from shapely.geometry import Polygon
    from xslope.fem import build_fem_data, solve_ssrm
    from xslope.mesh import build_mesh_from_polygons, get_material_polygons

    scene = tomllib.loads(CASE1.read_text())
    m = scene["material"]
    gamma = m["rho"] * scene["gravity"]["g"] / 1e3  # kN/m³
    slope = {
        "unit_system": "si",
        "gamma_water": 9.81,
        "materials": [
            {
                "name": "soil",
                "gamma": gamma,
                "option": "mc",
                "c": m["c"] / 1e3,
                "phi": m["phi"],
                "u": "none",
                "E": m["E"] / 1e3,
                "nu": m["nu"],
            }
        ],
        "polygons": [{"mat_id": 0, "polygon": Polygon(scene["geometry"]["polygon"])}],
    }
    t0 = time.perf_counter()
    mesh = build_mesh_from_polygons(get_material_polygons(slope), target_size=target_size, element_type="tri6")
    fem = build_fem_data(slope, mesh)
    t1 = time.perf_counter()
    res = solve_ssrm(fem, F_min=1.0, F_max=2.0, tolerance=tol)
    t2 = time.perf_counter()
    lo, hi = res.get("final_interval", (None, None))
    return {
        "fos": res.get("FS"),
        "bracket": [lo, hi],
        "converged": bool(res.get("converged")),
        "n_triangles": len(mesh["elements"]),
        "n_nodes": len(mesh["nodes"]),
        "setup_s": round(t1 - t0, 2),
        "solve_s": round(t2 - t1, 2),
    }


def child(cmd: list[str]) -> tuple[subprocess.CompletedProcess, float, float, float]:
    """Run `cmd`; (process, wall s, CPU s of the child, peak RSS MB of the child: os.wait4's rusage)."""
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, text=True, cwd=ROOT)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        done = subprocess.CompletedProcess(cmd, proc.returncode, out.read(), err.read())
    return done, wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024


def last_json(text: str) -> dict:
    return json.loads(text.strip().splitlines()[-1])


def pfemkit_fos(args: list[str]) -> dict:
    cmd = [sys.executable, "-m", "pfemkit", "fos", *args, "--no-files", "--json"]
    proc, wall, cpu, rss = child(cmd)
    if proc.returncode != 0:
        return {"error": proc.stderr.strip().splitlines()[-1:], "command_s": round(wall, 2)}
    out = last_json(proc.stdout)
    return {
        "fos": out["fos"],
        "bracket": out["bracket"],
        "solves": out["solves"],
        "solve_s": out["wall_s"],
        "n_triangles": out["n_triangles"],
        "command_s": round(wall, 2),
        "cpu_s": round(cpu, 2),
        "peak_mb": round(rss),
    }


def pfemkit_run(scene: str, extra: list[str]) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "pfemkit", "run", scene, *extra, "--out", str(Path(tmp) / "run"), "--json"]
        proc, wall, cpu, rss = child(cmd)
    if proc.returncode != 0:
        return {"error": proc.stderr.strip().splitlines()[-1:], "command_s": round(wall, 2)}
    out = last_json(proc.stdout)
    keep = ("steps", "t", "max_displacement", "mean_displacement", "wall_s", "timing_s", "n_triangles")
    row = {k: out[k] for k in keep if k in out}
    row.update(command_s=round(wall, 2), cpu_s=round(cpu, 2), peak_mb=round(rss))
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench-speed")
    ap.add_argument("--only", default=None, help="comma-separated items (default: all but real_step)")
    ap.add_argument("--real-case", action="store_true", help="also one real-case dynamic step (slow, 1.3 GB)")
    ap.add_argument("--gl-area", type=float, default=2.0, help="pfemkit mesh.max_area of G&L Ex. 1, m²")
    ap.add_argument("--xslope-size", type=float, default=2.0, help="xslope target element size of G&L Ex. 1, m")
    ap.add_argument("--xslope-tol", type=float, default=0.005, help="xslope SSRM bracket width")
    ap.add_argument("--xslope-child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.xslope_child:
        print(json.dumps(xslope_gl_ex1(a.xslope_size, a.xslope_tol)))
        return
    items = a.only.split(",") if a.only else [i for i in ITEMS if i != "real_step" or a.real_case]
    results: dict[str, dict] = {"loadavg_start": Path("/proc/loadavg").read_text().split()[:3]}
    for item in items:
        print(f"{item} ...", flush=True)
        if item in ("gl_pfemkit", "gl_pfemkit_w1"):
            r = pfemkit_fos([str(CASE1), "--set", f"mesh.max_area={a.gl_area}"] + (ONE_WORKER if "w1" in item else []))
        elif item == "gl_xslope":
            cmd = [
                sys.executable,
                __file__,
                "--xslope-child",
                "--xslope-size",
                str(a.xslope_size),
                "--xslope-tol",
                str(a.xslope_tol),
            ]
            proc, wall, cpu, rss = child(cmd)
            if proc.returncode != 0:
                r = {"error": proc.stderr.strip().splitlines()[-3:], "command_s": round(wall, 2)}
            else:
                r = dict(last_json(proc.stdout), command_s=round(wall, 2), cpu_s=round(cpu, 2), peak_mb=round(rss))
        elif item == "case1":
            r = pfemkit_fos([str(CASE1)])
        elif item == "case1_w1":
            r = pfemkit_fos([str(CASE1)] + ONE_WORKER)
        elif item == "case1_assoc":
            r = pfemkit_fos([str(CASE1), "--set", "material.psi=20"])
        elif item == "readme_run":
            r = pfemkit_run(str(ROOT / "examples" / "case2.toml"), [])
        elif item == "real_step":
            dyn = ROOT / "examples" / "ca_mengoni_synthetic" / "dynamic.toml"
            r = pfemkit_run(str(dyn), ["--set", "time.t_end=1.0"])
        else:
            raise SystemExit(f"unknown item {item!r}; items: {', '.join(ITEMS)}")
        results[item] = r
        print(f"  {json.dumps(r)}", flush=True)
    gl, xs = results.get("gl_pfemkit", {}), results.get("gl_xslope", {})
    if "solve_s" in gl and "solve_s" in xs:
        results["gl_ratio_solve"] = round(xs["solve_s"] / max(gl["solve_s"], 1e-9), 2)
        results["gl_ratio_command"] = round(xs["command_s"] / max(gl["command_s"], 1e-9), 2)
        # CPU seconds of each child: on a shared machine wall time mostly measures the other jobs
        results["gl_ratio_cpu"] = round(xs["cpu_s"] / max(gl["cpu_s"], 1e-9), 2)
        print(
            f"G&L Ex. 1: xslope {xs['fos']:.3f} in {xs['solve_s']:.1f} s ({xs['n_triangles']} tri6), pfemkit "
            f"{gl['fos']:.3f} in {gl['solve_s']:.1f} s ({gl['n_triangles']} T6/3): {results['gl_ratio_solve']}x "
            f"(whole commands {results['gl_ratio_command']}x, CPU {results['gl_ratio_cpu']}x)"
        )
    for two, one in (("gl_pfemkit", "gl_pfemkit_w1"), ("case1", "case1_w1")):
        if "solve_s" in results.get(two, {}) and "solve_s" in results.get(one, {}):
            ratio = round(results[one]["solve_s"] / max(results[two]["solve_s"], 1e-9), 2)
            results[f"{two}_ratio_workers"] = ratio
            print(f"{two}: one worker {results[one]['solve_s']:.1f} s, two {results[two]['solve_s']:.1f} s: {ratio}x")
    results["loadavg_end"] = Path("/proc/loadavg").read_text().split()[:3]
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "speed.json").write_text(json.dumps(results, indent=1))
    print(f"wrote {out / 'speed.json'}")


if __name__ == "__main__":
    main()
