"""`pfemkit profile RUN_DIR`: the final ground surface of a run (top of the deformed domain) as a CSV."""

from __future__ import annotations

from pathlib import Path

from pfemkit.app.cli import emit_json, progress
from pfemkit.app.profiles import run_surface, write_profile
from pfemkit.errors import SceneError


def add_arguments(p) -> None:
    p.add_argument(
        "run_dir",
        metavar="RUN_DIR",
        help="a run's output folder (the later of its checkpoint.npz and its last .pvd/.vtu frame is read)",
    )
    p.add_argument("--out", default=None, help="CSV to write (default: RUN_DIR/final_profile.csv)")
    p.add_argument("--json", action="store_true", help="print a JSON summary as the last line of stdout")


def main(args) -> int:
    out = Path(args.out) if args.out else Path(args.run_dir) / "final_profile.csv"
    if out.is_dir():  # checked before the run is read
        raise SceneError(f"--out {out}: is a folder, give a CSV file name", key="--out")
    xy, source = run_surface(args.run_dir)
    try:
        write_profile(out, xy)
    except OSError as exc:
        raise SceneError(f"--out {out}: cannot write there ({exc.strerror or exc})", key="--out") from None
    progress(f"{source}: ground surface of {len(xy)} points, x in [{xy[0, 0]:g}, {xy[-1, 0]:g}] m -> {out}")
    if args.json:
        emit_json(
            {
                "out": str(out),
                "source": str(source),
                "points": len(xy),
                "x_min": float(xy[0, 0]),
                "x_max": float(xy[-1, 0]),
                "y_max": float(xy[:, 1].max()),
            }
        )
    else:
        print(out)
    return 0
