"""Parameter sweeps: a scene run (or its FOS) at every point of a cartesian grid of scene keys.

Each point runs in its own folder `OUT/points/<id>/` (id: the point's `key=value` pairs, so a
rerun with a grown grid finds the points it already has) through the command's own entry, on a
local process pool or on a Dask distributed cluster. A finished point leaves `result.json`
(written atomically, with the point's full specification: command, scene file and its hash,
overrides); a rerun skips a point whose `result.json` matches its specification. A failed point leaves `error.json` and is tried again
on a rerun; it never stops the others. `OUT/sweep.csv` collects one row per point.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import os
import re
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pfemkit.app.scene import apply_overrides, parse_value, read_scene_data
from pfemkit.errors import NumericalFailure, SceneError

COMMAND_FIGURES = {  # columns taken from each command's JSON summary
    "run": (
        "max_displacement",
        "mean_displacement",
        "stopped",
        "steps",
        "t",
        "n_triangles",
        "area_initial",
        "area_final",
        "wall_s",
    ),
    "fos": ("fos", "found", "solves", "n_triangles", "wall_s"),
}

# --------------------------------------------------------------------------- the grid


def _clean_float(v: float) -> float:
    """start + i·step without the binary noise (0.30000000000000004 -> 0.3)."""
    return float(f"{v:.12g}")


def parse_grid(item: str) -> tuple[str, list]:
    """`KEY=V1,V2,...` (TOML values) or `KEY=START:STOP:STEP` (STOP included) -> (key, values)."""
    key, sep, spec = item.partition("=")
    key = key.strip()
    if not sep or not key or not all(key.split(".")) or not spec.strip():
        raise SceneError(f"--grid {item!r}: expected KEY=V1,V2,... or KEY=START:STOP:STEP", key="--grid")
    spec = spec.strip()
    if re.fullmatch(r"[^,\[\]{}\"']*:[^,\[\]{}\"']*:[^,\[\]{}\"']*", spec):
        try:
            start, stop, step = (float(s) for s in spec.split(":"))
        except ValueError:
            raise SceneError(f"--grid {item!r}: START:STOP:STEP must be numbers", key="--grid") from None
        if not (step > 0 and stop >= start and all(map(math.isfinite, (start, stop, step)))):
            raise SceneError(f"--grid {item!r}: need STEP > 0 and STOP >= START", key="--grid")
        n = int(math.floor((stop - start) / step + 1e-9)) + 1
        if n > 100_000:
            raise SceneError(f"--grid {item!r}: {n} values is too many", key="--grid")
        values = [_clean_float(start + i * step) for i in range(n)]
    else:
        values = [parse_value(v.strip()) for v in _split_values(spec)]
    if len(set(map(_fmt, values))) != len(values):
        raise SceneError(f"--grid {item!r}: repeated value", key="--grid")
    return key, values


def _split_values(spec: str) -> list[str]:
    """Split on commas outside brackets and quotes (a value may be a TOML array or string)."""
    out, depth, quote, cur = [], 0, None, ""
    for ch in spec:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append(cur)
            cur = ""
            continue
        cur += ch
    out.append(cur)
    if any(not v.strip() for v in out):
        raise SceneError(f"--grid value list {spec!r} has an empty value", key="--grid")
    return out


def _fmt(v) -> str:
    """A value as it appears in a point id and in --set (TOML)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)  # shortest round-trip form, read back as the same float
    return json.dumps(v) if isinstance(v, (str, list, dict)) else str(v)


def point_id(values: dict) -> str:
    """A folder name from the point's key=value pairs (stable when the grid grows)."""
    text = "_".join(f"{k}={_fmt(v)}" for k, v in values.items())
    safe = re.sub(r"[^A-Za-z0-9.=+\-_]", "-", text)
    if len(safe) > 120:  # long ids: a readable head and a hash of the whole
        import hashlib

        safe = safe[:100] + "-" + hashlib.sha1(text.encode()).hexdigest()[:12]
    return safe


@dataclass
class Point:
    id: str
    values: dict  # dotted key -> value
    spec: dict = field(default_factory=dict)  # everything run_point needs (picklable)


def grid_points(grids: list[tuple[str, list]]) -> list[Point]:
    keys = [k for k, _ in grids]
    if len(set(keys)) != len(keys):
        raise SceneError("--grid: the same key is given twice", key="--grid")
    points = [
        Point(point_id(dict(zip(keys, combo))), dict(zip(keys, combo)))
        for combo in itertools.product(*(v for _, v in grids))
    ]
    if len({p.id for p in points}) != len(points):  # values that differ only in characters a folder name drops
        raise SceneError(
            "--grid: two points map to the same folder name; use values that differ in letters or digits", key="--grid"
        )
    return points


