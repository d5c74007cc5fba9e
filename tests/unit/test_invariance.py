"""The FOS does not depend on where the slope is or on the unit of length.

Translating a scene (offsets up to 1e7 m: UTM coordinates, elevations) or scaling it by k (all
lengths ×k, max_area ×k², and c and E ×k so that c/(ρgH) and E/(ρgH) stay the same at the same ρ
and g) leaves the FOS unchanged to 1e-6 relative (measured: 4e-12 at most, Case 2 coarse).
Polygons are meshed in their own frame (`pfemkit.fem.mesh.local_frame`: shifted by their lowest
coordinate when that rounds nothing, always the case far from the origin; scaled by the power of
two nearest their extent): a translated domain meshes as it would at the origin, and one scaled by
a power of two meshes bit for bit the same. A small offset whose shift would round (3.7 m) is not
shifted and Triangle may mesh it a little differently (docs/scenes.md, [mesh]).
A scale that is not a power of two gives Triangle other floating-point numbers, hence a slightly
different mesh (Case 2 coarse: 142 triangles at k = 1, see the last test) and an FOS within the
discretization error, not to 1e-6.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import model_from

from pfemkit.engine.strength_reduction import factor_of_safety

CASE2_POLYGON = np.array([[0, 0], [20, 0], [20, 2], [15, 2], [5, 7], [0, 7]], dtype=float)


def case2(offset=(0.0, 0.0), k: float = 1.0, psi: float = 30.0, max_area: float = 1.0) -> dict:
    poly = CASE2_POLYGON * k + np.asarray(offset, dtype=float)
    return {
        "geometry": {"polygon": poly.tolist()},
        "mesh": {"max_area": max_area * k * k},
        "material": {
            "law": "mohr-coulomb",
            "E": 3.0e7 * k,
            "nu": 0.2,
            "rho": 1850.0,
            "c": 5.0e3 * k,
            "phi": 30.0,
            "psi": psi,
        },
    }


def fos(data: dict) -> tuple[float, int]:
    model = model_from(data)
    r = factor_of_safety(model)
    assert r.found
    return r.fos, model.mesh.n_triangles


@pytest.fixture(scope="module")
def reference():
    return fos(case2())


# far from the origin (any offset), or near it with an offset that shifts back exactly
@pytest.mark.parametrize(
    "offset",
    [
        (-15.0, 6.5),
        (25.0, -3.0),
        (0.0, 1e6),
        (1e7 + 0.3, -5e6 + 0.7),
        (-1e7, 1e7),
        (123456.789, 4321.5),
        (-7.3e6, -2.5e6),
    ],
)
def test_translation_leaves_the_fos_unchanged(reference, offset):
    f, n = fos(case2(offset=offset))
    assert n == reference[1]
    assert f == pytest.approx(reference[0], rel=1e-6)


@pytest.mark.parametrize("k", [2.0**-10, 2.0**-3, 8.0, 2.0**17])  # about 1e-3 to 1.3e5
def test_scaling_by_a_power_of_two_leaves_the_fos_unchanged(reference, k):
    f, n = fos(case2(k=k))
    assert n == reference[1]
    assert f == pytest.approx(reference[0], rel=1e-6)


def test_scaled_and_translated_together(reference):
    f, n = fos(case2(offset=(6.5e6, 1e7), k=2.0**10))
    assert n == reference[1]
    assert f == pytest.approx(reference[0], rel=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("offset", [(5e6 + 0.25, 1e7 - 0.5), (5e6 + 0.3, 1e7 + 0.7)])
def test_translation_leaves_the_nonassociated_fos_unchanged(offset):
    # the shipped Case 2 (psi = 0, fine mesh): FOS 1.929 at the origin
    f0, n0 = fos(case2(psi=0.0, max_area=0.16))
    f, n = fos(case2(offset=offset, psi=0.0, max_area=0.16))
    assert n == n0 == 898
    assert f0 == pytest.approx(1.929, abs=5e-4)
    assert f == pytest.approx(f0, rel=1e-6)


def test_scale_not_a_power_of_two_changes_the_mesh_only_within_discretization(reference):
    # k = 10: Triangle sees other floating-point numbers and meshes differently; the FOS moves by
    # the discretization error only (the coarse mesh's FOS is within 2 % of the fine one's 1.959)
    f, n = fos(case2(k=10.0))
    assert abs(n - reference[1]) <= 0.05 * reference[1]
    assert f == pytest.approx(reference[0], rel=0.02)
