"""Plugin discovery by entry points, loading only what a scene names."""

from __future__ import annotations

import functools
from importlib.metadata import entry_points
from typing import Any

import pluggy

from pfemkit.errors import SceneError
from pfemkit.plugin import hookspecs
from pfemkit.plugin.contracts import Kind, PluginClass

KINDS: tuple[Kind, ...] = ("material", "solver", "remesher", "mapper", "weakening")


@functools.lru_cache(maxsize=1)
def plugin_manager() -> pluggy.PluginManager:
    pm = pluggy.PluginManager("pfemkit")
    pm.add_hookspecs(hookspecs)
    return pm


def _entry_points(kind: str):
    return list(entry_points(group=f"pfemkit.{kind}"))


def available(kind: str) -> list[dict]:
    """Name and distribution of every plugin of a kind, without importing any of them."""
    seen: dict[str, dict[str, Any]] = {}
    for ep in _entry_points(kind):
        dist = getattr(ep, "dist", None)
        seen.setdefault(ep.name, {"name": ep.name, "distribution": dist.name if dist else None, "module": ep.value})
    return sorted(seen.values(), key=lambda d: d["name"])


def register(module: object, name: str | None = None) -> None:
    """Register a plugin module by hand (tests, scripts); entry points are the normal way."""
    pm = plugin_manager()
    if not pm.is_registered(module):
        pm.register(module, name=name)


def load(kind: str, name: str, key: str | None = None) -> PluginClass:
    """The plugin class of `kind` called `name`; imports its module and nothing else."""
    if kind not in KINDS:
        raise ValueError(f"unknown plugin kind {kind!r}")
    key = key or f"{kind}"
    pm = plugin_manager()
    hook = getattr(pm.hook, f"pfemkit_{kind}")
    found = hook(name=name)
    if found is not None:
        return found
    matches = [ep for ep in _entry_points(kind) if ep.name == name]
    if not matches:
        names = ", ".join(repr(p["name"]) for p in available(kind)) or "none installed"
        raise SceneError(f"{key}: unknown {kind} plugin {name!r} (available: {names})", key=key)
    ep = matches[0]
    try:
        module = ep.load()
    except Exception as exc:  # a broken third-party plugin must not look like a pfemkit bug
        raise SceneError(f"{key}: {kind} plugin {name!r} ({ep.value}) failed to import: {exc}", key=key) from exc
    register(module, name=f"{kind}:{name}")
    found = hook(name=name)
    if found is None:
        raise SceneError(f"{key}: module {ep.value} does not provide {kind} plugin {name!r}", key=key)
    return found
