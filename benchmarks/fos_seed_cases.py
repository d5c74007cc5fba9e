"""Factor of safety of the seed's Cases 1 and 2: mesh refinement, flow rule and yield criterion.

    python benchmarks/fos_seed_cases.py [--quick] [--out DIR]

For each case and mesh size it runs the strength-reduction search with Mohr–Coulomb
(ψ = 0 as in the seed, and associated ψ = φ) and Drucker–Prager matched in plane strain,
and reports FOS, bracket, solves, wall time and time per solve. Writes DIR/fos_seed_cases.csv
and a Markdown table DIR/fos_seed_cases.md. Published: Case 1 1.40 (Griffiths & Lane 1999),
seed PFEM 1.38; Case 2 1.94 (Peng et al. 2015), seed PFEM 1.953.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

from pfemkit.app.build import build_model
from pfemkit.app.scene import load_scene
from pfemkit.engine.strength_reduction import factor_of_safety

ROOT = Path(__file__).resolve().parents[1]
CASES = {
    "case1": (ROOT / "examples" / "case1.toml", [0.5, 0.25, 0.125], 20.0),
    "case2": (ROOT / "examples" / "case2.toml", [0.32, 0.16, 0.08], 30.0),
}
VARIANTS = {
    "MC psi=0": [],
    "MC associated": ["material.psi={phi}"],
    "DP psi=0 (plane-strain match)": ["material.law=drucker-prager"],
    "DP associated (plane-strain match)": ["material.law=drucker-prager", "material.psi={phi}"],
}


def run(case: str, max_area: float, variant: str) -> dict:
    path, _, phi = CASES[case]
    overrides = [f"mesh.max_area={max_area}"] + [o.format(phi=phi) for o in VARIANTS[variant]]
    t0 = time.perf_counter()
    model = build_model(load_scene(path, overrides))
    setup = time.perf_counter() - t0
    res = factor_of_safety(model)
    return {
        "case": case,
        "variant": variant,
        "max_area": max_area,
        "n_triangles": model.mesh.n_triangles,
        "fos": round(res.fos, 5),
        "bracket_lo": round(res.bracket[0], 5),
        "bracket_hi": round(res.bracket[1], 5),
        "solves": res.solves,
        "wall_s": round(res.wall_s + setup, 2),
        "s_per_solve": round(res.wall_s / max(res.solves, 1), 3),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="only the contract mesh sizes and MC")
    ap.add_argument("--out", default="benchmark-results")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for case, (_, sizes, _) in CASES.items():
        for variant in VARIANTS:
            if args.quick and not variant.startswith("MC"):
                continue
            for size in sizes if not args.quick else sizes[1:2]:
                if variant != "MC psi=0" and size != sizes[1] and variant != "MC associated":
                    continue  # refinement tables for MC; DP at the contract size
                row = run(case, size, variant)
                print(row, flush=True)
                rows.append(row)
    with open(out / "fos_seed_cases.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = ["| case | variant | max_area | triangles | FOS | bracket | solves | wall s | s/solve |", "|" + "---|" * 9]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['variant']} | {r['max_area']} | {r['n_triangles']} | {r['fos']:.4f} | "
            f"[{r['bracket_lo']:.4f}, {r['bracket_hi']:.4f}] | {r['solves']} | {r['wall_s']} | {r['s_per_solve']} |"
        )
    (out / "fos_seed_cases.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
