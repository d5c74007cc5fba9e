"""Six slopes none of pfemkit's examples is: pfemkit's FOS beside limit equilibrium (xslope's Bishop
and Spencer circular searches) on the same geometry, strengths, water, loads and seismic coefficient.

    pip install -e ".[bench]"                          # xslope 1.1.1, benchmark-only
    python benchmarks/le_slopes.py --json le_slopes.json [--cases steep45,bench] [--codes pfemkit,xslope]
    python benchmarks/le_slopes.py --merge a.json b.json    # one table from runs of each code

Each case is written once (`CASES`) and given to both codes. pfemkit runs with associated flow
(ψ = φ: limit equilibrium has no flow rule), clarabel, once on the case's uniform mesh and once
adapted on its mechanism (`mesh.adapt.cycles = 4` from a mesh of 8 times the area): the mixed T6/3
FOS falls with refinement, so the adapted figure is the one to set beside a converged
limit-equilibrium minimum. xslope searches circles from a toe circle and a deeper one (40 slices); a circle is an
upper bound of the critical surface's FOS for the same method, not a bound of the exact collapse.
See docs/real-slopes.md ("Slopes pfemkit's examples are not").
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

G = 9.81

CASE1 = [[0, 0], [45, 0], [45, 5], [32, 5], [12, 15], [0, 15]]


def toe_circles(toe: tuple[float, float], crest_x: float) -> list[dict[str, float]]:
    """xslope's starting circles: one through the toe, one reaching below it, both centred above the face."""
    xo = 0.5 * (toe[0] + crest_x)
    yo = toe[1] + 2.0 * abs(toe[0] - crest_x)
    r = ((xo - toe[0]) ** 2 + (yo - toe[1]) ** 2) ** 0.5
    return [{"Xo": xo, "Yo": yo, "Depth": yo - r}, {"Xo": xo, "Yo": yo, "Depth": max(0.0, toe[1] - (yo - toe[1]) / 8)}]


# materials[0] is the scene's [material] (the whole domain), later ones its [[regions]]; ρ in kg/m³, c in Pa
CASES: dict[str, dict[str, Any]] = {
    "steep45": {
        "what": "H = 8 m at 1:1 on a 4 m foundation, c = 15 kPa, φ = 30°",
        "domain": [[0, 0], [40, 0], [40, 4], [24, 4], [16, 12], [0, 12]],
        "materials": [{"rho": 1937.0, "c": 15e3, "phi": 30.0}],
        "circles": toe_circles((24, 4), 16),
    },
    "clay_phi0": {
        "what": "undrained clay, c_u = 30 kPa, H = 6 m at 1.5:1 on a 6 m foundation",
        "domain": [[0, 0], [45, 0], [45, 6], [25, 6], [16, 12], [0, 12]],
        "materials": [{"rho": 1800.0, "c": 30e3, "phi": 0.0}],
        "circles": toe_circles((25, 6), 16),
    },
    "clay_cu_depth": {
        "what": "undrained clay, c_u = 15 kPa at the crest growing 2 kPa/m with depth, H = 10 m at 2:1 on a 10 m foundation",
        "domain": [[0, 0], [60, 0], [60, 10], [32, 10], [12, 20], [0, 20]],
        "materials": [{"rho": 1900.0, "c": 15e3, "phi": 0.0, "c_gradient": 2e3, "c_datum": 20.0}],
        "circles": toe_circles((32, 10), 12),
    },
    "two_layer": {
        "what": "Case 1's slope, a weaker sandy layer (c = 4 kPa, φ = 28°) above y = 10 m over c = 15 kPa, φ = 20°",
        "domain": CASE1,
        "materials": [
            {"rho": 2000.0, "c": 15e3, "phi": 20.0, "polygon": [[0, 0], [45, 0], [45, 5], [32, 5], [22, 10], [0, 10]]},
            {"rho": 1900.0, "c": 4e3, "phi": 28.0, "polygon": [[0, 10], [22, 10], [12, 15], [0, 15]]},
        ],
        "circles": toe_circles((32, 5), 12),
    },
    "bench": {
        "what": "two 6 m benches at 1:1 with a 4 m berm, c = 12 kPa, φ = 25°",
        "domain": [[0, 0], [50, 0], [50, 4], [36, 4], [30, 10], [26, 10], [20, 16], [0, 16]],
        "materials": [{"rho": 2000.0, "c": 12e3, "phi": 25.0}],
        "circles": toe_circles((36, 4), 20),
    },
    "combo": {
        "what": "Case 1's slope with a phreatic line 4 m below the crest to the toe, 30 kPa on 2 ≤ x ≤ 8 m and kh = 0.1",
        "domain": CASE1,
        "materials": [{"rho": 2000.0, "rho_sat": 2100.0, "c": 10e3, "phi": 20.0}],
        "water": [[0, 11], [12, 11], [32, 5], [45, 5]],
        "loads": [{"from": [2.0, 15.0], "to": [8.0, 15.0], "q": 30e3}],
        "kh": 0.1,
        "circles": toe_circles((32, 5), 12),
    },
    "case1_ru": {
        "what": "Case 1's slope with a pore pressure ratio r_u = 0.25 (Bishop & Morgenstern)",
        "domain": CASE1,
        "materials": [{"rho": 2000.0, "c": 10e3, "phi": 20.0}],
        "ru": 0.25,
        "circles": toe_circles((32, 5), 12),
    },
    "tall_lowc": {
        "what": "H = 30 m at 4:3 on a 10 m foundation, c = 5 kPa, φ = 35° (a shallow slide)",
        "domain": [[0, 0], [90, 0], [90, 10], [65, 10], [25, 40], [0, 40]],
        "materials": [{"rho": 2000.0, "c": 5e3, "phi": 35.0}],
        "max_area": 2.0,
        "circles": toe_circles((65, 10), 25),
    },
}


