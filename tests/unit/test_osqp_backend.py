"""The osqp backend: Mohr–Coulomb discs as inscribed n-gons, a QP/LP solved by ADMM.

The polygon lies between the disc of radius s₀ cos(π/n) and the disc of radius s₀, so
the n-gon FOS lies between the FOS of that shrunken material and clarabel's.
"""

import numpy as np
import pytest

pytest.importorskip("osqp")

from pfemkit.app.build import build_model  # noqa: E402
from pfemkit.app.scene import load_scene  # noqa: E402
from pfemkit.engine.strength_reduction import factor_of_safety  # noqa: E402
from pfemkit.errors import SceneError  # noqa: E402
from pfemkit.plugin.contracts import Cone  # noqa: E402
from pfemkit_plugins.conic.polygonal_cone import polygon_rows  # noqa: E402

ASSOCIATED = ["material.psi=30"]  # case 2 has phi = 30


def model(backend, extra=(), area=1.0):
    return build_model(
        load_scene("examples/case2.toml", [f"mesh.max_area={area}", f'solver.backend="{backend}"', *extra])
    )


def rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


def shrink_ratio(n_sides, phi_deg):
    """r with polygon ⊇ MC(r c, atan(r tanφ)): the inscribed disc has c cos(π/n), sinφ cos(π/n)."""
    k = np.cos(np.pi / n_sides)
    phi = np.radians(phi_deg)
    return min(k, np.tan(np.arcsin(k * np.sin(phi))) / np.tan(phi))


def test_polygon_between_inscribed_and_circumscribed_discs():
    rng = np.random.default_rng(0)
    n, n_sides, S = 4000, 7, 2.0
    G = rng.normal(size=(n, 3, 3))
    h = np.c_[rng.uniform(0.5, 2, n), rng.normal(size=(n, 2))]
    sigma = rng.normal(size=(n, 3))
    A, u = polygon_rows([Cone(G=G, h=h)], n, 3, S, n_sides, 3 * n)
    inside = (A @ (sigma.ravel() / S) - u).reshape(n, n_sides).max(axis=1) <= 0
    s = Cone(G=G, h=h).slack(sigma)
    radius = np.linalg.norm(s[:, 1:], axis=1)
    assert np.all(radius[inside] <= s[inside, 0] + 1e-12)  # polygon ⊂ disc
    assert np.all(inside[radius <= np.cos(np.pi / n_sides) * s[:, 0] - 1e-12])  # inscribed disc ⊂ polygon
    assert 0 < inside.sum() < n  # the sample reaches both sides
    assert np.allclose(np.linalg.norm(A[:n_sides, :3].toarray(), axis=1), 1.0)  # unit rows


def test_refuses_drucker_prager():
    with pytest.raises(SceneError) as err:
        load_scene("examples/case2.toml", ['material.law="drucker-prager"', 'solver.backend="osqp"'])
    assert err.value.key == "solver.backend"
    assert "'osqp'" in str(err.value) and "Q^4" in str(err.value)


@pytest.fixture(scope="module")
def pair():
    return model("clarabel", ASSOCIATED), model("osqp", ASSOCIATED)


def test_elastic_static_and_dynamic_match_clarabel(pair):
    ref, qp = pair
    rf = 0.5  # no stress node near yield: the polygon is inactive and the QP is clarabel's
    for dt in (None, 0.05):
        v0 = None if dt is None else np.zeros(ref.ops.f.size)
        a = ref.backend.solve(ref.increment(rf, rf, dt=dt, v0=v0))
        b = qp.backend.solve(qp.increment(rf, rf, dt=dt, v0=v0))
        assert a.status == b.status == "solved"
        assert rel(b.sigma, a.sigma) < 1e-4
        assert rel(b.du, a.du) < 1e-4  # Δu from the (unscaled) equilibrium multipliers


