"""The verification scenes (`examples/verification/`, docs/verification.md) against their closed forms."""

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

import pfemkit

SCENES = Path(__file__).resolve().parents[2] / "examples" / "verification"
pytestmark = pytest.mark.slow


def fos(name: str, overrides: dict | None = None) -> float:
    result = pfemkit.factor_of_safety(SCENES / f"{name}.toml", overrides)
    assert result.found
    return float(result.fos)


def prandtl_factor(c: float, phi_deg: float, q: float) -> float:
    """F with c/F · N_c(φ_F) = q, tan φ_F = tan φ / F (Prandtl's weightless limit pressure)."""
    if phi_deg == 0.0:
        return (2.0 + np.pi) * c / q
    tan_phi = np.tan(np.radians(phi_deg))

    def limit_pressure(F: float) -> float:
        p = np.arctan(tan_phi / F)
        nq = np.exp(np.pi * np.tan(p)) * np.tan(np.pi / 4 + p / 2) ** 2
        return c / F * (nq - 1.0) / np.tan(p)

    return float(brentq(lambda F: limit_pressure(F) - q, 0.1, 20.0))


def test_prandtl_strip_footing_on_undrained_clay():
    assert fos("prandtl_footing") == pytest.approx(prandtl_factor(5.0e4, 0.0, 1.0e5), rel=5e-3)


def test_strip_footing_on_weightless_mohr_coulomb_soil():
    assert fos("weightless_footing_mc") == pytest.approx(prandtl_factor(5.0e4, 20.0, 2.0e5), rel=5e-3)


def test_strip_footing_on_weightless_cohesionless_soil_with_fans_at_its_edges():
    # N_q(φ_F) = q / q0 = 10, tan φ_F = tan φ / F
    tan_phi = np.tan(np.radians(30.0))

    def nq(F: float) -> float:
        p = np.arctan(tan_phi / F)
        return float(np.exp(np.pi * np.tan(p)) * np.tan(np.pi / 4 + p / 2) ** 2)

    exact = brentq(lambda F: nq(F) - 10.0, 1.0, 2.0)
    assert fos("weightless_footing_nq") == pytest.approx(exact, rel=3e-3)


def test_cohesionless_slope_is_the_infinite_slope_dry_and_submerged():
    exact = np.tan(np.radians(35.0)) / 0.5  # a 1:2 slope
    dry, submerged = fos("infinite_slope_sand_dry"), fos("infinite_slope_sand_submerged")
    assert dry == pytest.approx(exact, rel=2e-3)
    # buoyancy scales the weight and the effective normal stress alike
    assert submerged == pytest.approx(dry, rel=1e-4)


def test_cohesionless_slope_with_a_pore_pressure_ratio_is_the_infinite_slope():
    # p = r_u γ z on a plane at vertical depth z: σ'_n = γ z (cos²β − r_u), τ = γ z sinβ cosβ
    beta, ru = np.arctan(0.5), 0.2
    exact = np.tan(np.radians(35.0)) / np.tan(beta) * (1.0 - ru / np.cos(beta) ** 2)
    assert fos("infinite_slope_sand_ru", {"strength_reduction.tolerance": 5e-4}) == pytest.approx(exact, rel=5e-4)


def test_clay_column_whose_strength_grows_as_its_weight_yields_at_every_depth_at_once():
    # c_u = k z, σy = −ρ g z: F = 2 k / (ρ g)
    exact = 2.0 * 1.0e4 / (2000.0 * 9.81)
    assert fos("clay_column_strength_with_depth", {"strength_reduction.tolerance": 5e-4}) == pytest.approx(
        exact, rel=5e-4
    )


@pytest.mark.parametrize("psi", [20.0, 0.0])
def test_block_pulled_apart_fails_at_its_tension_cutoff(psi):
    # σ1 ≤ T/F with σy = t: F = T / t, whatever the flow rule
    assert fos("pulled_block_tension_cutoff", {"material.psi": psi}) == pytest.approx(5.0e3 / 4.0e3, rel=2e-3)


def test_vertical_cut_in_undrained_clay_within_the_published_bounds():
    gamma_h_over_c = 2000.0 * 9.81 * 10.0 / 5.0e4
    stability_number = fos("vertical_cut") * gamma_h_over_c
    assert 3.772 * 0.995 <= stability_number <= 3.786 * 1.005


def test_cohesionless_slope_with_a_seismic_coefficient_dry_and_submerged():
    beta, tan_phi, kh = np.arctan(0.5), np.tan(np.radians(35.0)), 0.1
    dry = (np.cos(beta) - kh * np.sin(beta)) * tan_phi / (np.sin(beta) + kh * np.cos(beta))
    buoyant, saturated = 2050.0 - 1000.0, 2050.0  # the pseudo-static force acts on the saturated mass
    submerged = (buoyant * np.cos(beta) - kh * saturated * np.sin(beta)) * tan_phi
    submerged /= buoyant * np.sin(beta) + kh * saturated * np.cos(beta)
    assert fos("infinite_slope_sand_seismic") == pytest.approx(dry, rel=2e-3)
    assert fos("infinite_slope_sand_submerged_seismic") == pytest.approx(submerged, rel=2e-3)


def test_a_vertical_coefficient_acts_on_the_weight_downward():
    """kv > 0 (downward) adds kv·ρ·g to the weight: (1 + kv) on both the driving and the normal part."""
    beta, tan_phi, kh, kv = np.arctan(0.5), np.tan(np.radians(35.0)), 0.1, 0.05
    w = 1.0 + kv
    exact = (w * np.cos(beta) - kh * np.sin(beta)) * tan_phi / (w * np.sin(beta) + kh * np.cos(beta))
    assert fos("infinite_slope_sand_seismic", {"seismic.kv": kv}) == pytest.approx(exact, rel=2e-3)
