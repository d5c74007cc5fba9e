"""`pfemkit validate SCENE`: parse, validate and resolve every plugin the scene names."""

from __future__ import annotations

from pfemkit.app.cli import add_scene_arguments, emit_json, progress
from pfemkit.app.scene import load_scene
from pfemkit.plugin.registry import KINDS


def add_arguments(p) -> None:
    add_scene_arguments(p)


def main(args) -> int:
    # resolving every kind builds and binds every plugin as a run does (`app.binding.check_bindings`)
    loaded = load_scene(args.scene, args.overrides, kinds=KINDS)
    names = {k: p.cls.name for k, p in loaded.plugins.items()}
    progress(f"{loaded.file}: valid ({', '.join(f'{k} {v}' for k, v in names.items())})")
    if args.json:
        emit_json({"valid": True, "file": loaded.file, "plugins": names})
    return 0
