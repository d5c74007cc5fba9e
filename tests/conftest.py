"""Shared helpers of the kernel tests: scenes from dicts, models, the command line in a subprocess."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    return repr(float(v)) if isinstance(v, float) else str(v)


def write_scene(path: Path, data: dict) -> Path:
    """Write a scene dict (top-level scalars, then one table per section) as TOML."""
    lines = [f"{k} = {toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for section, keys in data.items():
        if isinstance(keys, dict):
            lines.append(f"\n[{section}]")
            lines += [f"{k} = {toml_value(v)}" for k, v in keys.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def model_from(data: dict):
    """The `Model` of a scene given as a dict (validated and resolved as a file would be)."""
    from pfemkit.app.build import build_model
    from pfemkit.app.scene import load_data

    return build_model(load_data(data, "<test>"))


def run_pfemkit(*args, cwd=None, timeout=300) -> subprocess.CompletedProcess:
    """`python -m pfemkit ARGS` in a fresh interpreter."""
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    return subprocess.run(
        [sys.executable, "-m", "pfemkit", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=timeout,
    )


def last_json(stdout: str) -> dict:
    return json.loads(stdout.strip().splitlines()[-1])


@pytest.fixture
def column_data():
    """A 4 m × 10 m elastic column: rollers on the sides, fixed base (the default BCs)."""
    return {
        "geometry": {"polygon": [[0, 0], [4, 0], [4, 10], [0, 10]]},
        "mesh": {"max_area": 0.5},
        "material": {"law": "mohr-coulomb", "E": 1.0e7, "nu": 0.3, "rho": 2000.0, "c": 1.0e9, "phi": 0.0},
        "gravity": {"g": 9.81},
    }


# backends whose Python package can be missing: the package each one imports
BACKEND_LIBRARIES = {"cvxpy": "cvxpy", "osqp": "osqp", "clarabel": "clarabel"}


def require_backend(backend: str) -> None:
    """Skip, saying why, when a backend's library or plugin is not installed."""
    if backend in BACKEND_LIBRARIES:
        lib = BACKEND_LIBRARIES[backend]
        pytest.importorskip(lib, reason=f"backend {backend!r} needs the {lib} package")
    from pfemkit.errors import SceneError
    from pfemkit.plugin import registry

    try:
        registry.load("solver", backend)
    except SceneError as exc:
        pytest.skip(f"backend {backend!r} is not available: {exc}")


def ngon_bound(n: int = 24, phi_deg: float = 30.0) -> float:
    """1 − r: the polygon contains the Mohr–Coulomb disc with c cos(π/n) and sin φ' = cos(π/n) sin φ,
    so strength and FOS are low by at most 1 − r, r = min(cos(π/n), tan φ'/tan φ) (docs/backends.md)."""
    k = math.cos(math.pi / n)
    phi = math.radians(phi_deg)
    r = k if phi_deg == 0 else min(k, math.tan(math.asin(k * math.sin(phi))) / math.tan(phi))
    return 1.0 - r
