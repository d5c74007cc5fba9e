"""FOS of the seed's Case 1 slope, dry and with a water table, a crest surcharge and kh = 0.1:
pfemkit (strength reduction) beside an independent limit-equilibrium code, as the FOS of each
case relative to the dry one.

    pip install -e ".[bench]"            # pyslope (Bishop's simplified method, circular surfaces)
    python benchmarks/le_comparison.py [--max-area 0.25] [--json out.json]

The four inputs (examples/case1.toml, H = 10 m at 2:1 on a 5 m foundation, c = 10 kPa, φ = 20°,
γ = 19.62 kN/m³), written once for both codes:

- dry;
- water: a level phreatic line at the toe, y = 5 m (hydrostatic below, no ponding: pyslope takes
  no water above the ground, see below); ρ_sat = ρ, as pyslope has one unit weight per material;
- surcharge: q = 20 kPa on the whole crest, 0 ≤ x ≤ 12 m;
- seismic: kh = 0.1.

pfemkit runs with associated flow (ψ = φ): limit equilibrium has no flow rule, and the associated
strength-reduction FOS is its closest counterpart (Case 1: 1.381 associated, 1.364 with ψ = 0).
pyslope 1.4.0 has no seismic coefficient (its `analyse_dynamic` moves a load, it is not a
pseudo-static analysis), so the seismic row has no LE value from it; see docs/real-slopes.md.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

CASE1 = Path(__file__).resolve().parents[1] / "examples" / "case1.toml"
GAMMA = 2000.0 * 9.81 / 1000.0  # kN/m³
WATER_Y = 5.0
Q = 20000.0  # Pa

CASES = {
    "dry": [],
    "water": [f"water.phreatic=[[0,{WATER_Y}],[45,{WATER_Y}]]"],
    "surcharge": [f"loads=[{{from=[0.0,15.0],to=[12.0,15.0],q={Q}}}]"],
    "seismic kh=0.1": ["seismic.kh=0.1"],
}


def pfemkit_fos(overrides: list[str], max_area: float) -> dict:
    from pfemkit.model import build_model
    from pfemkit.scene import load_scene
    from pfemkit.strength_reduction import factor_of_safety

    loaded = load_scene(CASE1, ["material.psi=20.0", f"mesh.max_area={max_area}"] + overrides)
    model = build_model(loaded)
    t0 = time.perf_counter()
    r = factor_of_safety(model)
    return {"fos": r.fos, "bracket": list(r.bracket), "solves": r.solves, "wall_s": time.perf_counter() - t0,
            "n_triangles": model.mesh.n_triangles}


def pyslope_fos(case: str) -> dict | None:
    from pyslope import Material, Slope, Udl

    s = Slope(height=10.0, angle=None, length=20.0)
    s.update_boundary_options(MIN_EXT_L=12.0, MIN_EXT_H=5.0)  # crest 12 m, foundation 5 m, as examples/case1
    s.set_materials(Material(unit_weight=GAMMA, friction_angle=20, cohesion=10.0, depth_to_bottom=15.0))
    if case == "water":
        s.set_water_table(15.0 - WATER_Y)
        s.update_water_analysis_options(auto=False, H=1)  # hydrostatic head, as pfemkit
    elif case == "surcharge":
        s.set_udls(Udl(magnitude=Q / 1000.0, offset=0.0, length=12.0))
    elif case.startswith("seismic"):
        return None
    s.update_analysis_options(slices=50, iterations=2500, tolerance=0.0005, max_iterations=50)
    t0 = time.perf_counter()
    s.analyse_slope()
    return {"fos": float(s.get_min_FOS()), "wall_s": time.perf_counter() - t0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-area", type=float, default=0.25, help="pfemkit mesh.max_area, m²")
    ap.add_argument("--json", help="write the table as JSON here")
    args = ap.parse_args()
    rows = {}
    for case, overrides in CASES.items():
        rows[case] = {"pfemkit": pfemkit_fos(overrides, args.max_area), "pyslope": pyslope_fos(case)}
        print(case, json.dumps(rows[case]), flush=True)
    dry_p, dry_l = rows["dry"]["pfemkit"]["fos"], rows["dry"]["pyslope"]["fos"]
    print("\n| case | pfemkit FOS | FOS / dry | pyslope FOS | FOS / dry | ratio difference |")
    print("|---|---|---|---|---|---|")
    for case, r in rows.items():
        rp = r["pfemkit"]["fos"] / dry_p
        if r["pyslope"] is None:
            print(f"| {case} | {r['pfemkit']['fos']:.3f} | {rp:.3f} | n/a | n/a | n/a |")
            continue
        rl = r["pyslope"]["fos"] / dry_l
        r["ratio_difference"] = rp / rl - 1
        print(f"| {case} | {r['pfemkit']['fos']:.3f} | {rp:.3f} | {r['pyslope']['fos']:.3f} | {rl:.3f} | "
              f"{100 * (rp / rl - 1):+.1f} % |")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