def scene_of(case: dict[str, Any]) -> dict[str, Any]:
    """The pfemkit scene (a dict shaped like a TOML file) of a case, associated flow."""
    first, *regions = case["materials"]
    material = {"law": "mohr-coulomb", "E": 1e8, "nu": 0.3, "psi": first["phi"]}
    material |= {k: first[k] for k in ("rho", "rho_sat", "c", "phi", "c_gradient", "c_datum") if k in first}
    scene: dict[str, Any] = {
        "name": "le_slopes",
        "geometry": {"polygon": case["domain"]},
        "mesh": {"max_area": case.get("max_area", 0.25)},
        "material": material,
        "solver": {"backend": "clarabel"},
        "gravity": {"g": G},
    }
    if regions:
        scene["regions"] = [
            {
                "name": f"layer{i + 1}",
                "polygon": r["polygon"],
                "material": {k: r[k] for k in ("rho", "rho_sat", "c", "phi") if k in r} | {"psi": r["phi"]},
            }
            for i, r in enumerate(regions)
        ]
    if "water" in case:
        scene["water"] = {"phreatic": case["water"]}
    if "ru" in case:
        scene["water"] = {"ru": case["ru"]}
    if "loads" in case:
        scene["loads"] = case["loads"]
    if "kh" in case:
        scene["seismic"] = {"kh": case["kh"]}
    return scene


def pfemkit_fos(case: dict[str, Any], cycles: int, coarsening: float = 8.0) -> dict[str, Any]:
    """The uniform mesh's FOS (`cycles` = 0), or the FOS adapted in `cycles` from a mesh `coarsening`
    times coarser."""
    import pfemkit

    scene = scene_of(case)
    if cycles:
        scene["mesh"] = {"max_area": coarsening * scene["mesh"]["max_area"], "adapt": {"cycles": cycles}}
    t0 = time.perf_counter()
    r = pfemkit.factor_of_safety(scene)
    return {
        "fos": r.fos,
        "bracket": list(r.bracket),
        "solves": r.solves,
        "triangles": r.n_triangles,
        "wall_s": time.perf_counter() - t0,
    }


