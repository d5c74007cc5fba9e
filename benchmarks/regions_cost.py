"""Cost of `[[regions]]`: a two-region Case 1 FOS against the homogeneous one, in one process.

    python benchmarks/regions_cost.py [--associated-only]

Prints one JSON line per model: FOS (and its associated bound), solves, triangles, wall time and
time per solve. The homogeneous law on the two-region mesh separates what the regions cost from
what the mesh that follows the region edge costs. Figures: docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from pfemkit.app.build import build_model
from pfemkit.app.scene import LoadedScene, RegionSection, read_scene_data, resolve, validate_data
from pfemkit.engine.strength_reduction import factor_of_safety
from pfemkit.fem.regions import clipped_regions, triangulate_regions

ROOT = Path(__file__).resolve().parents[1]
FOUNDATION = [[0, 0], [45, 0], [45, 5], [0, 5]]


def loaded(regions, psi=None) -> LoadedScene:
    data = read_scene_data(ROOT / "examples" / "case1.toml")
    if regions:
        data["regions"] = regions
    if psi is not None:
        data["material"]["psi"] = psi
    return resolve(LoadedScene(validate_data(data, "case1"), "case1", ROOT, data), ["material", "solver"])


def run(name: str, ld: LoadedScene, mesh=None) -> None:
    t0 = time.perf_counter()
    model = build_model(ld, mesh)
    r = factor_of_safety(model)
    wall = time.perf_counter() - t0
    print(
        name,
        json.dumps(
            {
                "fos": round(r.fos, 4),
                "assoc": round(r.associated.fos, 4) if r.associated else None,
                "solves": r.solves,
                "triangles": model.mesh.n_triangles,
                "wall_s": round(wall, 1),
                "s_per_solve": round(wall / r.solves, 3),
            }
        ),
        flush=True,
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--associated-only", action="store_true", help="skip the psi = 0 searches (minutes each)")
    a = p.parse_args()
    same = [{"name": "foundation", "polygon": FOUNDATION, "material": {}}]
    stronger = [{"name": "foundation", "polygon": FOUNDATION, "material": {"c": 1.5e4}}]
    base = loaded(None)
    dom = base.scene.geometry.vertices()
    mesh, _ = triangulate_regions(
        dom,
        clipped_regions(dom, [RegionSection(name="f", polygon=FOUNDATION)]),
        base.scene.mesh.max_area,
        base.scene.mesh.min_angle,
    )
    if not a.associated_only:
        run("homogeneous, psi 0", base)
        run("two regions, same soil, psi 0", loaded(same))
        run("two regions, foundation c = 15 kPa, psi 0", loaded(stronger))
        run("homogeneous law on the two-region mesh, psi 0", base, mesh)
    run("homogeneous, associated", loaded(None, psi=20.0))
    run("two regions, same soil, associated", loaded(same, psi=20.0))
    run("homogeneous law on the two-region mesh, associated", loaded(None, psi=20.0), mesh)


if __name__ == "__main__":
    main()
