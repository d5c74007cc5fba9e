"""Strain softening: c and tan φ fall linearly with the equivalent plastic strain (PEEQ).

At each stress node, with s = clip((PEEQ − peeq_start) / (peeq_end − peeq_start), 0, 1),

    c(PEEQ)     = c_peak + s (c_res − c_peak),
    tan φ(PEEQ) = tan φ_peak + s (tan φ_res − tan φ_peak),

where the peak values are the scene's reduced ones (c / rfc, tan φ / rff from [reduction])
and the residual ones are given either absolutely (`c_residual` Pa, `phi_residual` degrees:
these need the material, passed by the run loop through `bind`) or as factors on the
unreduced material (`rfc_residual`: c_res = c / rfc_residual; `rff_residual`:
tan φ_res = tan φ / rff_residual). The law returns reduction factors on the unreduced
material, rfc_node = rfc · c_peak / c(PEEQ) (and the same for friction), so it reaches the
material through the same two arrays as strength reduction. A residual of zero gives an
infinite factor, i.e. zero strength, which the frictional laws evaluate as c / ∞ = 0.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field, model_validator

from pfemkit.errors import SceneError
from pfemkit.plugin.contracts import PluginSettings, WeakeningLaw
from pfemkit.plugin.hookspecs import hookimpl


class StrainSofteningSettings(PluginSettings):
    peeq_start: float = Field(0.0, ge=0.0, description="PEEQ at which softening starts, dimensionless")
    peeq_end: float = Field(gt=0.0, description="PEEQ at which the residual strength is reached, dimensionless")
    c_residual: float | None = Field(None, ge=0.0, description="residual cohesion, Pa")
    rfc_residual: float | None = Field(None, gt=0.0, description="residual cohesion as c / rfc_residual")
    phi_residual: float | None = Field(None, ge=0.0, lt=90.0, description="residual friction angle, degrees")
    rff_residual: float | None = Field(None, gt=0.0, description="residual friction as tan(phi) / rff_residual")

    @model_validator(mode="after")
    def _consistent(self):
        if self.peeq_end <= self.peeq_start:
            raise ValueError(f"peeq_end ({self.peeq_end:g}) must exceed peeq_start ({self.peeq_start:g})")
        for a, b in (("c_residual", "rfc_residual"), ("phi_residual", "rff_residual")):
            if getattr(self, a) is not None and getattr(self, b) is not None:
                raise ValueError(f"give at most one of {a!r} and {b!r}")
        if all(getattr(self, k) is None for k in ("c_residual", "rfc_residual", "phi_residual", "rff_residual")):
            raise ValueError(
                "give a residual strength: c_residual or rfc_residual, and/or phi_residual or rff_residual"
            )
        return self


class StrainSoftening(WeakeningLaw):
    """A strength left without a residual key (e.g. no phi_residual) does not soften."""

    name = "strain-softening"
    Settings = StrainSofteningSettings

    def __init__(self, settings):
        super().__init__(settings)
        self._c = self._tan_phi = None  # unreduced material strength, set by bind()

    def bind(self, law) -> None:
        strength = law.reference_strength()
        self._c = np.asarray(strength.cohesion, dtype=float)
        self._tan_phi = np.asarray(strength.tan_friction, dtype=float)

    def _residual_ratio(self, kind: str, rf: float):
        """r = residual / unreduced strength (c_res / c or tan φ_res / tan φ), a scalar or per node
        (a law with several materials); None: no softening."""
        s = self.settings
        abs_key, rf_key = ("c_residual", "rfc_residual") if kind == "c" else ("phi_residual", "rff_residual")
        if getattr(s, rf_key) is not None:
            r = np.asarray(1.0 / getattr(s, rf_key))
        elif getattr(s, abs_key) is not None:
            ref = self._c if kind == "c" else self._tan_phi
            if ref is None:
                raise SceneError(
                    f"weakening.{abs_key} needs the material strength: the run loop must call "
                    f"bind(material) (or give weakening.{rf_key})",
                    key=f"weakening.{abs_key}",
                )
            res = s.c_residual if kind == "c" else math.tan(math.radians(s.phi_residual))
            with np.errstate(divide="ignore", invalid="ignore"):
                r = np.where(ref == 0.0, 1.0 if res == 0.0 else math.inf, res / np.where(ref == 0.0, 1.0, ref))
        else:
            return None
        if np.any(r > 1.0 / rf * (1 + 1e-12)):
            peak = "c / rfc" if kind == "c" else "tan(phi) / rff"
            key = f"weakening.{abs_key if getattr(s, abs_key) is not None else rf_key}"
            raise SceneError(
                f"{key}: the residual strength exceeds the peak ({peak} with the [reduction] factor {rf:g})", key=key
            )
        return r

    def _factor(self, s_frac: np.ndarray, kind: str, rf: float) -> np.ndarray:
        r = self._residual_ratio(kind, rf)
        if r is None:
            return np.full(s_frac.shape, float(rf))
        peak = 1.0 / rf  # strength / unreduced strength
        now = peak + s_frac * (r - peak)
        with np.errstate(divide="ignore"):
            return np.where(now > 0, 1.0 / np.where(now > 0, now, 1.0), np.inf)

    def factors(self, t, peeq, rfc, rff):
        peeq = np.asarray(peeq, dtype=float)
        if t < 0:  # gravity balance: unreduced
            return np.ones(peeq.shape[0]), np.ones(peeq.shape[0])
        st = self.settings
        frac = np.clip((peeq - st.peeq_start) / (st.peeq_end - st.peeq_start), 0.0, 1.0)
        return self._factor(frac, "c", float(rfc)), self._factor(frac, "phi", float(rff))


@hookimpl
def pfemkit_weakening(name):
    if name == StrainSoftening.name:
        return StrainSoftening
