"""`pfemkit fos SCENE`: factor of safety by strength reduction, with the failure mechanism."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..cli import add_scene_arguments, emit_json, progress
from ..fields import equivalent_strain, nodal_average, plastic_strain
from ..model import build_model
from ..plots import plot_field, plot_pore_pressure
from ..site_conditions import node_pore_pressure
from ..scene import load_scene
from ..strength_reduction import factor_of_safety
from ..vtk_output import write_vtu


def add_arguments(p) -> None:
    add_scene_arguments(p, scene_optional=True)
    p.add_argument("--out", default=None, help="folder for the mechanism .vtu/.png and fos.json "
                   "(default: ./<scene name>-fos)")
    p.add_argument("--no-files", action="store_true", help="write no mechanism files")


def mechanism_fields(model, result):
    """Nodal mechanism displacement (normalized) and plastic-strain field at the last stable RF.

    Associated laws: the collapse mechanism of limit analysis, all of whose strain is plastic.
    Non-associated: the static increment from the gravity-balanced state to the last stable
    reduction, less its elastic part D⁻¹(σ − σ₀).
    """
    critical = result.critical
    if critical is None or critical.mechanism is None:
        return None
    du = critical.mechanism
    dsigma = None
    if result.sigma0 is not None and critical.sigma is not None:
        dsigma = critical.sigma - result.sigma0
    eps_p = plastic_strain(model.ops, du, dsigma, model.compliance)
    eq = equivalent_strain(eps_p)
    scale = np.max(np.abs(du)) or 1.0
    return {
        "mechanism": du.reshape(-1, 2) / scale,
        "plastic_strain": nodal_average(model.mesh, eq),
    }


def main(args) -> int:
    loaded = load_scene(args.scene, args.overrides)
    model = build_model(loaded)
    sc = loaded.scene
    progress(f"{loaded.file}: {model.mesh.n_triangles} triangles, material {model.law.name} "
             f"({'associated' if model.law.associated else 'non-associated'}), backend {model.backend.name}")
    result = factor_of_safety(model, progress=progress)
    summary = {
        "fos": result.fos if result.found else None,
        "bracket": list(result.bracket),
        "solves": result.solves,
        "wall_s": round(result.wall_s, 3),
        "n_triangles": model.mesh.n_triangles,
        "backend": model.backend.name,
        "material": model.law.name,
        "associated": model.law.associated,
        "mode": sc.strength_reduction.mode,
        "tolerance": sc.strength_reduction.tolerance,
        "found": result.found,
        "trials": result.trials,
    }
    if result.associated is not None:
        a = result.associated
        summary["associated_fos"] = a.fos if a.found else None
        summary["associated_bracket"] = list(a.bracket)
    if not result.found:
        summary["detail"] = result.detail
    if not args.no_files:
        stem = sc.name or (Path(args.scene).stem if args.scene else "default")
        out = Path(args.out or f"{stem}-fos")
        out.mkdir(parents=True, exist_ok=True)
        fields = mechanism_fields(model, result)
        p = node_pore_pressure(sc, model.mesh)
        if p is not None:
            plot_pore_pressure(out / "pore_pressure.png", model.mesh, p, sc)
            if fields is not None:
                fields["pore_pressure"] = p
        if fields is not None:
            write_vtu(out / "mechanism.vtu", model.mesh, point_data=fields)
            rf = result.critical_rf
            plot_field(out / "mechanism.png", model.mesh, fields["plastic_strain"],
                       f"failure mechanism at RF = {rf:.4f} (FOS {result.fos:.3f})",
                       "plastic strain (normalized)", normalize=True, cmap="inferno")
        summary["out"] = str(out)
        (out / "fos.json").write_text(json.dumps({k: v for k, v in summary.items()}, default=str, indent=1))
    lo, hi = result.bracket
    progress(f"FOS = {result.fos:.4f} in [{lo:.4f}, {hi:.4f}] after {result.solves} solves, {result.wall_s:.1f} s")
    if args.json:
        emit_json(summary)
    else:
        print(f"fos {result.fos:.4f} bracket [{lo:.4f}, {hi:.4f}] solves {result.solves} wall_s {result.wall_s:.2f}")
    return 0
