"""How the load multiplier of a solved limit analysis changes with the strength factors.

For the conic program min qᵀx s.t. Ax + s = b, s ∈ K with the optimal dual z, the optimal value
moves with the data as dp* = zᵀ(dA x − db) (envelope theorem, unique optimal pair). The limit
analysis has p* = −λ and only its cone rows depend on the strength, so

    dλ/dθ = z_coneᵀ (∂b_cone/∂θ − ∂A_cone/∂θ x)

for θ = log RFC or log RFF. The cone rows at a perturbed factor are rebuilt from the law's cones
(no solve), so the slope costs two cone assemblies. It lets the strength-reduction search take a
Newton step in log RF from a single trial instead of needing two for a secant.
"""

from __future__ import annotations

import numpy as np

from pfemkit.plugin.contracts import Increment
from pfemkit_plugins.conic import conic_program

# relative step of the finite difference in the cone data: the cones are smooth in RF, and 1e-6
# keeps the truncation error far below the λ accuracy of a limit analysis (~1e-6)
REL_STEP = 1e-6


def load_multiplier_slopes(
    problem: Increment, prog: conic_program.ConicProgram, x: np.ndarray, z: np.ndarray
) -> tuple[float, float]:
    """(dλ/d log RFC, dλ/d log RFF) at the solution (x, z) of the associated limit analysis `prog` of `problem`."""
    ns = problem.ops.n_components
    n_nodes = problem.ops.n_stress_nodes
    n_cols = prog.A.shape[1]
    z_cone = np.asarray(z)[prog.n_eq :]

    def rows(rfc, rff):
        cones = problem.law.cones(rfc, rff)
        A, b, _ = conic_program.cone_rows(
            cones, n_nodes, ns, prog.S, 0, n_cols, n_cols - 1 if prog.has_lambda else None
        )
        return A, b

    A0, b0 = rows(problem.rfc, problem.rff)
    slopes = []
    for grow_c, grow_f in ((1.0 + REL_STEP, 1.0), (1.0, 1.0 + REL_STEP)):
        A1, b1 = rows(problem.rfc * grow_c, problem.rff * grow_f)
        d = (b1 - b0) - (A1 - A0) @ x
        slopes.append(float(z_cone @ d) / np.log1p(REL_STEP))
    return slopes[0], slopes[1]