def test_plastic_static_is_admissible(pair):
    ref, qp = pair
    rf = 1.8
    b = qp.backend.solve(qp.increment(rf, rf))
    assert b.status == "solved"
    s = qp.backend.settings
    # rows are unit-norm in σ/S, so OSQP leaves each violated by about (eps_abs + eps_rel)·S
    slack = 2 * (s.eps_abs + s.eps_rel) * qp.stress_scale
    f = ref.law.yield_function(b.sigma, ref.uniform(rf), ref.uniform(rf))
    assert f.max() < slack  # inside the true cone, the polygon being inside it
    assert np.count_nonzero(f > -slack) > 50  # and plastic
    free = ~ref.fixed
    residual = (ref.ops.B.T @ b.sigma.ravel() - ref.ops.f)[free]
    assert np.linalg.norm(residual) < 10 * s.eps_rel * np.linalg.norm(ref.ops.f[free])


@pytest.mark.slow
def test_statuses(pair):
    _, qp = pair
    assert qp.backend.solve(qp.increment(3.0, 3.0)).status == "unstable"
    st = qp.backend.stability(qp.increment(3.0, 3.0))
    assert not st.stable
    free = model("osqp", ASSOCIATED + ["gravity.g=0", 'solver.stability="limit"'])
    st = free.backend.stability(free.increment(1.0, 1.0))
    assert st.stable and st.margin == np.inf


@pytest.mark.slow
def test_limit_lp_matches_polygon_optimum():
    cp = pytest.importorskip("cvxpy")
    from pfemkit_plugins.conic import conic_program
    from pfemkit_plugins.conic.osqp_backend import QP

    # ADMM to eps 1e-5 (37k iterations): the comparison is of the LP, not of where ADMM stops; at the
    # default 1e-4 the multiplier is 0.04 % (old mesh) to 0.2 % (canonical-frame mesh) above the optimum
    tight = ["solver.eps_abs=1e-5", "solver.eps_rel=1e-5", "solver.max_iter=100000"]
    ref, qp = model("clarabel", ASSOCIATED), model("osqp", ASSOCIATED + tight)
    rf = 1.9
    pb = qp.increment(rf, rf)
    got = qp.backend.load_multiplier(pb)
    # the same LP solved by an interior-point method
    cones = qp.law.cones(pb.rfc, pb.rff)
    lp = QP(conic_program.build(pb, cones, "limit"), pb, cones, qp.backend.settings.n_sides)
    x = cp.Variable(lp.A.shape[1])
    m = lp.row_scale.size
    cp.Problem(cp.Minimize(lp.q @ x), [lp.A[:m] @ x == lp.u[:m], lp.A[m:] @ x <= lp.u[m:]]).solve(solver="CLARABEL")
    exact = x.value[-1]
    circle = ref.backend.load_multiplier(ref.increment(rf, rf)).info["load_multiplier"]
    assert exact < circle
    assert got.info["osqp_status"] == "solved"
    assert abs(got.info["load_multiplier"] / exact - 1) < 2e-4


@pytest.mark.slow
def test_fos_rises_with_sides_below_clarabel():
    # a coarse mesh: strength reduction here runs static feasibility checks (`stability = "static"`)
    extra = ASSOCIATED + ["strength_reduction.tolerance=0.02"]
    ref = factor_of_safety(model("clarabel", extra, area=2.0))
    lo_ref, hi_ref = ref.bracket
    fos = []
    for n in (6, 12, 24):
        res = factor_of_safety(model("osqp", extra + [f"solver.n_sides={n}"], area=2.0))
        lo, hi = res.bracket
        assert lo <= hi_ref  # inscribed polygon: not above clarabel
        assert hi >= shrink_ratio(n, 30.0) * lo_ref  # and not below the shrunken material
        fos.append(res.fos)
    assert fos[0] < fos[1] < fos[2]  # doubling n nests the polygons
    assert ref.fos - fos[2] < 0.02 * ref.fos  # 24 sides: within 2 %
