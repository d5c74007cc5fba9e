"""Boundary conditions: which displacement dofs are fixed.

The default of the scene contract: nodes on the vertical sides at the smallest and
largest x have no horizontal displacement; nodes at the smallest y are fixed.
"""

from __future__ import annotations

import numpy as np

from pfemkit.fem.mesh import Mesh


def default_fixed_dofs(mesh: Mesh, tol: float | None = None, x_bounds=None, y_min=None) -> np.ndarray:
    """Boolean mask (2n,) of fixed dofs. Bounds default to the mesh's own extent."""
    x = mesh.nodes[:, 0]
    y = mesh.nodes[:, 1]
    xmin, xmax = (x.min(), x.max()) if x_bounds is None else x_bounds
    ymin = y.min() if y_min is None else y_min
    if tol is None:
        tol = 1e-9 * max(xmax - xmin, y.max() - ymin, 1.0)
    fixed = np.zeros(2 * mesh.n_nodes, dtype=bool)
    side = (np.abs(x - xmin) <= tol) | (np.abs(x - xmax) <= tol)
    base = np.abs(y - ymin) <= tol
    fixed[0::2] = side | base
    fixed[1::2] = base
    return fixed
