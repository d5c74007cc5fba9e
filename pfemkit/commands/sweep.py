"""`pfemkit sweep`: not built yet (see the open issues)."""

from __future__ import annotations

from ..errors import SceneError


def add_arguments(p) -> None:
    p.add_argument("rest", nargs="*")


def main(args) -> int:
    raise SceneError("'pfemkit sweep' is not available in this version yet")