# --------------------------------------------------------------------------- one point


def _atomic_json(path: Path, obj: dict) -> None:
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps(obj, indent=1, default=str))
    os.replace(tmp, path)


def _point_mi(loaded, final) -> float | None:
    """MI of the run's final ground surface `final` against [profiles] observed (initial: [profiles]
    initial, else the top of the scene's geometry); None when the scene has no observed profile."""
    from pfemkit.app.misfit import misfit_index
    from pfemkit.app.profiles import polygon_top, scene_profiles

    if loaded.scene.profiles.observed is None:
        return None
    profiles = scene_profiles(loaded)
    initial = profiles.get("initial")
    if initial is None:
        initial = polygon_top(loaded.scene.geometry.vertices())
    return misfit_index(initial, profiles["observed"], final).mi


def _run_command(spec: dict, point_dir: Path, log, search_workers: int | None) -> dict:
    """The point's command through the Python API, in this process; its summary figures."""
    from pfemkit.app import api
    from pfemkit.app.commands.fos import write_outputs
    from pfemkit.app.profiles import ground_surface, write_profile

    overrides = list(spec["overrides"])
    if search_workers is not None:  # points already run side by side: no threads of their own (same FOS)
        overrides.append(f"strength_reduction.workers={search_workers}")
    loaded = api.load_scene(spec["scene"], overrides)
    if spec["command"] == "fos":
        result = api.factor_of_safety(loaded, progress=log)
        write_outputs(result, point_dir, loaded.scene)
        return result.summary()
    run = api.run(loaded, out=point_dir, progress=log)
    mesh = run.state.mesh
    final = ground_surface(mesh.nodes[: mesh.n_corners], mesh.corner_triangles)
    mi = _point_mi(loaded, final)
    if mi is not None:
        write_profile(point_dir / "final_profile.csv", final)
    return {**run.summary, "mi": mi}


def run_point(spec: dict, search_workers: int | None = None) -> dict:
    """Run one grid point (a top-level function, so process pools and Dask can ship it);
    `search_workers`: the point's `strength_reduction.workers`, where points run side by side."""
    point_dir = Path(spec["dir"])
    point_dir.mkdir(parents=True, exist_ok=True)
    (point_dir / "error.json").unlink(missing_ok=True)
    t0 = time.perf_counter()
    row: dict[str, Any] = {"status": "done", "error": ""}
    with open(point_dir / "log.txt", "w") as fh:
        fh.write(
            f"$ pfemkit {spec['command']} {spec['scene']} "
            + " ".join(f"--set {o}" for o in spec["overrides"])
            + f" --out {point_dir}\n"
        )

        def log(msg: str) -> None:
            fh.write(msg + "\n")
            fh.flush()

        try:
            summary = _run_command(spec, point_dir, log, search_workers)
            row.update({k: summary.get(k) for k in COMMAND_FIGURES[spec["command"]]})
            if spec["command"] == "run":
                row["mi"] = summary.get("mi")
        except (SceneError, NumericalFailure) as exc:
            log(f"error: {exc}")
            row = {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}
        except Exception as exc:  # a failed point must not stop the sweep
            log(traceback.format_exc())
            row = {
                "status": "failed",
                "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(limit=8),
            }
    row["point_wall_s"] = round(time.perf_counter() - t0, 3)
    record = {"spec": spec, "row": row}
    if row["status"] == "done":
        _atomic_json(point_dir / "result.json", record)
    else:
        _atomic_json(point_dir / "error.json", record)
    return record


def finished(spec: dict) -> dict | None:
    """The stored record of a point finished with this same specification, else None."""
    path = Path(spec["dir"]) / "result.json"
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None

    def same(a):  # the folder may have moved; everything else must match
        return {k: v for k, v in (a or {}).items() if k != "dir"} == {k: v for k, v in spec.items() if k != "dir"}

    return record if same(record.get("spec")) and record.get("row", {}).get("status") == "done" else None


# --------------------------------------------------------------------------- the sweep


@dataclass
class SweepResult:
    points: int
    ran: int
    skipped: int
    failed: int
    out: str
    rows: list[dict]
    keys: list[str]
    wall_s: float

    def summary(self) -> dict:
        return {
            "points": self.points,
            "ran": self.ran,
            "skipped": self.skipped,
            "failed": self.failed,
            "out": self.out,
            "wall_s": round(self.wall_s, 3),
        }


