"""`pfemkit sweep SCENE --grid KEY=VALUES ...`: a scene over a cartesian grid of parameters.

Each point runs `pfemkit run` (or `fos`) in `OUT/points/<id>/`; `OUT/sweep.csv` has one row per
point, `OUT/heatmap_*.png` maps the results over the first two grid keys. Points run on a local
process pool (`--workers`) or on a Dask cluster (`--scheduler tcp://HOST:PORT`; give its
workers `--nthreads 1`, since a worker process runs one point at a time). A rerun skips the
points already finished with the same settings; failed points are retried.
"""

from __future__ import annotations

from pfemkit.app import output_folder
from pfemkit.app.cli import emit_json, progress
from pfemkit.app.sweep import parse_grid, sweep
from pfemkit.errors import SceneError


def add_arguments(p) -> None:
    p.add_argument("scene", help="scene TOML file")
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...|KEY=START:STOP:STEP",
        help="a grid axis: TOML values, or a range with STOP included (repeat for more axes)",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scene key at every point (value parsed as TOML)",
    )
    p.add_argument("--workers", type=int, default=2, help="local worker processes (default 2; 1 runs in this process)")
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on a Dask distributed cluster at this address instead of local processes",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="sweep folder (points/, sweep.csv, heatmaps)")
    p.add_argument("--command", choices=("run", "fos"), default="run", help="what runs at each point (default run)")
    p.add_argument("--no-plots", action="store_true", help="write no heatmaps")
    p.add_argument("--json", action="store_true", help="print a JSON summary as the last line of stdout")


def main(args) -> int:
    if args.workers < 1:
        raise SceneError(f"--workers must be at least 1 (got {args.workers})", key="--workers")
    grids = [parse_grid(g) for g in args.grid]
    n = 1
    for _, v in grids:
        n *= len(v)
    where = f"Dask scheduler {args.scheduler}" if args.scheduler else f"{args.workers} local worker(s)"
    progress(
        f"sweep of {args.scene}: {n} points ({' x '.join(f'{k}[{len(v)}]' for k, v in grids)}), "
        f"'{args.command}' on {where}"
    )
    folder = output_folder.prepare(args.out)
    with output_folder.FolderLock(folder):
        res = sweep(
            args.scene,
            grids,
            args.out,
            overrides=args.overrides,
            command=args.command,
            workers=args.workers,
            scheduler=args.scheduler,
            plots=not args.no_plots,
        )
    progress(
        f"{res.points} points: {res.ran} ran, {res.skipped} skipped, {res.failed} failed, "
        f"{res.wall_s:.1f} s -> {res.out}/sweep.csv"
    )
    for r in res.rows:
        if r["status"] != "done":
            progress(f"  failed {r['point']}: {r.get('error', '')}")
    if args.json:
        emit_json(res.summary())
    else:
        print(f"points {res.points} ran {res.ran} skipped {res.skipped} failed {res.failed} out {res.out}")
    if res.points and res.failed == res.points:
        first = next(r for r in res.rows if r["status"] != "done")
        progress(f"numerical failure: every point failed (the first: {first['point']}: {first.get('error', '')})")
        return 3
    return 0
