"""`pfemkit validate SCENE`: parse, validate and resolve every plugin the scene names."""

from __future__ import annotations

from ..cli import add_scene_arguments, emit_json, progress
from ..errors import SceneError
from ..registry import KINDS
from ..scene import load_scene


def add_arguments(p) -> None:
    add_scene_arguments(p)


def main(args) -> int:
    loaded = load_scene(args.scene, args.overrides, kinds=KINDS)
    # every plugin built, and the weakening law bound to the material, as a run would do it
    instances = {kind: p.instance() for kind, p in loaded.plugins.items()}
    if hasattr(instances.get("weakening"), "bind"):
        try:
            instances["weakening"].bind(instances["material"])
        except (ValueError, AttributeError, TypeError) as exc:
            raise SceneError(f"weakening.law: {loaded.scene.weakening.law!r} cannot be used with material "
                             f"{loaded.scene.material.law!r} ({exc})", key="weakening.law", file=loaded.file) from None
    names = {k: p.cls.name for k, p in loaded.plugins.items()}
    progress(f"{loaded.file}: valid ({', '.join(f'{k} {v}' for k, v in names.items())})")
    if args.json:
        emit_json({"valid": True, "file": loaded.file, "plugins": names})
    return 0
