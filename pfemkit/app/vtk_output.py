"""ParaView output through meshio: quadratic triangles with nodal and per-element fields."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pfemkit.fem.mesh import Mesh


def write_vtu(
    path: str | Path,
    mesh: Mesh,
    point_data: dict | None = None,
    cell_data: dict | None = None,
    displacement: np.ndarray | None = None,
) -> Path:
    """Write one .vtu frame; vectors given as (n, 2) are padded to 3-D for ParaView."""
    import meshio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pts = np.column_stack([mesh.nodes, np.zeros(mesh.n_nodes)])
    pd = {}
    for k, v in (point_data or {}).items():
        v = np.asarray(v, dtype=float)
        if v.ndim == 2 and v.shape[1] == 2:
            v = np.column_stack([v, np.zeros(len(v))])
        pd[k] = v
    cd = {k: [np.asarray(v, dtype=float)] for k, v in (cell_data or {}).items()}
    meshio.write(path, meshio.Mesh(pts, [("triangle6", mesh.triangles)], point_data=pd, cell_data=cd))
    return path


def write_pvd(path: str | Path, frames: list[tuple[float, str]]) -> Path:
    """A ParaView collection of (time, relative .vtu path) frames."""
    path = Path(path)
    lines = ['<?xml version="1.0"?>', '<VTKFile type="Collection" version="0.1">', "  <Collection>"]
    lines += [f'    <DataSet timestep="{t:.10g}" group="" part="0" file="{f}"/>' for t, f in frames]
    lines += ["  </Collection>", "</VTKFile>", ""]
    tmp = path.with_suffix(".pvd.tmp")
    tmp.write_text("\n".join(lines))
    tmp.replace(path)
    return path
