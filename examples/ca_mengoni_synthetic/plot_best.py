"""Best fits of a sweep by the misfit index (the seed's Fig. 15): the N smallest MI.

    python examples/ca_mengoni_synthetic/plot_best.py SWEEP_DIR [--scene dynamic.toml] [--n 4] [--out FILE]

Reads SWEEP_DIR/sweep.csv (from `pfemkit sweep dynamic.toml ...`), prints the points sorted by
`mi` (smallest first) and draws, one panel each, the final ground surface of the N best points
(SWEEP_DIR/points/<id>/final_profile.csv, written by the sweep) over the scene's initial and
observed profiles and slip surface. Default FILE: SWEEP_DIR/best_fit.png.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from pfemkit.app.profiles import plot_profiles, read_profile, scene_profiles  # noqa: E402
from pfemkit.app.scene import load_scene  # noqa: E402

HERE = Path(__file__).resolve().parent


def ranked(sweep_dir: Path) -> list[dict]:
    with open(sweep_dir / "sweep.csv", newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["status"] == "done" and r.get("mi")]
    return sorted(rows, key=lambda r: float(r["mi"]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep_dir", type=Path)
    ap.add_argument("--scene", type=Path, default=HERE / "dynamic.toml")
    ap.add_argument("--n", type=int, default=4)
    ap.add_argument("--out", type=Path)
    a = ap.parse_args()
    rows = ranked(a.sweep_dir)
    if not rows:
        raise SystemExit(f"{a.sweep_dir / 'sweep.csv'}: no finished point with an mi value")
    keys = [k for k in rows[0] if k.startswith(("reduction.", "material.", "weakening."))]
    print(",".join(["rank", *keys, "mi", "max_displacement", "steps"]))
    for i, r in enumerate(rows, 1):
        print(
            ",".join(
                [
                    str(i),
                    *(r[k] for k in keys),
                    f"{float(r['mi']):.4f}",
                    f"{float(r['max_displacement']):.1f}",
                    r["steps"],
                ]
            )
        )
    best = rows[: a.n]
    scene = scene_profiles(load_scene(a.scene))
    fig, axes = plt.subplots(len(best), 1, figsize=(9, 2.6 * len(best)), sharex=True, squeeze=False)
    for ax, r in zip(axes[:, 0], best):
        final = read_profile(a.sweep_dir / "points" / r["point"] / "final_profile.csv")
        plot_profiles(ax, scene, legend=False)
        ax.plot(final[:, 0], final[:, 1], color="tab:green", lw=1.2, label="numerical deposit")
        ax.set_title(
            ", ".join(f"{k.split('.')[-1].upper()} = {r[k]}" for k in keys) + f": MI = {float(r['mi']):.3f}", fontsize=9
        )
        ax.set_ylabel("y (m)")
        ax.set_aspect("equal", adjustable="datalim")
    axes[0, 0].legend(loc="lower left", fontsize=7)
    axes[-1, 0].set_xlabel("x (m)")
    fig.tight_layout()
    out = a.out or a.sweep_dir / "best_fit.png"
    fig.savefig(out, dpi=110)
    print(out)


if __name__ == "__main__":
    main()
