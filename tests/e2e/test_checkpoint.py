"""Checkpoints: complete state, atomic files, resume == uninterrupted, Ctrl-C."""

from pathlib import Path

import numpy as np
import pytest

from pfemkit.app.build import build_loop
from pfemkit.app.cli import main
from pfemkit.app.history import read as read_history
from pfemkit.app.scene import load_scene
from pfemkit.engine import checkpoint, dynamics
from pfemkit.errors import SceneError

CASE2 = Path(__file__).resolve().parents[2] / "examples" / "case2.toml"
# weakened so that the body moves, remeshing every step: the checkpoint must carry the mesh
SCENE = [
    "--set",
    "mesh.max_area=1.0",
    "--set",
    "reduction.rfc=3",
    "--set",
    "reduction.rff=3",
    "--set",
    "output.plots=false",
    "--set",
    "output.vtu=false",
]
FIELDS = ("nodes", "triangles", "sigma", "velocity", "displacement", "peeq", "t", "step")


def run_cli(*args):
    return main(["run", str(CASE2), *SCENE, *args])


def assert_same_state(a_dir, b_dir):
    a = np.load(Path(a_dir) / checkpoint.FILE)
    b = np.load(Path(b_dir) / checkpoint.FILE)
    for k in FIELDS:
        x, y = np.asarray(a[k], float), np.asarray(b[k], float)
        assert x.shape == y.shape, k
        scale = max(np.max(np.abs(x)), 1e-300)
        assert np.max(np.abs(x - y)) <= 1e-8 * scale, k


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    out = tmp_path_factory.mktemp("straight")
    assert run_cli("--set", "time.t_end=2.0", "--out", str(out)) == 0
    return out


@pytest.mark.slow
def test_resume_equals_uninterrupted(straight, tmp_path, capsys):
    assert run_cli("--set", "time.t_end=1.0", "--out", str(tmp_path)) == 0
    state, _, _ = checkpoint.read(tmp_path)
    assert state.step == 2 and state.stop_reason == "t_end"
    # the scene file without the first run's --set: the checkpointed scene is used, with a warning
    capsys.readouterr()
    assert main(["run", str(CASE2), "--resume", str(tmp_path), "--set", "time.t_end=2.0"]) == 0
    warning = capsys.readouterr().err
    assert "[mesh]" in warning and "[reduction]" in warning and "[time]" not in warning
    assert_same_state(straight, tmp_path)
    a, b = read_history(straight / "history.csv"), read_history(tmp_path / "history.csv")
    assert a["step"] == b["step"] == [0, 1, 2, 3, 4]
    np.testing.assert_allclose(b["mean_velocity"], a["mean_velocity"], rtol=1e-8)


@pytest.mark.slow
def test_ctrl_c_writes_checkpoint_then_resume_matches(straight, tmp_path, monkeypatch, capsys):
    real = dynamics.advance
    calls = {"n": 0}

    def interrupted(loop, state):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(loop, state)

    monkeypatch.setattr(dynamics, "advance", interrupted)
    assert run_cli("--set", "time.t_end=2.0", "--set", "output.checkpoint_every=100", "--out", str(tmp_path)) == 130
    assert f"--resume {tmp_path}" in capsys.readouterr().err
    state, _, _ = checkpoint.read(tmp_path)
    assert state.step == 2  # the last completed step, although checkpoint_every is 100
    monkeypatch.setattr(dynamics, "advance", real)
    assert main(["run", "--resume", str(tmp_path)]) == 0  # the stored scene has t_end = 2
    assert_same_state(straight, tmp_path)


def test_state_round_trip_and_atomic_write(tmp_path):
    loop = build_loop(load_scene(CASE2, ["mesh.max_area=2.0", "remesh.enabled=false"]))
    state, _ = dynamics.gravity_balance(loop)
    data = {"file": "x.toml", "data": {"name": "x"}}
    checkpoint.write(tmp_path, state, data, [(0.0, "frame_00000.vtu")])
    assert not list(tmp_path.glob("*.tmp"))
    back, scene, frames = checkpoint.read(tmp_path)
    assert scene == data and frames == [(0.0, "frame_00000.vtu")]
    for k, v in state.to_arrays().items():
        np.testing.assert_array_equal(back.to_arrays()[k], v)
    assert isinstance(back.t, float) and isinstance(back.step, int) and isinstance(back.stop_reason, str)


def test_resume_without_checkpoint_is_a_scene_error(tmp_path):
    with pytest.raises(SceneError, match="no checkpoint.npz"):
        checkpoint.read(tmp_path)
    assert main(["run", "--resume", str(tmp_path)]) == 2
    assert main(["run", "--resume", str(tmp_path), "--out", str(tmp_path / "elsewhere")]) == 2
