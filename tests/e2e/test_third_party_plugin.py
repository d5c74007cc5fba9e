"""The example third-party plugin (examples/plugins/pfemkit-tresca), installed as a separate
distribution: discovered through its entry point and used by `pfemkit fos`."""

import importlib
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO, last_json, run_pfemkit, write_scene

PACKAGE = REPO / "examples" / "plugins" / "pfemkit-tresca"
SCENE = PACKAGE / "scene.toml"
RHO, G, H = 2000.0, 9.81, 5.0  # the example scene's cut
# Tresca vertical cut, gamma H / c at collapse: 3.7752 (static bound) to 3.7776 (kinematic bound)
# (Kammoun, Pastor, Smaoui & Pastor 2010, IJNAMG 34).
N_CUT = 3.776


def _pip(source, target, *extra):
    cmd = [
        sys.executable,
        "-m",
        "pip",
        "install",
        "--no-deps",
        "--no-input",
        "--disable-pip-version-check",
        "--target",
        str(target),
        *extra,
        str(source),
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The example package installed into a temporary folder put on the path of this process and of
    the commands it starts, built from a copy of its source: the source tree and the environment
    running the tests are left as they were."""
    before = _environment()
    source = tmp_path_factory.mktemp("tresca-src") / "pfemkit-tresca"
    shutil.copytree(PACKAGE, source, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    site = tmp_path_factory.mktemp("tresca-site")
    proc = _pip(source, site, "--no-build-isolation")
    if proc.returncode != 0:
        # setuptools < 70.1 builds wheels only with the `wheel` package, which a bare venv lacks;
        # then let pip provide the build requirements (from the configured, possibly local, index)
        retry = _pip(source, site)
        assert retry.returncode == 0, proc.stderr[-2000:] + "\n---\n" + retry.stderr[-2000:]
    patch = pytest.MonkeyPatch()
    patch.syspath_prepend(str(site))
    patch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(site), os.environ.get("PYTHONPATH", "")])))
    importlib.import_module("pfemkit_tresca.tresca_cutoff")
    yield before
    patch.undo()


def _environment() -> str:
    """The distributions of the environment running the tests (not counting PYTHONPATH)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "list", "--format=freeze", "--disable-pip-version-check"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


@pytest.mark.slow
def test_the_install_leaves_the_source_tree_and_the_environment_alone(installed):
    assert not (PACKAGE / "build").exists() and not list(PACKAGE.glob("*.egg-info"))
    assert _environment() == installed


def fos(scene, *overrides):
    args = ["fos", scene, "--json", "--no-files"]
    for o in overrides:
        args += ["--set", o]
    proc = run_pfemkit(*args)
    assert proc.returncode == 0, proc.stderr
    out = last_json(proc.stdout)
    assert out["found"], out
    return out


@pytest.mark.slow
def test_listed_with_its_distribution(installed):
    proc = run_pfemkit("plugins", "--json")
    assert proc.returncode == 0, proc.stderr
    out = last_json(proc.stdout)
    assert "tresca-tension-cutoff" in out["material"]
    assert out["distributions"]["material"]["tresca-tension-cutoff"] == "pfemkit-tresca"


@pytest.mark.slow
def test_cones_are_tresca_and_the_cutoff(installed):
    from pfemkit_tresca.tresca_cutoff import TrescaTensionCutoff

    c, T, rf = 3.0e4, 8.0e3, 1.6
    law = TrescaTensionCutoff(TrescaTensionCutoff.Settings(c=c, tension_cutoff=T))
    theta = np.linspace(0, np.pi, 7)

    def states(p, R):
        return np.column_stack([p + R * np.cos(2 * theta), p - R * np.cos(2 * theta), R * np.sin(2 * theta)])

    rfs = np.full(theta.size, rf)
    c_r, T_r = c / rf, T / rf
    # on the Tresca circle (radius c_r) with σ1 = p + R below the cut-off
    on_tresca = states(-5 * c_r, c_r)
    np.testing.assert_allclose(law.yield_function(on_tresca, rfs, rfs), 0.0, atol=1e-9 * c)
    # σ1 = T_r exactly, inside the Tresca circle
    on_cutoff = states(T_r - 0.5 * c_r, 0.5 * c_r)
    np.testing.assert_allclose(law.yield_function(on_cutoff, rfs, rfs), 0.0, atol=1e-9 * c)
    assert np.all(law.yield_function(states(T_r - 0.5 * c_r + 0.01 * c_r, 0.5 * c_r), rfs, rfs) > 0)
    assert np.all(law.yield_function(states(-5 * c_r, 0.99 * c_r), rfs, rfs) < 0)
    # friction plays no part
    np.testing.assert_array_equal(law.yield_function(on_tresca, rfs, 3 * rfs), law.yield_function(on_tresca, rfs, rfs))


@pytest.mark.slow
def test_vertical_cut_against_limit_analysis(installed):
    """Without a cut-off (T ≫ c) the cut fails at γH/c near 3.776; at max_area 0.25 the mixed
    element is 3.8 % above it (3.99 at 0.5, 3.90 at 0.1: converging from above)."""
    c = 4.0e4
    out = fos(SCENE, "material.tension_cutoff=1e9", "mesh.max_area=0.25")
    assert out["material"] == "tresca-tension-cutoff"
    n = out["fos"] * RHO * G * H / c
    assert N_CUT < n < 1.05 * N_CUT
    # the example as shipped: a 5 kPa cut-off (also reduced by RF) lowers the factor of safety
    shipped = fos(SCENE)
    assert shipped["bracket"][1] < out["bracket"][0] * 0.8


@pytest.mark.slow
def test_case2_slope_matches_mohr_coulomb_at_phi_zero(installed, tmp_path):
    """Tresca with an inactive cut-off is Mohr–Coulomb at φ = 0: the same FOS to the bisection tolerance."""
    base = {
        "geometry": {"slope": {"La": 7.0, "Lb": 20.0, "Lc": 2.0, "Ld": 5.0, "Le": 5.0}},
        "mesh": {"max_area": 0.5},
        "solver": {"backend": "clarabel"},
    }
    soil = {"E": 3.0e7, "nu": 0.2, "rho": 1850.0, "c": 2.0e4}
    tresca = write_scene(
        tmp_path / "tresca.toml", {**base, "material": {"law": "tresca-tension-cutoff", **soil, "tension_cutoff": 1e9}}
    )
    mc = write_scene(tmp_path / "mc.toml", {**base, "material": {"law": "mohr-coulomb", **soil, "phi": 0.0}})
    a, b = fos(tresca), fos(mc)
    tol = a["tolerance"]
    assert abs(a["fos"] - b["fos"]) <= tol
    assert a["bracket"][0] <= b["bracket"][1] and b["bracket"][0] <= a["bracket"][1]
    # a cut-off that bites (σ1 ≤ 0) lowers the factor of safety
    no_tension = fos(tresca, "material.tension_cutoff=0.0")
    assert no_tension["bracket"][1] < a["bracket"][0]
