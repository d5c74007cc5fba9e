"""`pfemkit plugins [--json]`: every installed plugin by kind, without importing any."""

from __future__ import annotations

from typing import Any

from pfemkit.app.cli import emit_json
from pfemkit.plugin.registry import KINDS, available


def add_arguments(p) -> None:
    p.add_argument("--json", action="store_true", help="print a JSON object as the last line")


def main(args) -> int:
    listing = {kind: available(kind) for kind in KINDS}
    if args.json:
        out: dict[str, Any] = {kind: [p["name"] for p in items] for kind, items in listing.items()}
        out["distributions"] = {kind: {p["name"]: p["distribution"] for p in items} for kind, items in listing.items()}
        emit_json(out)
        return 0
    for kind, items in listing.items():
        print(f"{kind}:")
        for p in items:
            print(f"  {p['name']:<20} {p['distribution'] or '?':<24} {p['module']}")
    return 0
