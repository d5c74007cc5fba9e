"""`pfemkit run [SCENE]`: a PFEM landslide run, from gravity balance to deposition.

Writes into --out DIR the outputs listed in `pfemkit.app.runner`. `--resume DIR` continues the
run checkpointed in DIR with the scene stored there (plus any new --set), e.g. to a later
`time.t_end` or, after the slide stopped, with new reduction factors.
"""

from __future__ import annotations

import json
from pathlib import Path

from pfemkit.app.cli import add_scene_arguments, emit_json, progress
from pfemkit.app.runner import Resumed, run_scene
from pfemkit.app.scene import apply_overrides, load_data, load_scene, read_scene_data
from pfemkit.engine import checkpoint
from pfemkit.errors import SceneError


def add_arguments(p) -> None:
    add_scene_arguments(p, scene_optional=True)
    p.add_argument("--out", default=None, help="output folder (default: ./<scene name>-run)")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the run checkpointed in DIR (its outputs are extended in place)")


def _changed_sections(a: dict, b: dict) -> list[str]:
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


def _resume_scene(args):
    state, stored, frames = checkpoint.read(args.resume)
    data = apply_overrides(json.loads(json.dumps(stored["data"])), args.overrides)
    if args.scene:
        given = apply_overrides(read_scene_data(args.scene), args.overrides)
        diff = _changed_sections(given, data)
        if diff:
            progress(f"warning: {args.scene} differs from the scene checkpointed in {args.resume} in "
                     f"{', '.join('[' + k + ']' for k in diff)}; the checkpointed scene is used (change keys with --set)")
    return load_data(data, stored.get("file")), state, frames


def main(args) -> int:
    if args.resume:
        if args.out and Path(args.out).resolve() != Path(args.resume).resolve():
            raise SceneError("--out cannot be combined with --resume: the run continues in its own folder "
                             f"({args.resume})", key="--out")
        loaded, state, frames = _resume_scene(args)
        out = Path(args.resume)
        resumed = Resumed(state, frames)
    else:
        loaded = load_scene(args.scene, args.overrides)
        stem = loaded.scene.name or (Path(args.scene).stem if args.scene else "default")
        out = Path(args.out or f"{stem}-run")
        resumed = None
    result = run_scene(loaded, out, resumed=resumed, progress=progress, bar=True)
    summary = result.summary
    if args.json:
        emit_json(summary)
    else:
        print(f"steps {summary['steps']} t {summary['t']:g} stopped {summary['stopped']} max_displacement "
              f"{summary['max_displacement']:.4g} D {summary['mean_displacement']:.4g} wall_s {summary['wall_s']:.2f} "
              f"out {out}")
    return 0
