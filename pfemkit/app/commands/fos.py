"""`pfemkit fos SCENE`: factor of safety by strength reduction, with the failure mechanism."""

from __future__ import annotations

import json
from pathlib import Path

from pfemkit.app import output_folder
from pfemkit.app.api import factor_of_safety
from pfemkit.app.cli import add_scene_arguments, emit_json, progress
from pfemkit.app.plots import plot_pore_pressure
from pfemkit.app.results import FactorOfSafety
from pfemkit.app.scene import Scene, load_scene
from pfemkit.app.vtk_output import write_vtu


def add_arguments(p) -> None:
    add_scene_arguments(p, scene_optional=True)
    p.add_argument(
        "--out", default=None, help="folder for the mechanism .vtu/.png and fos.json (default: ./<scene name>-fos)"
    )
    p.add_argument("--no-files", action="store_true", help="write no mechanism files")


def write_outputs(result: FactorOfSafety, out: Path, scene: Scene) -> None:
    """mechanism.vtu, mechanism.png, pore_pressure.png (with [water]) and fos.json in `out`."""
    out.mkdir(parents=True, exist_ok=True)
    if result.pore_pressure is not None:
        plot_pore_pressure(out / "pore_pressure.png", result.mesh, result.pore_pressure, scene)
    if result.mechanism is not None:
        write_vtu(out / "mechanism.vtu", result.mesh, point_data=result.fields())
        result.plot(out / "mechanism.png")
    output_folder.write_text_atomic(
        out / "fos.json", json.dumps({**result.summary(), "out": str(out)}, default=str, indent=1)
    )


def main(args) -> int:
    loaded = load_scene(args.scene, args.overrides)
    if args.no_files:
        return _fos(args, loaded, None)
    # the folder is checked and locked before the search, not after it
    stem = loaded.scene.name or (Path(args.scene).stem if args.scene else "default")
    out = output_folder.prepare(args.out or f"{stem}-fos")
    with output_folder.FolderLock(out):
        return _fos(args, loaded, out)


def _fos(args, loaded, out: Path | None) -> int:
    result = factor_of_safety(loaded, progress=progress)
    summary = result.summary()
    if out is not None:
        write_outputs(result, out, loaded.scene)
        summary["out"] = str(out)
    lo, hi = result.bracket
    fos = result.search.fos
    progress(f"FOS = {fos:.4f} in [{lo:.4f}, {hi:.4f}] after {result.solves} solves, {result.wall_s:.1f} s")
    if args.json:
        emit_json(summary)
    else:
        print(f"fos {fos:.4f} bracket [{lo:.4f}, {hi:.4f}] solves {result.solves} wall_s {result.wall_s:.2f}")
    return 0
