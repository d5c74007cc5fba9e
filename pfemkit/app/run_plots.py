"""PNG plots of a dynamic run: deposit profile (seed Fig. 3), normalized PEEQ (Fig. 7), mean velocity (Fig. 5)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pfemkit.app.plots import _pyplot, plot_field
from pfemkit.engine.state import RunState
from pfemkit.fem.fields import nodal_average


def _outline(ax, polygon: np.ndarray) -> None:
    o = np.vstack([polygon, polygon[:1]])
    ax.plot(o[:, 0], o[:, 1], "k--", lw=0.8, label="initial profile")


def _material_edges(ax, mesh, element_material: np.ndarray) -> None:
    """The edges between elements of different materials (where the regions meet now)."""
    from pfemkit.fem.element import EDGES

    t = mesh.corner_triangles
    edges = np.sort(t[:, EDGES].reshape(-1, 2), axis=1)
    owner = np.repeat(element_material, 3)
    order = np.lexsort((edges[:, 1], edges[:, 0]))
    e, o = edges[order], owner[order]
    same = np.all(e[1:] == e[:-1], axis=1) & (o[1:] != o[:-1])  # an inner edge with two materials
    seg = mesh.nodes[e[1:][same]]
    if seg.size:
        from matplotlib.collections import LineCollection

        ax.add_collection(LineCollection(seg, colors="crimson", linewidths=1.0, label="material boundary"))


def plot_profile(path: str | Path, state: RunState, threshold: float | None = None) -> Path:
    """Final mesh coloured by displacement magnitude over the initial profile; particles that
    moved less than `threshold` (m) in grey. Default: the seed's Fig. 3 threshold, 0.2 m, or a
    tenth of the largest displacement where that is smaller, so that a run with small
    displacements still shows where the slope moved."""
    import matplotlib.tri as mtri

    plt = _pyplot()
    mesh = state.mesh
    k = mesh.n_corners
    d = np.linalg.norm(state.displacement[:k], axis=1)
    tri = mtri.Triangulation(mesh.nodes[:k, 0], mesh.nodes[:k, 1], mesh.corner_triangles)
    width = np.ptp(state.initial_polygon[:, 0])
    height = np.ptp(state.initial_polygon[:, 1])
    fig, ax = plt.subplots(figsize=(9, max(2.5, 9 * height / max(width, 1e-9) + 1.2)))
    cmap = plt.get_cmap("viridis").with_extremes(under="lightgrey")
    vmax = max(float(d.max()) if d.size else 0.0, 1e-12)
    if threshold is None:
        threshold = min(0.2, 0.1 * vmax)
    vmin = threshold if vmax > threshold else 0.0
    tc = ax.tripcolor(tri, d, shading="gouraud", cmap=cmap, vmin=vmin, vmax=vmax)
    ax.triplot(tri, color="k", lw=0.1, alpha=0.3)
    if state.element_material.size and np.ptp(state.element_material) > 0:
        _material_edges(ax, mesh, state.element_material)
    _outline(ax, state.initial_polygon)
    ax.legend(loc="lower left", fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(
        f"deposit at t = {state.t:g} s (step {state.step}); max displacement {vmax:.3g} m"
        + (f", grey < {threshold:g} m" if vmin > 0 else "")
    )
    fig.colorbar(tc, ax=ax, label="displacement (m)", shrink=0.8, extend="min" if vmin > 0 else "neither")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_peeq(path: str | Path, state: RunState) -> Path:
    """PEEQ (nodal average) normalized to its peak, on the final profile."""
    peak = float(state.peeq.max()) if state.peeq.size else 0.0
    return plot_field(
        path,
        state.mesh,
        nodal_average(state.mesh, state.peeq),
        f"PEEQ / PEEQ_m at t = {state.t:g} s (PEEQ_m = {peak:.3g})",
        "PEEQ / PEEQ_m",
        outline=state.initial_polygon,
        normalize=True,
        cmap="inferno",
    )


def plot_velocity(path: str | Path, history: dict[str, list[float]], stop_velocity: float | None = None) -> Path:
    """Mean speed of the moving particles against time."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.6))
    t = np.asarray(history["t"])
    v = np.asarray(history["mean_velocity"])
    ax.plot(t, v, "o-", ms=3)
    if stop_velocity is not None:
        ax.axhline(stop_velocity, color="grey", lw=0.8, ls=":", label=f"stop velocity {stop_velocity:g} m/s")
        ax.legend(fontsize=8)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("mean velocity (m/s)")
    ax.set_title("mean velocity of the moving nodes (|v| > 1e-4 m/s)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path
