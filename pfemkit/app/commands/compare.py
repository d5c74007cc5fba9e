"""`pfemkit compare SCENE --backends a,b,...`: the same scene on several solver backends.

Modes:
- `fos` (default): strength-reduction FOS, bracket, solves and wall time per backend;
- `static`: one gravity balance (rfc = rff = 1); max |Δσ| and |Δu| against the first backend;
- `steps`: the gravity balance, then `--steps N` backward-Euler steps at the scene's
  `[reduction]` factors and `time.dt`, on the initial mesh (no node update, no remeshing: the
  backends see identical problems, so every difference is the solver's). σ, Δu of every step
  are compared with the first backend's.

Every backend gets the scene's `[solver]` keys only if it is the backend the scene names (the
keys of one backend are unknown to another); `--set KEY=VALUE` applies to all backends and
`--set NAME:KEY=VALUE` to backend NAME only, e.g. `--set osqp:solver.n_sides=48`.
A backend that breaks down (NumericalFailure) is recorded as failed and the others still run;
the exit status is then 3.
"""

from __future__ import annotations

import time
from typing import Any, cast

import numpy as np

from pfemkit.app.build import build_model
from pfemkit.app.cli import add_scene_arguments, emit_json, progress
from pfemkit.app.scene import loaded_for_backend, scene_data
from pfemkit.engine.config import RunConfig
from pfemkit.engine.model import Model
from pfemkit.errors import NumericalFailure, SceneError

MODES = ("fos", "static", "steps")


def add_arguments(p) -> None:
    add_scene_arguments(p, scene_optional=True)
    p.add_argument(
        "--backends", required=True, help="comma-separated solver backends; differences are taken against the first"
    )
    p.add_argument("--mode", choices=MODES, default="fos", help="what to compare (default fos)")
    p.add_argument("--steps", type=int, default=3, help="dynamic steps in --mode steps (default 3)")


# --------------------------------------------------------------------------- scenes per backend


def split_overrides(overrides: list[str]) -> tuple[list[str], dict[str, list[str]]]:
    """`KEY=VALUE` for all backends, `NAME:KEY=VALUE` for backend NAME only."""
    common: list[str] = []
    per: dict[str, list[str]] = {}
    for item in overrides or []:
        head = item.split("=", 1)[0]
        if ":" in head:
            name, rest = item.split(":", 1)
            per.setdefault(name.strip(), []).append(rest)
        else:
            common.append(item)
    return common, per


# --------------------------------------------------------------------------- the three comparisons


def _finite(*arrays) -> None:
    for a in arrays:
        if a is not None and not np.all(np.isfinite(a)):
            raise NumericalFailure("the backend returned non-finite values (NaN or inf) and did not say so")


def run_fos(model: Model) -> dict:
    from pfemkit.engine.strength_reduction import factor_of_safety

    r = factor_of_safety(model)
    return {
        "status": "solved" if r.found else "not found",
        "fos": r.fos if r.found else None,
        "bracket": list(r.bracket),
        "solves": r.solves,
        "wall_s": r.wall_s,
        "detail": r.detail,
    }


def run_static(model: Model) -> dict:
    t0 = time.perf_counter()
    res = model.backend.solve(model.increment(1.0, 1.0))
    wall = time.perf_counter() - t0
    out: dict[str, Any] = {"status": res.status, "wall_s": wall, "iterations": res.iterations}
    if res.status == "solved":
        _finite(res.sigma, res.du)
        out.update(sigma=res.sigma, du=res.du)
    return out


def run_steps(model: Model, n_steps: int, dt: float | None = None) -> dict:
    """Gravity balance, then `n_steps` dynamic steps at the scene's [reduction] on the fixed mesh."""
    sc = cast(RunConfig, model.config)  # the model of a scene (`compare`), whose sections a run reads
    if dt is None:
        assert sc.time is not None, "--mode steps reads the scene's [time] section"
        dt = sc.time.dt
    t0 = time.perf_counter()
    grav = model.backend.solve(model.increment(1.0, 1.0))
    if grav.status != "solved":
        return {"status": f"gravity balance {grav.status}", "wall_s": time.perf_counter() - t0, "steps": []}
    _finite(grav.sigma, grav.du)
    sigma, v = grav.sigma, np.zeros_like(grav.du)
    steps: list[dict[str, np.ndarray]] = []
    iters = grav.iterations
    for _ in range(n_steps):
        res = model.backend.solve(model.increment(sc.reduction.rfc, sc.reduction.rff, sigma0=sigma, dt=dt, v0=v))
        iters += res.iterations
        if res.status != "solved":
            return {
                "status": f"dynamic step {len(steps) + 1} {res.status}",
                "wall_s": time.perf_counter() - t0,
                "steps": steps,
                "iterations": iters,
            }
        _finite(res.sigma, res.du)
        assert res.sigma is not None and res.du is not None  # a solved increment carries both
        sigma, v = res.sigma, res.du / dt
        steps.append({"sigma": sigma, "du": res.du})
    return {"status": "solved", "wall_s": time.perf_counter() - t0, "steps": steps, "iterations": iters}


