"""Griffiths & Lane (1999) Example 2 type: an undrained slope on a foundation of c_u2 = λ c_u1.

    python benchmarks/layered_foundation.py [--lambdas 0.5,1,1.5,2] [--max-area 0.5] [--out DIR]

Slope H = 10 m at 2:1 on a foundation 10 m deep (examples/layered_weak_foundation.toml),
φ = 0, c_u1 = 0.25 ρgH = 49.05 kPa in the slope and c_u2 = λ c_u1 in the foundation (the
`[[regions]]` entry). Each point is `pfemkit.factor_of_safety` in this process with
`regions.0.material.c` overridden (what `pfemkit fos --set regions.0.material.c=... --out DIR` does);
its mechanism plot (mechanism.png, the plastic strain of the collapse mechanism), mechanism.vtu and
fos.json go to OUT/lambda_<λ>/, which shows the deep mechanism through the foundation for λ < 1 and the one
above it for λ ≥ 1.5. Prints a Markdown table and writes OUT/layered_foundation.json.
References from the issue: λ = 1, FE ≈ 1.45 (G&L), Taylor's chart / best Bishop circle ≈ 1.50;
λ ≥ 1.5, ≈ 2.03 (the mechanism stays above the foundation).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import meshio
import numpy as np

import pfemkit

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "examples" / "layered_weak_foundation.toml"
C_U1 = 0.25 * 2000.0 * 9.81 * 10.0
REFERENCE = {1.0: "FE 1.45, Taylor/Bishop 1.50", 1.5: "2.03", 2.0: "2.03"}


def progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def write_outputs(result: pfemkit.FactorOfSafety, folder: Path) -> dict:
    """mechanism.png, mechanism.vtu and fos.json in `folder`, as `pfemkit fos --out` writes them."""
    folder.mkdir(parents=True, exist_ok=True)
    summary = {**result.summary(), "out": str(folder)}
    if result.mechanism is not None:
        result.plot(folder / "mechanism.png")
        mesh = result.to_meshio()
        for k, v in mesh.point_data.items():  # (n, 2) vectors as 3-D, for ParaView
            if v.ndim == 2 and v.shape[1] == 2:
                mesh.point_data[k] = np.column_stack([v, np.zeros(len(v))])
        meshio.write(folder / "mechanism.vtu", mesh)
    (folder / "fos.json").write_text(json.dumps(summary, default=str, indent=1))
    return summary


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--lambdas", default="0.5,1,1.5,2")
    p.add_argument("--max-area", type=float, default=0.5)
    p.add_argument("--out", default="layered-foundation")
    a = p.parse_args()
    out = Path(a.out)
    rows = []
    for lam in (float(x) for x in a.lambdas.split(",")):
        folder = out / f"lambda_{lam:g}"
        t0 = time.perf_counter()
        overrides = {"regions.0.material.c": lam * C_U1, "mesh.max_area": a.max_area}
        try:
            result = pfemkit.factor_of_safety(SCENE, overrides, progress=progress)
        except (pfemkit.SceneError, pfemkit.NumericalFailure) as exc:
            raise SystemExit(f"lambda {lam:g}: pfemkit fos failed: {exc}") from None
        res = write_outputs(result, folder)
        rows.append(
            {
                "lambda": lam,
                "fos": res["fos"],
                "bracket": res.get("bracket"),
                "solves": res["solves"],
                "triangles": res["n_triangles"],
                "wall_s": round(time.perf_counter() - t0, 1),
                "reference": REFERENCE.get(lam, ""),
            }
        )
        print(f"lambda {lam:g}: FOS {res['fos']:.3f}", flush=True)
    out.mkdir(parents=True, exist_ok=True)
    (out / "layered_foundation.json").write_text(json.dumps({"max_area": a.max_area, "rows": rows}, indent=1))
    print(f"\n| λ | c_u2 (kPa) | pfemkit FOS (max_area {a.max_area:g}) | solves | reference |\n|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['lambda']:g} | {r['lambda'] * C_U1 / 1e3:.2f} | {r['fos']:.3f} | {r['solves']} | {r['reference']} |"
        )


if __name__ == "__main__":
    main()
