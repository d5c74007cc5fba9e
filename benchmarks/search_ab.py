"""FOS searches as shipped and with one or more settings changed, side by side, alternating, in one run.

    python benchmarks/search_ab.py [--against KEY=VALUE ...] [--out DIR] [--repeat 2] [--only case1,...]

For each scene, the search as shipped and with `--against` (default `strength_reduction.coarse_start=0`:
without the coarse start of associated searches), alternating, `--repeat` times. Prints one row per
search: triangles, FOS, bracket, trials on the scene's mesh, solves in all (a coarse search and
re-solved screened limit analyses included), seconds (`wall_s`: the whole search), and the median
ratio of seconds per scene; writes search_ab.json. The default scenes are associated (ψ = φ); the
non-associated ones (`*_psi0`) run when named in --only.

    python benchmarks/search_ab.py --repeat 2                                 # the coarse start
    python benchmarks/search_ab.py --against solver.verdict_tol=1e-6 --only case1,gl_psi0,...
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import pfemkit

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "examples"
# (name, scene, overrides): associated flow (ψ = φ; the layered scene is φ = ψ = 0), then ψ = 0
SCENES = [
    ("case1", EX / "case1.toml", ["material.psi=20"]),
    ("case1_0.125", EX / "case1.toml", ["material.psi=20", "mesh.max_area=0.125"]),
    ("water_table", EX / "water_table.toml", ["material.psi=20"]),
    ("surcharge_seismic", EX / "surcharge_seismic.toml", ["material.psi=20"]),
    ("layered_weak", EX / "layered_weak_foundation.toml", []),
    ("layered_strong", EX / "layered_weak_foundation.toml", ["regions.0.material.c=49050"]),
    ("gl_psi0", EX / "case1.toml", ["mesh.max_area=2"]),
    ("case1_psi0", EX / "case1.toml", []),
    ("case2_psi0", EX / "case2.toml", []),
]


def search(scene: Path, overrides: list[str]) -> dict:
    fos = pfemkit.factor_of_safety(scene, overrides)
    s = fos.summary()
    return {
        "n_triangles": s["n_triangles"],
        "fos": s["fos"],
        "bracket": s["bracket"],
        "trials": len(s["trials"]),
        "solves": s["solves"],
        "wall_s": s["wall_s"],
        "coarse": s.get("coarse_start"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--against", nargs="+", default=["strength_reduction.coarse_start=0"], metavar="KEY=VALUE")
    ap.add_argument("--out", type=Path, default=Path("bench-search-ab"))
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--only", default="", help="comma-separated scene names")
    a = ap.parse_args()
    only = [n for n in a.only.split(",") if n]
    chosen = [s for s in SCENES if s[0] in only] if only else [s for s in SCENES if not s[0].endswith("_psi0")]
    variants = {"as shipped": [], " ".join(a.against): list(a.against)}
    rows: list[dict] = []
    print("| scene | settings | triangles | FOS | bracket | trials / solves | s |")
    print("|---|---|---|---|---|---|---|")
    for name, scene, overrides in chosen:
        for _ in range(a.repeat):
            for label, changed in reversed(variants.items()):  # the changed one first, as shipped second
                r = {"scene": name, "settings": label, **search(scene, [*overrides, *changed])}
                rows.append(r)
                lo, hi = r["bracket"]
                print(
                    f"| {name} | {label} | {r['n_triangles']} | {r['fos']:.4f} | [{lo:.4f}, {hi:.4f}] | "
                    f"{r['trials']} / {r['solves']} | {r['wall_s']:.2f} |",
                    flush=True,
                )
    ratios = {}
    changed_label = " ".join(a.against)
    for name in dict.fromkeys(r["scene"] for r in rows):
        off = statistics.median(r["wall_s"] for r in rows if r["scene"] == name and r["settings"] == changed_label)
        on = statistics.median(r["wall_s"] for r in rows if r["scene"] == name and r["settings"] == "as shipped")
        ratios[name] = round(off / on, 2)
        print(f"{name}: {off:.2f} s with {changed_label}, {on:.2f} s as shipped: {ratios[name]}x")
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "search_ab.json").write_text(json.dumps({"against": a.against, "rows": rows, "ratios": ratios}, indent=1))


if __name__ == "__main__":
    main()
