"""Write the SYNTHETIC profiles of this example: initial.csv, observed.csv, slip_surface.csv.

    python examples/ca_mengoni_synthetic/make_profiles.py [--out DIR] [--plot]

NOT the Cà Mengoni survey (Berti et al. 2017; not public). A made-up cross-section in the manner
of the seed's §4 (Figs. 8, 9): a 1 km section with a ~120 m high slope (mean ~18°, 21° between
x = 300 and 560 m, steepest ~28° at x = 420 m), crest to the left, valley floor to the right, and
a shallow slide on it.
Deterministic: smooth closed-form curves sampled every DX m, no random numbers.

- initial:  a monotone cubic (PCHIP) through the control points CONTROL.
- slip surface: the initial ground lowered by d(x) = SLIP_DEPTH · sin(π s)^0.8 between the
  scarp X_SCARP and the toe X_TOE (s = 0 → 1 along it): shallow (depth/length ≈ 0.08).
- observed deposit: the initial ground minus a depletion sin² bump (DEPLETION_DEPTH deep, on
  [X_SCARP, X_DEPL_END], always above the slip surface) plus an accumulation sin² bump on
  [X_ACC_START, X_ACC_END] (past the slip toe, onto the foot and the valley floor) whose area is
  BULKING × the depleted area (loosened rock takes more room).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.interpolate import PchipInterpolator

DX = 10.0  # m, sampling of every profile (coarse enough that coarse test meshes stay small)
# (x, y) control points of the ground before the slide, m
CONTROL = [
    (0, 262),
    (150, 256),
    (250, 245),
    (300, 232),
    (380, 200),
    (480, 152),
    (560, 130),
    (640, 122),
    (760, 117),
    (1000, 112),
]
X_SCARP, X_TOE, SLIP_DEPTH = 330.0, 640.0, 24.0
X_DEPL_END, DEPLETION_DEPTH = 520.0, 13.0
X_ACC_START, X_ACC_END, BULKING = 480.0, 780.0, 1.05


def bump(x: np.ndarray, a: float, b: float, power: float = 2.0) -> np.ndarray:
    """sin(π s)^power on [a, b] (s = (x − a)/(b − a)), 0 outside: 0 → 1 → 0, smooth at the ends."""
    s = np.clip((x - a) / (b - a), 0.0, 1.0)
    return np.sin(np.pi * s) ** power


def profiles() -> dict[str, np.ndarray]:
    cx, cy = np.array(CONTROL, dtype=float).T
    x = np.arange(cx[0], cx[-1] + DX / 2, DX)
    y0 = PchipInterpolator(cx, cy)(x)
    depth = SLIP_DEPTH * bump(x, X_SCARP, X_TOE, 0.8)
    on_slip = (x >= X_SCARP) & (x <= X_TOE)
    depletion = DEPLETION_DEPTH * bump(x, X_SCARP, X_DEPL_END)
    accumulation = bump(x, X_ACC_START, X_ACC_END)
    # trapezoid areas on the common sampling: the deposit holds BULKING × the removed area
    area = lambda f: float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(x)))  # noqa: E731
    accumulation *= BULKING * area(depletion) / area(accumulation)
    y_obs = y0 - depletion + accumulation
    assert np.all(y0 - depletion >= y0 - depth - 1e-9), "depletion must stay above the slip surface"
    return {
        "initial": np.column_stack([x, y0]),
        "observed": np.column_stack([x, y_obs]),
        "slip_surface": np.column_stack([x[on_slip], (y0 - depth)[on_slip]]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent))
    ap.add_argument("--plot", action="store_true", help="also write DIR/profiles.png")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    curves = profiles()
    for name, xy in curves.items():
        path = out / f"{name}.csv"
        with open(path, "w") as fh:
            fh.write("x,y\n")
            fh.writelines(f"{px:.2f},{py:.3f}\n" for px, py in xy)
        print(
            f"{path}: {len(xy)} points, x {xy[0, 0]:g}..{xy[-1, 0]:g} m, y {xy[:, 1].min():.1f}..{xy[:, 1].max():.1f} m"
        )
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from pfemkit.app.profiles import plot_profiles

        fig, ax = plt.subplots(figsize=(9, 3.2))
        plot_profiles(ax, curves)
        ax.set(xlabel="x (m)", ylabel="y (m)", title="SYNTHETIC Cà Mengoni-like section (not survey data)")
        ax.set_aspect("equal")
        fig.tight_layout()
        fig.savefig(out / "profiles.png", dpi=120)
        print(out / "profiles.png")


if __name__ == "__main__":
    main()
