"""pfemkit: the particle finite element method (PFEM) for landslides, from the factor of safety
of a slope through its failure to the deposit.

The public API (`docs/api.md`): `load_scene`, `factor_of_safety`, `run`, `resume`, `sweep`
and their typed results.
"""

from importlib.metadata import PackageNotFoundError, version

from pfemkit.app.api import factor_of_safety, load_scene, resume, run, sweep
from pfemkit.app.results import FactorOfSafety, RunResult
from pfemkit.app.scene import LoadedScene
from pfemkit.errors import NumericalFailure, SceneError

try:
    __version__ = version("pfemkit")
except PackageNotFoundError:  # a source tree that is not installed
    __version__ = "0+unknown"

__all__ = [
    "FactorOfSafety",
    "LoadedScene",
    "NumericalFailure",
    "RunResult",
    "SceneError",
    "__version__",
    "factor_of_safety",
    "load_scene",
    "resume",
    "run",
    "sweep",
]
