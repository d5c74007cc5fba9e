"""Associated FOS searches with and without `strength_reduction.coarse_start`, side by side in one run.

    python benchmarks/coarse_start.py [--out DIR] [--repeat 2] [--only case1,water_table,...]

For each scene (associated flow: ψ = φ), the search as shipped (coarse_start = 16: a search on a
mesh of 16 × max_area first, whose FOS less 2.5 % is the first trial) and without it
(coarse_start = 0), alternating, `--repeat` times. Prints one row per search: triangles, FOS,
bracket, limit analyses on the scene's mesh and in all, seconds (`wall_s`: the whole search, the
coarse one included), and the median ratio of seconds per scene; writes coarse_start.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import pfemkit

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "examples"
# (name, scene, overrides): associated flow everywhere (ψ = φ; the layered scene is φ = ψ = 0)
SCENES = [
    ("case1", EX / "case1.toml", ["material.psi=20"]),
    ("case1_0.125", EX / "case1.toml", ["material.psi=20", "mesh.max_area=0.125"]),
    ("water_table", EX / "water_table.toml", ["material.psi=20"]),
    ("surcharge_seismic", EX / "surcharge_seismic.toml", ["material.psi=20"]),
    ("layered_weak", EX / "layered_weak_foundation.toml", []),
    ("layered_strong", EX / "layered_weak_foundation.toml", ["regions.0.material.c=49050"]),
]


def search(scene: Path, overrides: list[str], factor: float) -> dict:
    fos = pfemkit.factor_of_safety(scene, [*overrides, f"strength_reduction.coarse_start={factor:g}"])
    s = fos.summary()
    coarse = s.get("coarse_start")
    return {
        "coarse_start": factor,
        "n_triangles": s["n_triangles"],
        "fos": s["fos"],
        "bracket": s["bracket"],
        "fine_solves": len(s["trials"]),
        "solves": s["solves"],
        "wall_s": s["wall_s"],
        "coarse": coarse,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("bench-coarse-start"))
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--only", default="", help="comma-separated scene names")
    a = ap.parse_args()
    only = {n for n in a.only.split(",") if n}
    rows: list[dict] = []
    print("| scene | coarse_start | triangles | FOS | bracket | limit analyses (scene's mesh / all) | s |")
    print("|---|---|---|---|---|---|---|")
    for name, scene, overrides in SCENES:
        if only and name not in only:
            continue
        for _ in range(a.repeat):
            for factor in (0.0, 16.0):
                r = {"scene": name, **search(scene, overrides, factor)}
                rows.append(r)
                lo, hi = r["bracket"]
                print(
                    f"| {name} | {factor:g} | {r['n_triangles']} | {r['fos']:.4f} | [{lo:.4f}, {hi:.4f}] | "
                    f"{r['fine_solves']} / {r['solves']} | {r['wall_s']:.2f} |",
                    flush=True,
                )
    ratios = {}
    for name in dict.fromkeys(r["scene"] for r in rows):
        off = statistics.median(r["wall_s"] for r in rows if r["scene"] == name and r["coarse_start"] == 0)
        on = statistics.median(r["wall_s"] for r in rows if r["scene"] == name and r["coarse_start"] > 1)
        ratios[name] = round(off / on, 2)
        print(f"{name}: {off:.2f} s without, {on:.2f} s with: {ratios[name]}x")
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "coarse_start.json").write_text(json.dumps({"rows": rows, "ratios": ratios}, indent=1))


if __name__ == "__main__":
    main()