def _executor(workers: int, scheduler: str | None):
    """(submit, as_completed, close) of a Dask client, a process pool, or in-process calls."""
    if scheduler:
        try:
            from distributed import Client, as_completed
        except ImportError:
            raise SceneError(
                "--scheduler needs Dask distributed (pip install 'pfemkit[dask]')", key="--scheduler"
            ) from None
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise SceneError(f"--scheduler {scheduler}: cannot connect ({exc})", key="--scheduler") from None
        return (lambda spec: client.submit(run_point, spec, 1, pure=False)), as_completed, client.close
    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor
        from concurrent.futures import as_completed as futures_completed

        pool = ProcessPoolExecutor(max_workers=workers)
        return (
            (lambda spec: pool.submit(run_point, spec, 1)),
            futures_completed,
            (lambda: pool.shutdown(cancel_futures=True)),
        )

    class _Later:  # serial: run when the result is asked for (in order), like a future
        def __init__(self, spec):
            self._spec = spec

        def result(self):
            return run_point(self._spec)

    return _Later, (lambda fs: iter(fs)), (lambda: None)


def validate_points(scene: str, points: list[Point], command: str) -> None:
    """Every point's scene validated (files it names read, plugins resolved) before the first one runs,
    so that a missing observed profile stops the sweep at once instead of failing every point at its
    end, and again on every rerun.

    An error in a key the grid sets is that point's own failure (recorded when it runs, the others
    go on); any other is an error of the scene or the --set values and stops the sweep (exit 2)."""
    from pfemkit.app.scene import load_data
    from pfemkit.plugin.registry import KINDS

    data = read_scene_data(scene)
    kinds = KINDS if command == "run" else ("material", "solver")
    for p in points:
        try:
            load_data(data, scene, Path(scene).parent, p.spec["overrides"], kinds)
        except SceneError as exc:
            if exc.key in p.values:
                continue
            exc.message = f"point {p.id}: {exc.message}"
            exc.file = scene
            raise


def sweep(
    scene: str | os.PathLike[str],
    grids: list[tuple[str, list]],
    out: str | os.PathLike[str],
    overrides: list[str] | None = None,
    command: str = "run",
    workers: int = 2,
    scheduler: str | None = None,
    progress: bool = True,
    plots: bool = True,
) -> SweepResult:
    """Run `command` at every grid point; see the module docstring."""
    from tqdm import tqdm

    t0 = time.perf_counter()
    if command not in COMMAND_FIGURES:
        raise SceneError(f"--command {command!r}: expected one of {', '.join(COMMAND_FIGURES)}", key="--command")
    if not grids:
        raise SceneError("give at least one --grid KEY=VALUES", key="--grid")
    scene = str(Path(scene).resolve())
    overrides = list(overrides or [])
    apply_overrides(read_scene_data(scene), overrides)  # a missing file or a bad --set stops here (exit 2)
    import hashlib

    scene_hash = hashlib.sha1(Path(scene).read_bytes()).hexdigest()  # an edited scene file reruns its points
    out = Path(out).resolve()
    (out / "points").mkdir(parents=True, exist_ok=True)
    points = grid_points(grids)
    keys = [k for k, _ in grids]
    for p in points:
        p.spec = {
            "command": command,
            "scene": scene,
            "scene_sha1": scene_hash,
            "dir": str(out / "points" / p.id),
            "overrides": overrides + [f"{k}={_fmt(v)}" for k, v in p.values.items()],
        }
    validate_points(scene, points, command)
    records: dict[str, dict] = {}
    todo = []
    for p in points:
        rec = finished(p.spec)
        if rec is not None:
            records[p.id] = rec
        else:
            todo.append(p)
    skipped = len(points) - len(todo)
    bar = tqdm(
        total=len(points),
        initial=skipped,
        unit="point",
        file=sys.stderr,
        disable=None if progress else True,
        desc="sweep",
        dynamic_ncols=True,
    )
    if todo:
        submit, as_completed, close = _executor(workers, scheduler)
        try:
            futures = {submit(p.spec): p for p in todo}
            for fut in as_completed(list(futures)):
                p = futures[fut]
                try:
                    records[p.id] = fut.result()
                except Exception as exc:  # the worker itself died (not a failed point)
                    records[p.id] = {
                        "spec": p.spec,
                        "row": {"status": "failed", "error": f"{type(exc).__name__}: {exc}"},
                    }
                failed_now = sum(records[q.id]["row"]["status"] != "done" for q in todo if q.id in records)
                bar.set_postfix(failed=failed_now)
                bar.update(1)
        finally:
            close()
    bar.close()
    rows = []
    for p in points:
        row = {"point": p.id, **{k: p.values[k] for k in keys}}
        row.update({k: v for k, v in records[p.id]["row"].items() if k != "traceback"})
        rows.append(row)
    write_csv(out / "sweep.csv", rows, keys, command)
    if plots:
        heatmaps(out, rows, keys, command)
    failed = sum(r["status"] != "done" for r in rows)
    return SweepResult(
        points=len(points),
        ran=len(todo),
        skipped=skipped,
        failed=failed,
        out=str(out),
        rows=rows,
        keys=keys,
        wall_s=time.perf_counter() - t0,
    )