def differences(ref: dict, other: dict, mode: str, stress_scale: float) -> dict:
    """Max |Δσ| (Pa, and over the stress scale) and max |Δu| (m, and over max |u_ref|)."""
    if mode == "static":
        pairs = [(ref, other)] if ref.get("sigma") is not None and other.get("sigma") is not None else []
    else:
        pairs = list(zip(ref.get("steps", []), other.get("steps", [])))
    if not pairs:
        return {}
    ds = max(float(np.max(np.abs(a["sigma"] - b["sigma"]))) for a, b in pairs)
    du = max(float(np.max(np.abs(a["du"] - b["du"]))) for a, b in pairs)
    u_ref = max(float(np.max(np.abs(a["du"]))) for a, _ in pairs) or 1.0
    return {
        "max_dsigma": ds,
        "max_dsigma_rel": ds / stress_scale,
        "max_du": du,
        "max_du_rel": du / u_ref,
        "compared_steps": len(pairs),
    }


def compare(
    data: dict,
    file: str | None,
    backends: list[str],
    mode: str = "fos",
    n_steps: int = 3,
    per_backend: dict[str, list[str]] | None = None,
    say=None,
    mesh=None,
) -> dict:
    """Run `mode` on every backend; the rows for the table and the JSON, plus the raw results.

    A NumericalFailure of one backend is recorded in its row (`status = "failed"`, `error`)."""
    rows, raw = [], []
    for name in backends:
        loaded = loaded_for_backend(data, file, name, (per_backend or {}).get(name))
        model = build_model(loaded, mesh=mesh)
        if say:
            say(f"{name}: {model.mesh.n_triangles} triangles, {mode}")
        row = {"backend": name, "n_triangles": model.mesh.n_triangles}
        t0 = time.perf_counter()
        try:
            if mode == "fos":
                res = run_fos(model)
            elif mode == "static":
                res = run_static(model)
            else:
                res = run_steps(model, n_steps)
        except NumericalFailure as exc:
            res = {"status": "failed", "error": str(exc), "wall_s": time.perf_counter() - t0}
        raw.append(res)
        row.update({k: v for k, v in res.items() if k not in ("sigma", "du", "steps")})
        if mode != "fos" and raw[0].get("status") == "solved" and res.get("status") == "solved" and len(raw) > 1:
            row.update(differences(raw[0], res, mode, model.stress_scale))
        if mode == "fos" and len(raw) > 1 and raw[0].get("fos") is not None and res.get("fos") is not None:
            row["dfos"] = res["fos"] - raw[0]["fos"]
        rows.append(row)
        if say:
            say(
                f"{name}: {res.get('status')} in {res.get('wall_s', 0):.2f} s"
                + (f" ({res['error']})" if "error" in res else "")
            )
    return {"mode": mode, "reference": backends[0], "rows": rows, "raw": raw}


# --------------------------------------------------------------------------- output


def _fmt(v, spec="{:.4g}") -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return spec.format(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def table(result: dict) -> str:
    mode = result["mode"]
    if mode == "fos":
        cols = [
            ("backend", "backend"),
            ("status", "status"),
            ("fos", "FOS"),
            ("bracket", "bracket"),
            ("dfos", "dFOS"),
            ("solves", "solves"),
            ("wall_s", "wall_s"),
        ]
    else:
        cols = [
            ("backend", "backend"),
            ("status", "status"),
            ("wall_s", "wall_s"),
            ("iterations", "iter"),
            ("max_dsigma", "max|dsig| Pa"),
            ("max_dsigma_rel", "rel"),
            ("max_du", "max|du| m"),
            ("max_du_rel", "rel"),
        ]
    cells = [[h for _, h in cols]] + [[_fmt(r.get(k)) for k, _ in cols] for r in result["rows"]]
    widths = [max(len(c[i]) for c in cells) for i in range(len(cols))]
    lines = ["  ".join(c[i].ljust(widths[i]) for i in range(len(cols))) for c in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def main(args) -> int:
    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    if not backends:
        raise SceneError("--backends: give at least one backend name", key="--backends")
    if args.steps < 1:
        raise SceneError("--steps: must be at least 1", key="--steps")
    common, per = split_overrides(args.overrides)
    unknown = sorted(set(per) - set(backends))
    if unknown:
        raise SceneError(f"--set: backend(s) {', '.join(unknown)} not in --backends", key="--set")
    data, file = scene_data(args.scene, common)
    # validate every backend's scene before the first (possibly long) solve
    for name in backends:
        loaded = loaded_for_backend(data, file, name, per.get(name))
        if args.mode == "steps" and loaded.scene.time is None:
            raise SceneError("--mode steps needs a [time] section (the time step dt)", key="time", file=file)
    result = compare(data, file, backends, args.mode, args.steps, per, say=progress)
    rows = result["rows"]
    print(table(result))
    if args.json:
        emit_json(
            {
                "mode": args.mode,
                "scene": file,
                "reference": backends[0],
                "steps": args.steps if args.mode == "steps" else None,
                "backends": rows,
            }
        )
    failed = [r for r in rows if r.get("status") == "failed"]
    if failed:
        for r in failed:
            progress(f"numerical failure in {r['backend']}: {r['error']}")
        return 3
    return 0
