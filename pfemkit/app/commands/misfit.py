"""`pfemkit misfit`: misfit index MI of a numerical deposit profile against an observed one."""

from __future__ import annotations

from pfemkit.app.cli import emit_json
from pfemkit.app.misfit import misfit_index
from pfemkit.app.profiles import ProfileError, read_profile
from pfemkit.errors import SceneError


def add_arguments(p) -> None:
    p.add_argument("--initial", required=True, metavar="I.csv", help="initial ground profile (x,y)")
    p.add_argument("--observed", required=True, metavar="O.csv", help="observed deposit profile (x,y)")
    p.add_argument(
        "--numerical",
        required=True,
        metavar="N.csv",
        help="numerical deposit profile (x,y), e.g. from 'pfemkit profile RUN_DIR'",
    )
    p.add_argument("--json", action="store_true", help="print a JSON summary as the last line of stdout")


def main(args) -> int:
    try:
        profiles = [read_profile(f) for f in (args.initial, args.observed, args.numerical)]
    except ProfileError as exc:
        raise SceneError(str(exc)) from None
    try:
        m = misfit_index(*profiles)
    except ValueError as exc:
        raise SceneError(str(exc)) from None
    if args.json:
        emit_json(
            {
                "mi": m.mi,
                "area_changed_observed": m.area_changed_observed,
                "area_changed_numerical": m.area_changed_numerical,
                "area_overlap": m.area_overlap,
                "area_union": m.area_union,
                "x_range": list(m.x_range),
            }
        )
    else:
        print(
            f"MI {m.mi:.4f}  changed area: observed {m.area_changed_observed:.4g} m², numerical "
            f"{m.area_changed_numerical:.4g} m², overlap {m.area_overlap:.4g} m² over x in "
            f"[{m.x_range[0]:g}, {m.x_range[1]:g}] m"
        )
    return 0
