"""Limit-equilibrium FOS of the Griffiths & Lane (1999) Example 2 type slope, beside pfemkit's.

    pip install -e ".[bench]"            # xslope and pyslope (limit equilibrium, circles)
    python benchmarks/layered_foundation_le.py [--lambdas 0.5,1,1.5,2] [--no-xslope] [--no-pyslope] [--no-circle]
        [--json OUT]

The geometry and strengths of examples/layered_weak_foundation.toml, written out for each LE
code: slope H = 10 m at 2:1 (crest 0-20 m at y = 20 m, toe at (40, 10), toe flat to x = 60 m)
on a foundation 10 m deep (0 <= y <= 10 m), phi = 0, gamma = 19.62 kN/m³, c_u1 = 0.25 gamma H =
49.05 kPa in the slope and c_u2 = lambda c_u1 in the foundation. For phi = 0 Bishop's simplified
method reduces to the moment equilibrium of the circle (the ordinary method gives the same FOS).

- xslope: Bishop, 40 slices, `circular_search(seed="grid")`, which seeds the refinement with the
  best circle of each competing tangent family (shallow toe circles in the slope, deep circles
  through the foundation, down to the fixed base at y = 0), plus a toe circle and a base-tangent
  circle of our own.
- pyslope: Bishop, 50 slices, its own search over circles between two surface points; its model
  is larger (50 m tall, 40 m of crest and toe flat), so the scene's fixed base is a very strong
  third layer (c = 100 c_u1) from 10 m below the toe down.
- circle: this script's own check, the moment equilibrium of each circle with the sliding mass
  and the arc lengths in each layer cut exactly from the geometry, best deep and best shallow
  circle each (grid, then Nelder-Mead).

The critical circle is "deep" when its lowest point lies below the top of the foundation
(y < 10 m), "shallow" otherwise. pfemkit's strength-reduction FOS is not rerun here (slow); the
values come from docs/scenes.md (benchmarks/layered_foundation.py --max-area 0.25).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

GAMMA = 2000.0 * 9.81 / 1000.0  # kN/m³
H = 10.0
C_U1 = 0.25 * GAMMA * H  # kPa
Y_FOUNDATION = 10.0  # top of the foundation, m
# pfemkit FOS at mesh.max_area = 0.25 m², from docs/scenes.md ([regions]); not recomputed here
PFEMKIT_025 = {0.5: 0.852, 1.0: 1.451, 1.5: 2.027, 2.0: 2.073}


def depth_label(y_low: float) -> str:
    return "deep (through the foundation)" if y_low < Y_FOUNDATION - 0.05 else "shallow (above the foundation)"


def xslope_fos(lam: float, workdir: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    from shapely.geometry import Polygon
    from xslope.fileio import default_template_path, load_slope_data, save_slope_data_to_xlsx
    from xslope.search import circular_search

    def mat(name: str, c: float) -> dict:
        return {
            "name": name,
            "gamma": GAMMA,
            "gamma_sat": None,
            "option": "mc",
            "c": c,
            "phi": 0.0,
            "u": "none",
            "E": 1e5,
            "nu": 0.3,
        }

    sd = {
        "unit_system": "si",
        "gamma_water": 9.81,
        "tcrack_depth": 0.0,
        "tcrack_water": 0.0,
        "k_seismic": 0.0,
        "k_vertical": 0.0,
        "materials": [mat("slope", C_U1), mat("foundation", lam * C_U1)],
        "polygons": [
            {"mat_id": 0, "polygon": Polygon([(0, 10), (40, 10), (20, 20), (0, 20)])},
            {"mat_id": 1, "polygon": Polygon([(0, 0), (60, 0), (60, 10), (40, 10), (0, 10)])},
        ],
        # a toe circle and a circle tangent to the base, both centred above the face
        "circles": [
            {"Xo": 30.0, "Yo": 30.0, "Depth": 30.0 - ((30 - 40) ** 2 + (30 - 10) ** 2) ** 0.5},
            {"Xo": 30.0, "Yo": 30.0, "Depth": 0.0},
        ],
    }
    workdir.mkdir(parents=True, exist_ok=True)
    dst = workdir / f"lambda_{lam:g}.xlsx"
    if dst.exists():
        dst.unlink()
    save_slope_data_to_xlsx(sd, str(dst), template=default_template_path())
    t0 = time.perf_counter()
    fs_cache, converged, _, _ = circular_search(load_slope_data(str(dst)), "bishop", num_slices=40, seed="grid")
    best = fs_cache[0]
    fs = best["FS"] if "FS" in best else best["solver_result"]["FS"]
    xo, yo, d = float(best["Xo"]), float(best["Yo"]), float(best["Depth"])
    return {
        "fos": float(fs),
        "converged": bool(converged),
        "Xo": xo,
        "Yo": yo,
        "R": yo - d,
        "y_lowest": d,
        "surface": depth_label(d),
        "wall_s": round(time.perf_counter() - t0, 1),
    }


def pyslope_fos(lam: float) -> dict:
    from pyslope import Material, Slope

    s = Slope(height=H, angle=None, length=2 * H)
    # pyslope sizes its model itself (total height max(3H, 2.5 L) = 50 m, crest and toe flat 40 m
    # each) and lets the deepest material run to the model's bottom; the fixed base of the scene
    # at 10 m below the toe is a third, very strong layer (c = 100 c_u1) under the foundation
    s.set_materials(
        Material(unit_weight=GAMMA, friction_angle=0, cohesion=C_U1, depth_to_bottom=H),
        Material(unit_weight=GAMMA, friction_angle=0, cohesion=lam * C_U1, depth_to_bottom=2 * H),
        Material(unit_weight=GAMMA, friction_angle=0, cohesion=100 * C_U1, depth_to_bottom=5 * H),
    )
    s.update_analysis_options(slices=50, iterations=2500, tolerance=0.0005, max_iterations=50)
    t0 = time.perf_counter()
    s.analyse_slope()
    fos = float(s.get_min_FOS())
    xc, yc, r = (float(v) for v in s.get_min_FOS_circle())
    y0 = s._external_height - 2 * H  # pyslope's elevation of the scene's base (y = 0 here)
    x0 = s._top_coord[0] - 20.0  # pyslope's x of the scene's x = 0 (crest edge at x = 20 m here)
    return {
        "fos": fos,
        "Xo": xc - x0,
        "Yo": yc - y0,
        "R": r,
        "y_lowest": yc - r - y0,
        "surface": depth_label(yc - r - y0),
        "wall_s": round(time.perf_counter() - t0, 1),
    }


def circle_fos(lam: float) -> dict:
    """The circle's own moment equilibrium (phi = 0: FOS = R sum(c_i L_i) / (W a)), with the
    sliding mass and the arc lengths in each layer cut exactly from the geometry (shapely), the
    best deep circle (lowest point 0 <= y <= 10 m) and the best shallow one (10 <= y < 20 m)
    each found by a grid over centre and depth refined with Nelder-Mead: a check on the two LE
    codes' slices and searches."""
    import numpy as np
    from scipy.optimize import minimize
    from shapely.geometry import Point, Polygon

    slope = Polygon([(0, 10), (40, 10), (20, 20), (0, 20)])
    soil = slope.union(Polygon([(0, 0), (60, 0), (60, 10), (0, 10)]))

    def fos(xc: float, yc: float, y_low: float) -> float:
        r = yc - y_low
        if y_low < -1e-9 or r <= 0:
            return 99.0
        disk = Point(xc, yc).buffer(r, quad_segs=512)
        mass = soil.intersection(disk)
        x_min, _, x_max, _ = mass.bounds
        if mass.area < 1.0 or x_min < 1e-6 or x_max > 60 - 1e-6:  # it must leave through the ground
            return 99.0
        arc = disk.exterior.intersection(soil)
        l1 = arc.intersection(slope.buffer(1e-9)).length
        drive = GAMMA * mass.area * (xc - mass.centroid.x)  # the mass moves towards +x, the toe
        return 99.0 if drive <= 0 else r * C_U1 * (l1 + lam * (arc.length - l1)) / drive

    out = {}
    for name, lo, hi in (("deep", 0.0, 10.0), ("shallow", 10.0, 19.9)):
        grid = [
            (fos(xc, yc, yl), (xc, yc, yl))
            for xc in np.arange(20, 45, 2.0)
            for yc in np.arange(20, 45, 2.0)
            for yl in np.arange(lo, hi, 1.0)
        ]
        x0 = min(grid)[1]
        res = minimize(
            lambda q, lo=lo, hi=hi: fos(*q) if lo <= q[2] <= hi else 99.0,
            x0,
            method="Nelder-Mead",
            options={"xatol": 1e-3, "fatol": 1e-5},
        )
        xc, yc, yl = (float(v) for v in res.x)
        out[name] = {"fos": float(res.fun), "Xo": xc, "Yo": yc, "R": yc - yl, "y_lowest": yl}
    best = min(out.values(), key=lambda v: v["fos"])
    return {
        **best,
        "surface": depth_label(best["y_lowest"]),
        "deep_fos": out["deep"]["fos"],
        "shallow_fos": out["shallow"]["fos"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lambdas", default="0.5,1,1.5,2")
    ap.add_argument("--no-pyslope", action="store_true")
    ap.add_argument("--no-xslope", action="store_true")
    ap.add_argument("--no-circle", action="store_true", help="skip the exact circle moment-equilibrium check")
    ap.add_argument("--workdir", default="layered-foundation-le", help="where xslope's input workbooks go")
    ap.add_argument("--json", help="write the rows as JSON here")
    a = ap.parse_args()
    rows = []
    for lam in (float(x) for x in a.lambdas.split(",")):
        r: dict = {"lambda": lam, "c_u2_kPa": lam * C_U1, "pfemkit_fos_0.25": PFEMKIT_025.get(lam)}
        if not a.no_xslope:
            r["xslope"] = xslope_fos(lam, Path(a.workdir))
        if not a.no_pyslope:
            r["pyslope"] = pyslope_fos(lam)
        if not a.no_circle:
            r["circle"] = circle_fos(lam)
        rows.append(r)
        print(json.dumps(r), flush=True)
    codes = [c for c in ("xslope", "pyslope", "circle") if c in rows[0]]
    label = {"xslope": "xslope Bishop", "pyslope": "pyslope Bishop", "circle": "circle moment equilibrium"}
    print("\n| λ | pfemkit FOS (0.25 m²) |" + "".join(f" {label[c]} FOS | {c} critical circle |" for c in codes))
    print("|---" * (2 + 2 * len(codes)) + "|")
    for r in rows:
        pf = "—" if r["pfemkit_fos_0.25"] is None else f"{r['pfemkit_fos_0.25']:.3f}"
        line = f"| {r['lambda']:g} | {pf} |"
        for c in codes:
            q = r[c]
            line += f" {q['fos']:.3f} | {q['surface']}, lowest point y = {q['y_lowest']:.1f} m, R = {q['R']:.1f} m |"
        print(line)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
