"""A resumed Newton run repeats the uninterrupted one where the substitute path engages before the
interruption: what Newton learns from one increment (start the next on the substitute path) is in
the run state and its checkpoint (`RunState.backend_state`), not on the backend object."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pfemkit.app.cli import main
from pfemkit.app.history import read as read_history
from pfemkit.engine import checkpoint
from pfemkit_plugins.newton.backend import SUBSTITUTE_FIRST

CASE2 = Path(__file__).resolve().parents[2] / "examples" / "case2.toml"
# coarse (71 triangles), weakened so that the body moves; a direct attempt cut at 5 iterations,
# so that step 1 needs the substitute path and 'auto' starts step 2 there
SCENE = [
    "--set",
    "mesh.max_area=2.0",
    "--set",
    "reduction.rfc=3",
    "--set",
    "reduction.rff=3",
    "--set",
    "output.plots=false",
    "--set",
    "output.vtu=false",
    "--set",
    "solver.backend=newton",
    "--set",
    "solver.dynamic_max_iter=5",
]
FIELDS = ("nodes", "triangles", "sigma", "velocity", "displacement", "peeq", "t", "step")

pytestmark = pytest.mark.slow  # three short Newton runs: about 20 s on a quiet 2-core machine


def run_cli(*args):
    return main(["run", str(CASE2), *SCENE, *args])


def same_state(a_dir, b_dir) -> bool:
    a = np.load(Path(a_dir) / checkpoint.FILE)
    b = np.load(Path(b_dir) / checkpoint.FILE)
    for k in FIELDS:
        x, y = np.asarray(a[k], float), np.asarray(b[k], float)
        if x.shape != y.shape or np.max(np.abs(x - y)) > 1e-8 * max(np.max(np.abs(x)), 1e-300):
            return False
    return True


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    straight = tmp_path_factory.mktemp("straight")
    assert run_cli("--set", "time.t_end=1.0", "--out", str(straight)) == 0
    half = tmp_path_factory.mktemp("half")
    assert run_cli("--set", "time.t_end=0.5", "--out", str(half)) == 0
    return straight, half


def test_resumed_newton_run_equals_the_uninterrupted_one(runs, tmp_path):
    straight, half = runs
    state, scene, frames = checkpoint.read(half)
    assert state.step == 1
    # the substitute path engaged in step 1, and the checkpoint says so
    assert bool(state.backend_state[SUBSTITUTE_FIRST])
    resumed = tmp_path / "resumed"
    checkpoint.write(resumed, state, scene, frames)
    (resumed / "history.csv").write_bytes((half / "history.csv").read_bytes())
    assert main(["run", "--resume", str(resumed), "--set", "time.t_end=1.0"]) == 0
    a, b = read_history(straight / "history.csv"), read_history(resumed / "history.csv")
    assert a["step"] == b["step"] == [0, 1, 2]
    assert a["solver_iterations"] == b["solver_iterations"]  # the same path, iteration for iteration
    assert same_state(straight, resumed)
    back, _, _ = checkpoint.read(resumed)
    assert back.backend_state.keys() == checkpoint.read(straight)[0].backend_state.keys()


def test_without_the_backend_state_the_resumed_run_takes_another_path(runs, tmp_path):
    """The control: the same checkpoint with its backend state dropped resumes on the direct path
    first, so step 2 costs other iterations: the test above would see a missing state."""
    straight, half = runs
    state, scene, frames = checkpoint.read(half)
    forgetful = tmp_path / "forgetful"
    checkpoint.write(forgetful, replace(state, backend_state={}), scene, frames)
    (forgetful / "history.csv").write_bytes((half / "history.csv").read_bytes())
    assert main(["run", "--resume", str(forgetful), "--set", "time.t_end=1.0"]) == 0
    a, b = read_history(straight / "history.csv"), read_history(forgetful / "history.csv")
    assert a["step"] == b["step"] == [0, 1, 2]
    assert a["solver_iterations"][:2] == b["solver_iterations"][:2]
    assert a["solver_iterations"][2] != b["solver_iterations"][2]


def test_backend_state_round_trips_through_a_checkpoint(runs, tmp_path):
    state, scene, frames = checkpoint.read(runs[1])
    extra = {"x.vector": np.arange(3.0), "x.flag": np.asarray(False), "x.scalar": np.asarray(2.5)}
    checkpoint.write(tmp_path, replace(state, backend_state=extra), scene, frames)
    back = checkpoint.read(tmp_path)[0].backend_state
    assert back.keys() == extra.keys()
    for k, v in extra.items():
        np.testing.assert_array_equal(back[k], v)
