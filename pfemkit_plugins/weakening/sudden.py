"""Sudden weakening (the seed's default): the scene's [reduction] factors from the first dynamic step on.

Before the dynamic phase (t < 0, i.e. during the gravity balance) the strength is the
unreduced one; a scene without a [weakening] section uses this law.
"""

from __future__ import annotations

import numpy as np

from pfemkit.plugin.contracts import PluginSettings, WeakeningLaw
from pfemkit.plugin.hookspecs import hookimpl


class SuddenSettings(PluginSettings):
    """No keys: the factors are the scene's [reduction] rfc and rff."""


class Sudden(WeakeningLaw):
    name = "sudden"
    Settings = SuddenSettings

    def factors(self, t, peeq, rfc, rff):
        n = np.shape(peeq)[0]
        if t < 0:
            return np.ones(n), np.ones(n)
        return np.full(n, float(rfc)), np.full(n, float(rff))


@hookimpl
def pfemkit_weakening(name):
    if name == Sudden.name:
        return Sudden
