"""Misfit index of a deposit profile (seed eqs. 1–3, after Zaniboni & Tinti 2014).

Each profile (initial I, observed O, numerical N) is closed into a polygon down to one
horizontal base below all three, over the x-range common to all three (the larger of the
first x's to the smaller of the last x's): outside that range at least one profile is
unknown, and a base common to all three makes the polygons differ only by the ground. Then

    ΔP_O = P_O △ P_I,   ΔP_N = P_N △ P_I        (symmetric differences: the changed areas)
    MI   = 1 − |ΔP_O ∩ ΔP_N| / |ΔP_O ∪ ΔP_N|.

MI = 0 when the numerical change covers exactly the observed one, MI = 1 when they do not
overlap. The result does not depend on the base chosen, as long as it is below all profiles.
Degenerate case: when neither profile changed (|ΔP_O ∪ ΔP_N| = 0), the numerical profile
agrees with the observation, and MI = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pfemkit.app.profiles import polygon_under


@dataclass(frozen=True)
class Misfit:
    mi: float
    area_changed_observed: float  # |ΔP_O|, m²
    area_changed_numerical: float  # |ΔP_N|, m²
    area_overlap: float  # |ΔP_O ∩ ΔP_N|, m²
    area_union: float  # |ΔP_O ∪ ΔP_N|, m²
    x_range: tuple[float, float]  # m
    base_y: float  # m


def common_range(*profiles: np.ndarray) -> tuple[float, float]:
    x0 = max(float(p[0, 0]) for p in profiles)
    x1 = min(float(p[-1, 0]) for p in profiles)
    if x1 <= x0:
        raise ValueError(f"the profiles have no common x-range (largest start {x0:g} m, smallest end {x1:g} m)")
    return x0, x1


def misfit_index(initial: np.ndarray, observed: np.ndarray, numerical: np.ndarray) -> Misfit:
    """MI of (n, 2) polylines, x increasing; see the module docstring for the conventions."""
    from shapely.geometry import Polygon

    profiles = [np.asarray(p, dtype=float) for p in (initial, observed, numerical)]
    x_range = common_range(*profiles)
    lo = min(p[:, 1].min() for p in profiles)
    hi = max(p[:, 1].max() for p in profiles)
    base = lo - max(1.0, 0.1 * (hi - lo))  # any base below all three gives the same MI
    P_I, P_O, P_N = (Polygon(polygon_under(p, base, x_range)).buffer(0) for p in profiles)
    d_obs = P_O.symmetric_difference(P_I)
    d_num = P_N.symmetric_difference(P_I)
    overlap = d_obs.intersection(d_num).area
    union = d_obs.union(d_num).area
    # the two changes are empty at once only when all three grounds coincide: define MI = 0
    scale = (x_range[1] - x_range[0]) * (hi - base)
    mi = 0.0 if union <= 1e-12 * scale else 1.0 - overlap / union
    return Misfit(
        mi=float(min(max(mi, 0.0), 1.0)),
        area_changed_observed=float(d_obs.area),
        area_changed_numerical=float(d_num.area),
        area_overlap=float(overlap),
        area_union=float(union),
        x_range=x_range,
        base_y=float(base),
    )
