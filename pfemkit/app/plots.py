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


def active_quantile(mesh: Mesh, values: np.ndarray, q: float, floor: float) -> float:
    """The quantile q, by area, of nodal `values` (at the corners) over the nodes where they exceed
    `floor`: a scale for a field that is concentrated (a plastic band) with singular peaks in it (the
    corner of a footing, the toe of a slope), which would leave the band dark if it were the peak."""
    node_area = np.zeros(mesh.n_corners)
    np.add.at(node_area, mesh.corner_triangles.ravel(), np.repeat(mesh.areas() / 3.0, 3))
    active = values > floor
    if not np.any(active):
        return float(np.max(values))
    order = np.argsort(values[active])
    cumulative = np.cumsum(node_area[active][order])
    k = int(np.searchsorted(cumulative, q * cumulative[-1]))
    return float(values[active][order][min(k, order.size - 1)])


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
    saturate: float | None = None,
) -> Path:
    """A slope coloured by a nodal field (values at every mesh node or at the corners); `lines`:
    polylines (k, 2) drawn over it with their matplotlib styles (a `label` goes in the legend).
    `normalize`: divided by the largest |value|, or with `saturate` = q by the area quantile q of
    the values where they exceed 1 % of the largest, the colour scale saturating above it."""
    import matplotlib.tri as mtri

    plt = _pyplot()
    v = np.asarray(values, dtype=float)[: mesh.n_corners]
    peak = float(np.nanmax(np.abs(v))) if v.size else 0.0
    clipped = False
    if normalize and peak > 0:
        scale = peak if saturate is None else active_quantile(mesh, np.abs(v), saturate, 0.01 * peak)
        clipped = scale < peak
        v = v / scale
    tri = mtri.Triangulation(mesh.nodes[: mesh.n_corners, 0], mesh.nodes[: mesh.n_corners, 1], mesh.corner_triangles)
    width = np.ptp(mesh.nodes[:, 0])
    height = np.ptp(mesh.nodes[:, 1])
    fig, ax = plt.subplots(figsize=(9, max(2.5, 9 * height / max(width, 1e-9) + 1.2)))
    tc = ax.tripcolor(tri, v, shading="gouraud", cmap=cmap)
    if clipped:
        tc.set_clim(0.0, 1.0)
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
    fig.colorbar(tc, ax=ax, label=label, shrink=0.8, extend="max" if clipped else "neither")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_pore_pressure(path: str | Path, mesh: Mesh, p: np.ndarray, scene, outline: np.ndarray | None = None) -> Path:
    """Pore pressure (kPa) over the slope with the phreatic line drawn on it (or its r_u in the title)."""
    w = scene.water
    if w.phreatic is None:
        title, lines = f"pore pressure (r_u = {w.ru:g})", None
    else:
        line = np.asarray(w.phreatic, float)
        title = f"pore pressure (ρw = {w.rho_w:g} kg/m³)"
        lines = [(line, {"color": "b", "lw": 1.2, "label": "phreatic line"})]
    return plot_field(path, mesh, np.asarray(p) / 1e3, title, "p (kPa)", outline=outline, cmap="Blues", lines=lines)
