"""Moving the particles of a quadratic mesh without losing the area its curved edges enclose.

A PFEM step moves every node of the T6 mesh by the step's displacement, but only the corners are
particles: the mid-side nodes are put back halfway (`straight_sided`) and the remesher meshes the
corners. On interior edges the area a straightened edge takes from one element it gives to the
next; on the boundary it is lost (or gained) for good. An edge through a, m, b (m at the middle
of the parameter) encloses, beyond its chord, the signed area

    Δ = (2/3) (w × d),   d = b − a,   w = m − (a + b) / 2

(positive when the edge bulges to the right of a → b, i.e. out of a counter-clockwise boundary;
the quadratic x(t) = a + t d + 4 t (1 − t) w integrated in ½∮ x × dx). On a free surface that
bends along a slip these bulges add up: in a wet Case 2 run at the critical strength they were
two thirds of its area loss (0.107 % of 0.163 %), the rest the solution's own volume change.

`area_preserving_corners` moves each free boundary corner along its outward normal so that the
straight-sided boundary gains what its edges' bulges held: corner i takes half of each adjacent
edge's Δ (all of it when the other end is held), and moves by ΔA_i g_i / |g_i|², where
g_i = ∂A/∂x_i = ½ J (x_next − x_prev) is the gradient of the polygon area (J the rotation to the
right). That is exact to first order; the rest is of order (Δ / h)², far below the step's own
second-order area change. A corner never moves further than the larger of its edges' mid-node
offsets from the chord, |w·n| = 3|Δ| / (2|d|), which binds only at sharp corners.
"""

from __future__ import annotations

import numpy as np

from pfemkit.fem.loads import boundary_edges
from pfemkit.fem.mesh import Mesh


def boundary_bulges(edges: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """(k,) signed areas, m², between each boundary edge (a, b, mid) of `edges` at the positions
    `nodes` and its chord, positive outward."""
    a, b, m = nodes[edges[:, 0]], nodes[edges[:, 1]], nodes[edges[:, 2]]
    d = b - a
    w = m - 0.5 * (a + b)
    return (2.0 / 3.0) * (w[:, 0] * d[:, 1] - w[:, 1] * d[:, 0])


def area_preserving_corners(mesh: Mesh, moved: np.ndarray, free: np.ndarray) -> np.ndarray:
    """The corner positions (n_corners, 2) of the mesh whose nodes moved to `moved` (n_nodes, 2),
    with the free boundary corners (`free` (n_corners,) bool) moved out by what the straightening
    of the boundary edges would lose (module docstring). Held corners stay where `moved` puts them.
    """
    k = mesh.n_corners
    corners = np.array(moved[:k], dtype=float)
    edges = boundary_edges(mesh)
    if edges.shape[0] == 0:
        return corners
    bulge = boundary_bulges(edges, moved)
    a, b = edges[:, 0], edges[:, 1]
    ends = free[a].astype(float) + free[b].astype(float)
    share = np.divide(bulge, ends, out=np.zeros_like(bulge), where=ends > 0)
    target = np.zeros(k)
    np.add.at(target, a, np.where(free[a], share, 0.0))
    np.add.at(target, b, np.where(free[b], share, 0.0))
    # ∂A/∂x_a of ½ (x_a × x_b) is ½ (y_b, −x_b), of x_b: ½ (−y_a, x_a); summed over the loop it
    # is ½ J (x_next − x_prev), independent of the origin
    grad = np.zeros((k, 2))
    local = corners - corners[np.unique(np.concatenate([a, b]))].min(axis=0)  # free of a far origin's rounding
    pa, pb = local[a], local[b]
    np.add.at(grad, a, 0.5 * np.column_stack([pb[:, 1], -pb[:, 0]]))
    np.add.at(grad, b, 0.5 * np.column_stack([-pa[:, 1], pa[:, 0]]))
    norm2 = np.einsum("ij,ij->i", grad, grad)
    move = free & (norm2 > 0) & (target != 0)
    step = (target[move] / norm2[move])[:, None] * grad[move]
    # never further than the curve itself left the chord next to the corner: at a sharp corner
    # |g| is short against its edges and ΔA / |g| would overshoot (by 85 % of a step's
    # displacement at a slide's front, measured)
    reach = np.zeros(k)
    height = 1.5 * np.abs(bulge) / np.maximum(np.hypot(*(corners[b] - corners[a]).T), 1e-300)
    np.maximum.at(reach, a, height)
    np.maximum.at(reach, b, height)
    length = np.hypot(step[:, 0], step[:, 1])
    limit = reach[move]
    step *= np.minimum(1.0, np.divide(limit, length, out=np.ones_like(length), where=length > 0))[:, None]
    corners[move] += step
    return corners
