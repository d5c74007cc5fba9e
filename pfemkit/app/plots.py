"""PNG plots with matplotlib (Agg backend, no display needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pfemkit.fem.mesh import Mesh


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_field(
    path: str | Path,
    mesh: Mesh,
    values: np.ndarray,
    title: str,
    label: str,
    outline: np.ndarray | None = None,
    normalize: bool = False,
    cmap: str = "viridis",
    lines: list[tuple[np.ndarray, dict]] | None = None,
) -> Path:
    """A slope coloured by a nodal field (values at every mesh node or at the corners); `lines`:
    polylines (k, 2) drawn over it with their matplotlib styles (a `label` goes in the legend)."""
    import matplotlib.tri as mtri

    plt = _pyplot()
    v = np.asarray(values, dtype=float)[: mesh.n_corners]
    if normalize and np.nanmax(np.abs(v)) > 0:
        v = v / np.nanmax(np.abs(v))
    tri = mtri.Triangulation(mesh.nodes[: mesh.n_corners, 0], mesh.nodes[: mesh.n_corners, 1], mesh.corner_triangles)
    width = np.ptp(mesh.nodes[:, 0])
    height = np.ptp(mesh.nodes[:, 1])
    fig, ax = plt.subplots(figsize=(9, max(2.5, 9 * height / max(width, 1e-9) + 1.2)))
    tc = ax.tripcolor(tri, v, shading="gouraud", cmap=cmap)
    for xy, style in lines or []:
        ax.plot(xy[:, 0], xy[:, 1], **style)
    if outline is not None:
        o = np.vstack([outline, outline[:1]])
        ax.plot(o[:, 0], o[:, 1], "k--", lw=0.8, label="initial profile")
    if outline is not None or lines:
        ax.legend(loc="lower left", fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    fig.colorbar(tc, ax=ax, label=label, shrink=0.8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_pore_pressure(path: str | Path, mesh: Mesh, p: np.ndarray, scene, outline: np.ndarray | None = None) -> Path:
    """Pore pressure (kPa) over the slope with the phreatic line drawn on it."""
    line = np.asarray(scene.water.phreatic, float)
    return plot_field(
        path,
        mesh,
        np.asarray(p) / 1e3,
        f"pore pressure (ρw = {scene.water.rho_w:g} kg/m³)",
        "p (kPa)",
        outline=outline,
        cmap="Blues",
        lines=[(line, {"color": "b", "lw": 1.2, "label": "phreatic line"})],
    )
