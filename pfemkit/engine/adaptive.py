"""The factor of safety on an adapted mesh: solve, refine where the collapse mechanism dissipates,
repeat a set number of times, then the scene's own search on the last mesh.

Each cycle runs the associated search (one limit analysis a trial, whatever the scene's flow
rule): its critical trial's mechanism is what the mesh has to resolve, and the associated
collapse mechanism is where a non-associated one localizes too, at a fraction of the cost. The
indicator, marking and refinement are `fem.adapt`'s; `rebuild` makes the model of a refined
mesh (the app's: the same scene on another mesh), so the engine needs no scene.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from pfemkit.engine.config import AdaptConfig
from pfemkit.engine.effective_stress import skeleton_stress
from pfemkit.engine.model import Model
from pfemkit.engine.strength_reduction import FosResult, factor_of_safety
from pfemkit.errors import NumericalFailure
from pfemkit.fem import adapt
from pfemkit.fem.frame import MeshingFrame
from pfemkit.fem.mesh import Mesh, MeshError
from pfemkit.plugin.contracts import Stability


@dataclass
class AdaptiveFos:
    model: Model  # on the last mesh
    result: FosResult  # the scene's own search on it
    cycles: list[dict[str, Any]] = field(default_factory=list)  # one row per mesh, the last one's included
    solves: int = 0  # every search's, the last one's included
    wall_s: float = 0.0  # searches, refinements and rebuilt models
    detail: str = ""  # why the refinement stopped before its cycles, if it did


def indicator(model: Model, critical: Stability, kind: str) -> tuple[np.ndarray, str]:
    """(m,) error indicator of the model's elements from a critical trial's mechanism, and its name:
    the plastic dissipation in effective stress, or (`kind` "strain-rate", or a mechanism that
    dissipates nothing, which Dörfler marking could not split) the integrated strain rate."""
    assert critical.mechanism is not None  # the caller checked
    if kind == "dissipation" and critical.sigma is not None:
        eta = adapt.element_dissipation(model.ops, skeleton_stress(critical.sigma, model.law), critical.mechanism)
        if eta.sum() > 0:
            return eta, "dissipation"
    return adapt.element_strain_rate(model.ops, critical.mechanism), "strain-rate"


def _row(cycle: int, model: Model, res: FosResult, wall: float) -> dict[str, Any]:
    """A mesh's row of the report: `model` as searched (its law the one of the search)."""
    return {
        "cycle": cycle,
        "n_triangles": model.mesh.n_triangles,
        "associated": model.law.associated,
        "fos": res.fos if res.found else None,
        "bracket": [res.bracket[0], res.bracket[1]],
        "solves": res.solves,
        "wall_s": round(wall, 3),
    }


def _fos_changes(rows: list[dict[str, Any]]) -> list[float]:
    """|FOS_k − FOS_k−1| / FOS_k from one cycle's search to the next (while both found one)."""
    out = []
    for a, b in zip(rows, rows[1:]):
        fa, fb = a.get("fos"), b.get("fos")
        if fa is None or fb is None or not (math.isfinite(fa) and math.isfinite(fb)) or fb == 0:
            return []
        out.append(abs(fb - fa) / abs(fb))
    return out