def xslope_fos(name: str, case: dict[str, Any], method: str, workdir: Path) -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    from shapely.geometry import Polygon
    from xslope.fileio import default_template_path, load_slope_data, save_slope_data_to_xlsx
    from xslope.search import circular_search

    wet = "water" in case
    materials, polygons = [], []
    for i, m in enumerate(case["materials"]):
        materials.append(
            {
                "name": f"m{i}",
                "gamma": m["rho"] * G / 1e3,
                "gamma_sat": m.get("rho_sat", m["rho"]) * G / 1e3 if wet else None,
                "option": "cp" if "c_gradient" in m else "mc",
                "c": m["c"] / 1e3,
                "cp": m.get("c_gradient", 0.0) / 1e3,
                "r_elev": m.get("c_datum", 0.0),
                "phi": m["phi"],
                "u": "piezo" if wet else ("ru" if "ru" in case else "none"),
                "ru": case.get("ru", 0.0),
                "E": 1e5,
                "nu": 0.3,
            }
        )
        polygons.append({"mat_id": i, "polygon": Polygon(m.get("polygon", case["domain"]))})
    sd: dict[str, Any] = {
        "unit_system": "si",
        "gamma_water": G,
        "tcrack_depth": 0.0,
        "tcrack_water": 0.0,
        "k_seismic": case.get("kh", 0.0),
        "k_vertical": 0.0,
        "materials": materials,
        "polygons": polygons,
        "circles": case["circles"],
    }
    if wet:
        sd["piezo_line"] = [tuple(p) for p in case["water"]]
    if "loads" in case:
        sd["dloads"] = [
            [
                {"X": ld["from"][0], "Y": ld["from"][1], "Normal": ld["q"] / 1e3},
                {"X": ld["to"][0], "Y": ld["to"][1], "Normal": ld["q"] / 1e3},
            ]
            for ld in case["loads"]
        ]
        sd["dload_dirs"] = ["normal"] * len(case["loads"])
    workdir.mkdir(parents=True, exist_ok=True)
    dst = workdir / f"{name}.{method}.xlsx"
    dst.unlink(missing_ok=True)
    save_slope_data_to_xlsx(sd, str(dst), template=default_template_path())
    t0 = time.perf_counter()
    cache, converged, _, _ = circular_search(load_slope_data(str(dst)), method, num_slices=40)
    best = cache[0]
    fs = best["FS"] if "FS" in best else best["solver_result"]["FS"]
    return {"fos": float(fs), "converged": bool(converged), "wall_s": time.perf_counter() - t0}


def table(rows: dict[str, dict[str, Any]]) -> str:
    out = [
        "| case | pfemkit uniform: FOS (triangles) | pfemkit adapted: FOS (triangles, solves) "
        "| xslope Bishop | xslope Spencer | adapted vs Bishop | adapted vs Spencer |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        u, a, b, s = (r.get(k) for k in ("pfemkit_uniform", "pfemkit_adapted", "xslope_bishop", "xslope_spencer"))
        cell = [
            f"{u['fos']:.4f} ({u['triangles']:,})" if u else "",
            f"{a['fos']:.4f} ({a['triangles']:,}, {a['solves']})" if a else "",
            f"{b['fos']:.4f}" if b else "",
            f"{s['fos']:.4f}" if s else "",
            f"{100 * (a['fos'] / b['fos'] - 1):+.1f} %" if a and b else "",
            f"{100 * (a['fos'] / s['fos'] - 1):+.1f} %" if a and s else "",
        ]
        out.append(f"| {name} | " + " | ".join(cell) + " |")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated names of CASES")
    ap.add_argument("--codes", default="pfemkit,xslope", help="pfemkit, xslope or both")
    ap.add_argument("--cycles", type=int, default=4, help="adaptivity cycles of pfemkit's second run")
    ap.add_argument("--json", help="write the rows as JSON here")
    ap.add_argument("--workdir", default="le-slopes-out", help="where xslope's input workbooks go")
    ap.add_argument("--merge", nargs="+", help="only print the table of these JSON files' rows together")
    a = ap.parse_args()
    if a.merge:
        rows: dict[str, dict[str, Any]] = {}
        for f in a.merge:
            for name, r in json.loads(Path(f).read_text()).items():
                rows.setdefault(name, {}).update(r)
        print(table({k: rows[k] for k in CASES if k in rows}))
        return
    codes = a.codes.split(",")
    rows = {}
    for name in a.cases.split(","):
        case = CASES[name]
        row: dict[str, Any] = {"what": case["what"]}
        if "pfemkit" in codes:
            row["pfemkit_uniform"] = pfemkit_fos(case, 0)
            row["pfemkit_adapted"] = pfemkit_fos(case, a.cycles)
        if "xslope" in codes:
            for method in ("bishop", "spencer"):
                row[f"xslope_{method}"] = xslope_fos(name, case, method, Path(a.workdir))
        rows[name] = row
        print(name, json.dumps(row), flush=True)
        if a.json:
            Path(a.json).write_text(json.dumps(rows, indent=1))
    print("\n" + table(rows))


if __name__ == "__main__":
    main()
