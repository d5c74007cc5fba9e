"""`pfemkit run [SCENE]`: a PFEM landslide run, from gravity balance to deposition.

Writes into --out DIR the outputs listed in `pfemkit.app.runner`. `--resume DIR` continues the
run checkpointed in DIR with the scene stored there (plus any new --set), e.g. to a later
`time.t_end` or, after the slide stopped, with new reduction factors.
"""

from __future__ import annotations

import json
from pathlib import Path

from pfemkit.app.cli import add_scene_arguments, emit_json, progress
from pfemkit.app.runner import Resumed, RunInterrupted, already_stopped, run_scene
from pfemkit.app.scene import apply_overrides, load_data, load_scene, read_scene_data
from pfemkit.engine import checkpoint
from pfemkit.engine.state import max_displacement, mean_displacement
from pfemkit.errors import SceneError


def add_arguments(p) -> None:
    add_scene_arguments(p, scene_optional=True)
    p.add_argument("--out", default=None, help="output folder (default: ./<scene name>-run)")
    p.add_argument(
        "--resume",
        default=None,
        metavar="DIR",
        help="continue the run checkpointed in DIR (its outputs are extended in place)",
    )


def _changed_sections(a: dict, b: dict) -> list[str]:
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


def _resume_scene(args):
    state, stored, frames = checkpoint.read(args.resume)
    try:
        data = apply_overrides(json.loads(json.dumps(stored["data"])), args.overrides)
    except (KeyError, TypeError) as exc:
        raise SceneError(
            f"{Path(args.resume) / checkpoint.FILE}: no scene stored in this checkpoint ({exc})", key="--resume"
        ) from None
    if args.scene:
        given = apply_overrides(read_scene_data(args.scene), args.overrides)
        diff = _changed_sections(given, data)
        if diff:
            progress(
                f"warning: {args.scene} differs from the scene checkpointed in {args.resume} in "
                f"{', '.join('[' + k + ']' for k in diff)}; the checkpointed scene is used (change keys with --set)"
            )
    return load_data(data, stored.get("file")), state, frames, data == stored["data"]


def main(args) -> int:
    if args.resume:
        if args.out and Path(args.out).resolve() != Path(args.resume).resolve():
            raise SceneError(
                f"--out cannot be combined with --resume: the run continues in its own folder ({args.resume})",
                key="--out",
            )
        out, key = Path(args.resume), "--resume"
        if not out.is_dir():
            raise SceneError(f"--resume {out}: no such run folder", key="--resume")
        loaded, state, frames, unchanged = _resume_scene(args)
        if state.stop_reason and unchanged:
            progress(
                f"{out}: the run already stopped ({state.stop_reason}) at step {state.step}, t = {state.t:g} s; "
                "nothing to do (change a key with --set, e.g. time.t_end or the reduction factors, to go on)"
            )
            return _report(args, already_stopped(out, state).summary, out)
        resumed: Resumed | None = Resumed(state, frames)
    else:
        loaded = load_scene(args.scene, args.overrides)
        stem = loaded.scene.name or (Path(args.scene).stem if args.scene else "default")
        out, key, resumed = Path(args.out or f"{stem}-run"), "--out", None
    try:
        result = run_scene(loaded, out, resumed=resumed, progress=progress, bar=True, key=key)
    except RunInterrupted as stop:
        if args.json:  # a script waiting for the last line gets one
            s = stop.state
            emit_json(
                {
                    "interrupted": True,
                    "steps": s.step,
                    "t": round(s.t, 12),
                    "out": str(out),
                    "steps_this_run": stop.steps_this_run,
                    "resume": f"pfemkit run --resume {out}",
                    "max_displacement": max_displacement(s),
                    "mean_displacement": mean_displacement(s),
                }
            )
        return 130
    return _report(args, result.summary, out)


def _report(args, summary: dict, out: Path) -> int:
    if args.json:
        emit_json(summary)
    elif summary.get("already_stopped"):
        print(
            f"steps {summary['steps']} t {summary['t']:g} stopped {summary.get('stop_reason') == 'velocity'} "
            f"(already) out {out}"
        )
    else:
        print(
            f"steps {summary['steps']} t {summary['t']:g} stopped {summary['stopped']} max_displacement "
            f"{summary['max_displacement']:.4g} D {summary['mean_displacement']:.4g} wall_s {summary['wall_s']:.2f} "
            f"out {out}"
        )
    return 0
