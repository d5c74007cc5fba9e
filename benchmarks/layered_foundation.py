"""Griffiths & Lane (1999) Example 2 type: an undrained slope on a foundation of c_u2 = λ c_u1.

    python benchmarks/layered_foundation.py [--lambdas 0.5,1,1.5,2] [--max-area 0.5] [--out DIR]

Slope H = 10 m at 2:1 on a foundation 10 m deep (examples/layered_weak_foundation.toml),
φ = 0, c_u1 = 0.25 ρgH = 49.05 kPa in the slope and c_u2 = λ c_u1 in the foundation (the
`[[regions]]` entry). Each point is `pfemkit fos` with `--set regions.0.material.c=...`; its
mechanism plot (mechanism.png, the displacement of the collapse mechanism) goes to
OUT/lambda_<λ>/, which shows the deep mechanism through the foundation for λ < 1 and the one
above it for λ ≥ 1.5. Prints a Markdown table and writes OUT/layered_foundation.json.
References from the issue: λ = 1, FE ≈ 1.45 (G&L), Taylor's chart / best Bishop circle ≈ 1.50;
λ ≥ 1.5, ≈ 2.03 (the mechanism stays above the foundation).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import time
from pathlib import Path

from pfemkit.app.cli import main as pfemkit

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "examples" / "layered_weak_foundation.toml"
C_U1 = 0.25 * 2000.0 * 9.81 * 10.0
REFERENCE = {1.0: "FE 1.45, Taylor/Bishop 1.50", 1.5: "2.03", 2.0: "2.03"}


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
        buf = io.StringIO()
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(buf):
            rc = pfemkit(
                [
                    "fos",
                    str(SCENE),
                    "--json",
                    "--out",
                    str(folder),
                    "--set",
                    f"regions.0.material.c={lam * C_U1}",
                    "--set",
                    f"mesh.max_area={a.max_area}",
                ]
            )
        if rc != 0:
            raise SystemExit(f"lambda {lam:g}: pfemkit fos exited {rc}")
        res = json.loads(buf.getvalue().strip().splitlines()[-1])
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