def write_csv(path: Path, rows: list[dict], keys: list[str], command: str) -> Path:
    figures = list(COMMAND_FIGURES[command]) + (["mi"] if command == "run" else [])
    columns = ["point", *keys, *figures, "status", "error", "point_wall_s"]

    def cell(v):
        if v is None:
            return ""
        if isinstance(v, float) and not math.isfinite(v):
            return ""
        return json.dumps(v) if isinstance(v, (list, dict)) else v

    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({c: cell(r.get(c)) for c in columns})
    os.replace(tmp, path)
    return path


# --------------------------------------------------------------------------- plots


def heatmaps(out: Path, rows: list[dict], keys: list[str], command: str) -> list[Path]:
    """Heatmaps of the sweep's figures over the first two grid keys (seed Figs. 13, 14).

    With more than two keys, the map is the slice at the first value of every other key.
    """
    if len(keys) < 2:
        return []
    figures = ["max_displacement", "mi"] if command == "run" else ["fos"]
    first = {k: rows[0][k] for k in keys[2:]}
    rows2 = [r for r in rows if all(_fmt(r[k]) == _fmt(v) for k, v in first.items())]
    kx, ky = keys[0], keys[1]
    xs = list(dict.fromkeys(_fmt(r[kx]) for r in rows2))
    ys = list(dict.fromkeys(_fmt(r[ky]) for r in rows2))
    written = []
    for fig_key in figures:
        vals = [r.get(fig_key) for r in rows2]
        if not any(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            continue
        written.append(
            _heatmap(
                out / f"heatmap_{fig_key}.png",
                rows2,
                kx,
                ky,
                xs,
                ys,
                fig_key,
                "" if not first else "  (" + ", ".join(f"{k}={_fmt(v)}" for k, v in first.items()) + ")",
            )
        )
    return written


LABELS = {"max_displacement": "maximum displacement (m)", "mi": "misfit index MI", "fos": "factor of safety"}


def _heatmap(path, rows, kx, ky, xs, ys, fig_key, note):
    import numpy as np

    from pfemkit.app.plots import _pyplot

    plt = _pyplot()
    grid = np.full((len(ys), len(xs)), np.nan)
    for r in rows:
        v = r.get(fig_key)
        if isinstance(v, (int, float)) and not isinstance(v, bool) and v is not None:
            grid[ys.index(_fmt(r[ky])), xs.index(_fmt(r[kx]))] = float(v)
    fig, ax = plt.subplots(figsize=(1.0 + 0.6 * max(len(xs), 4), 1.0 + 0.5 * max(len(ys), 4)))
    im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis" if fig_key != "mi" else "magma_r")
    ax.set_xticks(range(len(xs)), xs, rotation=45 if len(xs) > 6 else 0)
    ax.set_yticks(range(len(ys)), ys)
    ax.set_xlabel(kx)
    ax.set_ylabel(ky)
    if len(xs) * len(ys) <= 144:
        for (j, i), v in np.ndenumerate(grid):
            r, g, b, _ = im.cmap(im.norm(v)) if np.isfinite(v) else (1, 1, 1, 1)
            ax.text(
                i,
                j,
                "failed" if np.isnan(v) else f"{v:.3g}",
                ha="center",
                va="center",
                fontsize=7,
                color="k" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "w",
            )  # legible on the cell
    fig.colorbar(im, ax=ax, label=LABELS.get(fig_key, fig_key))
    ax.set_title(f"{LABELS.get(fig_key, fig_key)}{note}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
