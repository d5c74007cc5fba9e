"""The installed package works outside the source tree (every subpackage and data file shipped).

Run from a temporary folder so that the imported `pfemkit` is the installed one, not the
checkout the tests run in.
"""

from __future__ import annotations

import json
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _run(args, cwd):
    return subprocess.run([sys.executable, *args], cwd=cwd, capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_every_module_imports_from_the_installed_package(tmp_path):
    names = [m.name for m in pkgutil.walk_packages([str(REPO / "pfemkit")], prefix="pfemkit.")]
    names += [m.name for m in pkgutil.walk_packages([str(REPO / "pfemkit_plugins")], prefix="pfemkit_plugins.")]
    names = [n for n in names if not n.endswith("__main__")]  # importing it runs the command line
    assert "pfemkit.app.commands.run" in names and "pfemkit_plugins.conic.clarabel_backend" in names
    code = "import importlib, sys\nfor n in sys.argv[1:]:\n    importlib.import_module(n)\nprint('ok')"
    res = _run(["-c", code, *names], tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]


@pytest.mark.slow
def test_cli_runs_the_embedded_default_scene_from_elsewhere(tmp_path):
    res = _run(["-m", "pfemkit", "validate", "--json", str(REPO / "examples" / "case2.toml")], tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    res = _run(
        ["-m", "pfemkit", "fos", "--set", "mesh.max_area=2.0", "--set", "material.psi=30", "--no-files", "--json"],
        tmp_path,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["found"] and 1.5 < out["fos"] < 2.5
