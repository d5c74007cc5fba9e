"""Solver libraries and unused plugins are imported only when a scene names them.

Each case runs in a fresh interpreter (`sys.executable -c`), loads a tiny static scene,
builds the model, solves one increment and lists which of the given modules ended up in
`sys.modules`.
"""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
UNUSED_PLUGINS = ["pfemkit_plugins.remesher.alpha_shape", "pfemkit_plugins.mapper.element_mapper"]

SCRIPT = """
import json, sys
from pfemkit.app.scene import load_scene
from pfemkit.app.build import build_model
model = build_model(load_scene("examples/case2.toml", ["mesh.max_area=2.0", 'solver.backend="{backend}"']))
result = model.backend.solve(model.increment(1.0, 1.0))
print(json.dumps({{"status": result.status, "loaded": [m for m in {modules!r} if m in sys.modules]}}))
"""


def loaded_after_solve(backend: str, modules: list[str]) -> list[str]:
    code = SCRIPT.format(backend=backend, modules=modules)
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    answer = json.loads(out.stdout.strip().splitlines()[-1])
    assert answer["status"] == "solved"
    return answer["loaded"]


@pytest.mark.slow
def test_clarabel_loads_no_other_solver_or_plugin():
    modules = [
        "cvxpy",
        "osqp",
        "pfemkit_plugins.conic.cvxpy_backend",
        "pfemkit_plugins.conic.osqp_backend",
        *UNUSED_PLUGINS,
    ]
    assert loaded_after_solve("clarabel", modules) == []


@pytest.mark.slow
def test_newton_loads_no_conic_solver():
    if importlib.util.find_spec("pfemkit_plugins.newton.backend") is None:
        pytest.skip("pfemkit_plugins/newton/backend.py does not exist yet")
    modules = ["clarabel", "cvxpy", "osqp", "pfemkit_plugins.conic.clarabel_backend", *UNUSED_PLUGINS]
    assert loaded_after_solve("newton", modules) == []


@pytest.mark.slow
def test_cvxpy_loads_no_other_backend():
    pytest.importorskip("cvxpy")
    # not "osqp" itself: `import cvxpy` imports every installed solver package (cvxpy's
    # defines.INSTALLED_SOLVERS is computed at import), osqp and scs included
    modules = ["pfemkit_plugins.conic.osqp_backend", "pfemkit_plugins.conic.clarabel_backend", *UNUSED_PLUGINS]
    assert loaded_after_solve("cvxpy", modules) == []


@pytest.mark.slow
def test_kernel_imports_no_solver_library():
    """Every kernel module (commands included) imports without clarabel, cvxpy or osqp."""
    code = """
import importlib, json, pkgutil, sys
import pfemkit, pfemkit.app.commands
names = [m.name for m in pkgutil.walk_packages(pfemkit.__path__, "pfemkit.") if not m.name.endswith("__main__")]
for name in names:
    importlib.import_module(name)
print(json.dumps([m for m in ("clarabel", "cvxpy", "osqp") if m in sys.modules]))
"""
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


@pytest.mark.slow
def test_a_static_solve_loads_no_point_search_or_plotting():
    # scipy.spatial (a quarter of a second to import) is for locating points and remeshing, matplotlib
    # for figures: a factor of safety or a gravity balance needs neither
    assert loaded_after_solve("clarabel", ["scipy.spatial", "matplotlib"]) == []
