"""Staged weakening: RFC and RFF piecewise linear in time through a list of stages.

    [weakening]
    law = "ramp"
    stages = [{t = 0, rfc = 1.5, rff = 1.5}, {t = 280, rfc = 1.98, rff = 1.90}]

Between stages the factors are interpolated linearly; before the first stage time they
hold the first stage's values and after the last stage the last ones; during the gravity
balance (t < 0) the strength is unreduced. The schedule gives the factors outright: the
scene's [reduction] factors are not used by this law.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field, field_validator

from pfemkit.plugin.contracts import PluginSettings, WeakeningLaw
from pfemkit.plugin.hookspecs import hookimpl


class Stage(PluginSettings):
    t: float = Field(ge=0.0, description="time after the gravity balance, s")
    rfc: float = Field(gt=0.0, description="cohesion reduction factor at t: c / rfc")
    rff: float = Field(gt=0.0, description="friction reduction factor at t: tan(phi) / rff")


class RampSettings(PluginSettings):
    stages: list[Stage] = Field(min_length=1, description="(t s, rfc, rff) points, t strictly increasing")

    @field_validator("stages")
    @classmethod
    def _increasing(cls, stages):
        for i in range(1, len(stages)):
            if stages[i].t <= stages[i - 1].t:
                raise ValueError(
                    f"stage times must increase: stage {i} has t = {stages[i].t:g} s after t = {stages[i - 1].t:g} s"
                )
        return stages


class Ramp(WeakeningLaw):
    name = "ramp"
    Settings = RampSettings

    def __init__(self, settings):
        super().__init__(settings)
        st = settings.stages
        self._t = np.array([s.t for s in st])
        self._rfc = np.array([s.rfc for s in st])
        self._rff = np.array([s.rff for s in st])

    def at(self, t: float) -> tuple[float, float]:
        """(rfc, rff) at time t (s); np.interp holds the end values outside the stages."""
        return float(np.interp(t, self._t, self._rfc)), float(np.interp(t, self._t, self._rff))

    def changes_until(self) -> float:
        return float(self._t[-1])

    def factors(self, t, peeq, rfc, rff):
        n = np.shape(peeq)[0]
        if t < 0:
            return np.ones(n), np.ones(n)
        a, b = self.at(t)
        return np.full(n, a), np.full(n, b)


@hookimpl
def pfemkit_weakening(name):
    if name == Ramp.name:
        return Ramp
