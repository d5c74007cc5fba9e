"""The layers import one way (docs/architecture.md), checked on the source so that it stays true.

Every import counts, also one inside a function or under `TYPE_CHECKING`: a lazy import is
still a dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# layer -> module prefixes it must not import
FORBIDDEN = {
    "pfemkit.fem": ("pfemkit.engine", "pfemkit.app", "pfemkit.plugin", "pfemkit_plugins"),
    "pfemkit.plugin": ("pfemkit.engine", "pfemkit.app", "pfemkit_plugins"),
    "pfemkit.engine": ("pfemkit.app", "pfemkit_plugins"),
    "pfemkit.app": ("pfemkit_plugins",),
    "pfemkit.errors": ("pfemkit.",),
}
FAMILIES = sorted(p.name for p in (REPO / "pfemkit_plugins").iterdir() if (p / "__init__.py").exists())


def module_name(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported(path: Path, module: str) -> set[str]:
    """Absolute names of every module that `path`, the source of `module`, imports (relative
    imports resolved)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module.split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                head = package[: len(package) - (node.level - 1)]
                base = ".".join(head + ([base] if base else []))
            out.add(base)
            out.update(f"{base}.{alias.name}" for alias in node.names)
    return out


def sources(*roots: str) -> list[Path]:
    return sorted(p for root in roots for p in (REPO / root).rglob("*.py"))


def violations() -> list[str]:
    found = []
    for path in sources("pfemkit", "pfemkit_plugins"):
        mod = module_name(path)
        names = imported(path, mod)
        for layer, banned in FORBIDDEN.items():
            if mod == layer or mod.startswith(layer + "."):
                found += [f"{mod} imports {n}" for n in sorted(names) if n.startswith(banned)]
        if mod.startswith("pfemkit_plugins."):
            family = mod.split(".")[1]
            others = tuple(f"pfemkit_plugins.{f}" for f in FAMILIES if f != family)
            found += [f"{mod} imports {n} (another plugin family)" for n in sorted(names) if n.startswith(others)]
    return found


def test_layers_import_one_way():
    assert violations() == []


def test_the_check_sees_lazy_relative_and_type_checking_imports(tmp_path):
    """The checker itself: an import inside a function, a relative one and one under
    TYPE_CHECKING are all found."""
    src = tmp_path / "probe.py"
    src.write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from pfemkit.app.scene import Scene\n"
        "def f():\n    from ..engine import model\n"
    )
    names = imported(src, "pfemkit.fem.probe")
    assert "pfemkit.app.scene" in names and "pfemkit.engine.model" in names


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_every_layer_exists(layer):
    path = REPO / Path(*layer.split("."))
    assert path.is_dir() or path.with_suffix(".py").is_file()
