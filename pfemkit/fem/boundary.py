"""Boundary conditions: which displacement dofs are fixed.

`[boundary]` of the scene: the vertical sides at the smallest and largest x are `"roller"`
(no horizontal displacement; the default) or `"fixed"` (both components); the base at the
smallest y is `"fixed"` (the default) or `"roller"` (no vertical displacement). With roller
sides and a roller base the sides still hold the body horizontally, so no choice leaves a
rigid-body motion free.
"""

from __future__ import annotations

import numpy as np

from pfemkit.fem.mesh import Mesh

SIDES = ("roller", "fixed")
BASES = ("fixed", "roller")


def fixed_dofs(
    mesh: Mesh,
    sides: str = "roller",
    base: str = "fixed",
    tol: float | None = None,
    x_bounds: tuple[float, float] | None = None,
    y_min: float | None = None,
) -> np.ndarray:
    """Boolean mask (2n,) of fixed dofs. Bounds default to the mesh's own extent."""
    if sides not in SIDES:
        raise ValueError(f"sides must be one of {SIDES}, got {sides!r}")
    if base not in BASES:
        raise ValueError(f"base must be one of {BASES}, got {base!r}")
    x = mesh.nodes[:, 0]
    y = mesh.nodes[:, 1]
    xmin, xmax = (x.min(), x.max()) if x_bounds is None else x_bounds
    ymin = y.min() if y_min is None else y_min
    if tol is None:
        tol = 1e-9 * max(xmax - xmin, y.max() - ymin, 1.0)
    fixed = np.zeros(2 * mesh.n_nodes, dtype=bool)
    on_side = (np.abs(x - xmin) <= tol) | (np.abs(x - xmax) <= tol)
    on_base = np.abs(y - ymin) <= tol
    fixed[0::2] = on_side | (on_base & (base == "fixed"))
    fixed[1::2] = on_base | (on_side & (sides == "fixed"))
    return fixed


def default_fixed_dofs(
    mesh: Mesh, tol: float | None = None, x_bounds: tuple[float, float] | None = None, y_min: float | None = None
) -> np.ndarray:
    """The scene contract's default: roller sides, fixed base."""
    return fixed_dofs(mesh, "roller", "fixed", tol, x_bounds, y_min)
