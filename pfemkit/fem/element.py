"""The T6/3 mixed triangle: 6-node quadratic displacement, 3-node linear stress.

Local node order of a T6 element: corners 0, 1, 2 counter-clockwise, then the
mid-side nodes 3 = mid(0, 1), 4 = mid(1, 2), 5 = mid(2, 0). Stress nodes sit at the
three corners of each element and are not shared between elements (the stress
field is discontinuous), so an element's stress is linear and yield at its three
stress nodes implies yield everywhere inside it (the yield sets are convex).

Everything is written in barycentric coordinates (L0, L1, L2) and evaluated for all
elements at once.
"""

from __future__ import annotations

import numpy as np

# Degree-2 rule (exact for the B and C integrands on straight-sided triangles).
QUAD2_POINTS = np.array([[2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]])
QUAD2_WEIGHTS = np.full(3, 1 / 3)

# Degree-4 six-point rule (Dunavant), exact for the consistent P2 mass matrix.
_a, _b = 0.445948490915965, 0.091576213509771
_wa, _wb = 0.223381589678011, 0.109951743655322
QUAD4_POINTS = np.array(
    [
        [1 - 2 * _a, _a, _a],
        [_a, 1 - 2 * _a, _a],
        [_a, _a, 1 - 2 * _a],
        [1 - 2 * _b, _b, _b],
        [_b, 1 - 2 * _b, _b],
        [_b, _b, 1 - 2 * _b],
    ]
)
QUAD4_WEIGHTS = np.array([_wa, _wa, _wa, _wb, _wb, _wb])

# Local edges (corner pairs) in the order of the mid-side nodes 3, 4, 5.
EDGES = np.array([[0, 1], [1, 2], [2, 0]])


def p2_shape(L: np.ndarray) -> np.ndarray:
    """Quadratic shape functions at barycentric points L (q, 3) -> (q, 6)."""
    L0, L1, L2 = L[:, 0], L[:, 1], L[:, 2]
    return np.stack(
        [L0 * (2 * L0 - 1), L1 * (2 * L1 - 1), L2 * (2 * L2 - 1), 4 * L0 * L1, 4 * L1 * L2, 4 * L2 * L0],
        axis=1,
    )


def p2_shape_dL(L: np.ndarray) -> np.ndarray:
    """Derivatives dN_i/dL_k at points L (q, 3) -> (q, 6, 3)."""
    q = L.shape[0]
    d = np.zeros((q, 6, 3))
    for k in range(3):
        d[:, k, k] = 4 * L[:, k] - 1
    for m, (i, j) in enumerate(EDGES):
        d[:, 3 + m, i] = 4 * L[:, j]
        d[:, 3 + m, j] = 4 * L[:, i]
    return d


def geometry(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Areas (m,) and barycentric gradients dL_k/dx (m, 3, 2) of triangles (m, 3, 2)."""
    x, y = corners[..., 0], corners[..., 1]
    # dL_k/dx = (y_{k+1} - y_{k+2}) / 2A, dL_k/dy = (x_{k+2} - x_{k+1}) / 2A
    b = np.roll(y, -1, axis=1) - np.roll(y, -2, axis=1)
    c = np.roll(x, -2, axis=1) - np.roll(x, -1, axis=1)
    twice_area = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    grad = np.stack([b, c], axis=2) / twice_area[:, None, None]
    return 0.5 * twice_area, grad


def p2_gradients(grad_L: np.ndarray, L: np.ndarray) -> np.ndarray:
    """Physical gradients dN_i/dx_j at points L for all elements -> (m, q, 6, 2)."""
    dNdL = p2_shape_dL(L)  # (q, 6, 3)
    return np.einsum("qik,mkj->mqij", dNdL, grad_L)


def strain_operator(dN: np.ndarray) -> np.ndarray:
    """Engineering-strain operator (εx, εy, γxy) from P2 gradients (..., 6, 2) -> (..., 3, 12).

    Element dofs are ordered (ux0, uy0, ux1, uy1, ..., ux5, uy5).
    """
    shape = dN.shape[:-2]
    Bu = np.zeros(shape + (3, 12))
    Bu[..., 0, 0::2] = dN[..., 0]
    Bu[..., 1, 1::2] = dN[..., 1]
    Bu[..., 2, 0::2] = dN[..., 1]
    Bu[..., 2, 1::2] = dN[..., 0]
    return Bu
