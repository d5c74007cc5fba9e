"""Command line: `pfemkit COMMAND ...` (also `python -m pfemkit`).

Exit status: 0 success, 2 invalid scene or arguments, 3 numerical failure. With --json
the last line of standard output is one JSON object; progress goes to standard error.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys

from pfemkit.errors import NumericalFailure, SceneError

COMMANDS = {
    "fos": "factor of safety by strength reduction",
    "run": "a PFEM landslide run, from gravity balance to deposition",
    "validate": "check a scene file and the plugins it names",
    "plugins": "list the installed plugins by kind",
    "sweep": "run a scene over a grid of parameters",
    "misfit": "misfit index of a numerical deposit profile against an observed one",
    "profile": "extract the final ground surface of a run",
    "compare": "the same scene on several solver backends",
}


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own exit code is 2 too; keep its message short
        self.print_usage(sys.stderr)
        print(f"error: {message}", file=sys.stderr)
        raise SystemExit(2)


def add_scene_arguments(p: argparse.ArgumentParser, scene_optional: bool = False) -> None:
    p.add_argument(
        "scene",
        nargs="?" if scene_optional else None,
        help="scene TOML file" + (" (default: the embedded default scene)" if scene_optional else ""),
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scene key by its dotted path (value parsed as TOML)",
    )
    p.add_argument("--json", action="store_true", help="print a JSON summary as the last line of stdout")


def emit_json(obj: dict) -> None:
    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return v

    sys.stdout.write(json.dumps(clean(obj)) + "\n")
    sys.stdout.flush()


def progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def build_parser() -> argparse.ArgumentParser:
    from pfemkit import __version__

    parser = _Parser(prog="pfemkit", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"pfemkit {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, help_text in COMMANDS.items():
        module = importlib.import_module(f".commands.{name}", __package__)
        p = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args._module.main(args) or 0)
    except SceneError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except NumericalFailure as exc:
        print(f"numerical failure: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        if getattr(args, "json", False):  # a script reading the last line gets one
            emit_json({"interrupted": True, "command": args.command})
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