def adaptive_factor_of_safety(
    model: Model,
    rebuild: Callable[[Mesh], Model],
    config: AdaptConfig,
    progress: Callable[[str], None] | None = None,
    max_triangles: int | None = None,
) -> AdaptiveFos:
    """`config.cycles` associated searches, each followed by a refinement of the elements that carry
    `config.fraction` of the indicator to `config.area_ratio` of their area, then the model's own
    search on the last mesh. A refinement that would exceed about `max_triangles` (counted as the
    unmarked elements plus area / bound for the marked ones, a lower bound) is not made: the
    searches stop refining there and say so in `detail`."""
    t0 = time.perf_counter()
    frame = MeshingFrame.of(model.polygon)
    rows: list[dict[str, Any]] = []
    solves, detail = 0, ""
    done: FosResult | None = None  # a cycle's search that is already the final one (associated, not refined)
    start: float | None = None  # the first trial RF of the next search (None: rf_start)
    for cycle in range(config.cycles):
        say = (lambda m, c=cycle: progress(f"  cycle {c}: {m}")) if progress else None
        t1 = time.perf_counter()
        law = model.law.associated_counterpart()
        searched = model if law is model.law else replace(model, law=law)
        res = factor_of_safety(searched, progress=say, start=start)
        solves += res.solves
        row = _row(cycle, searched, res, time.perf_counter() - t1)
        rows.append(row)
        done = res if law is model.law else None
        if res.found and math.isfinite(res.fos):
            # the next mesh's FOS is near: starting there saves the first trials' climb from rf_start
            start = res.fos
        changes = _fos_changes(rows)
        if config.fos_change is not None and len(changes) >= 2 and max(changes[-2:]) < config.fos_change:
            # two changes in a row, because one can be small by chance on a coarse mesh (Case 1 from
            # 16 m²: 0.09 %, then 1.7 %); the changes shrank by 0.25-0.9 a cycle on the measured
            # slopes, so refining further may still move the FOS by a few times the last one
            detail = (
                f"cycle {cycle}: the FOS changed by {changes[-2]:.2%} and {changes[-1]:.2%} in the last two "
                "cycles, less than mesh.adapt.fos_change"
            )
            break
        critical = res.critical
        if critical is None or critical.mechanism is None:
            # e.g. no cohesion: λ is unbounded at every stable RF. The unstable end's mechanism (what
            # `pfemkit fos` shows then) is no guide: a cohesionless slope fails at every depth at once,
            # and refining on it marked about half the mesh each cycle (docs/benchmarks.md, session 14)
            why = critical.detail if critical is not None else res.detail
            detail = f"cycle {cycle}: no collapse mechanism to refine on ({why or 'the backend reported none'})"
            break
        eta, name = indicator(model, critical, config.indicator)
        marked = adapt.dorfler_marking(eta, config.fraction)
        areas = model.mesh.areas()
        bounds = adapt.refined_areas(areas, marked, config.area_ratio, config.min_area)
        split = bounds > 0
        row.update(indicator=name, marked=int(np.count_nonzero(split)))
        if not split.any():
            detail = f"cycle {cycle}: every marked element is at mesh.adapt.min_area already"
            break
        estimate = model.mesh.n_triangles + float(np.sum(areas[split] / bounds[split] - 1.0))
        if max_triangles is not None and estimate > max_triangles:
            detail = (
                f"cycle {cycle}: the refinement would make at least {estimate:.0f} triangles, more than "
                f"mesh.max_triangles = {max_triangles}"
            )
            break
        t2 = time.perf_counter()
        try:
            mesh = adapt.refine(
                model.mesh,
                bounds,
                adapt.constraint_edges(model.mesh, model.element_material),
                model.config.mesh.min_angle,
                frame,
            )
        except MeshError as exc:
            raise NumericalFailure(f"mesh adaptivity, cycle {cycle}: {exc}") from None
        if progress:
            share = float(eta[split].sum() / eta.sum())
            progress(
                f"  cycle {cycle}: {model.mesh.n_triangles} triangles, FOS {res.fos:.4f}; refined "
                f"{row['marked']} of them ({share:.0%} of the {name}) -> {mesh.n_triangles} triangles"
            )
        model = rebuild(mesh)
        row["refine_s"] = round(time.perf_counter() - t2, 3)  # the refinement and the next model
        done = None
    if detail and progress:
        progress(f"  refinement stopped: {detail}")
    if done is not None:
        result = done  # the scene's law is associated and this mesh was searched by the last cycle
    else:
        t1 = time.perf_counter()
        result = factor_of_safety(model, progress=progress, start=start)
        solves += result.solves
        rows.append(_row(len(rows), model, result, time.perf_counter() - t1))
    return AdaptiveFos(model, result, rows, solves, time.perf_counter() - t0, detail)
