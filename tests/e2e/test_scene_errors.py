"""Invalid scenes: exit status 2 and one message naming the file and the key, never a traceback."""

import tomllib

import pytest
from conftest import REPO, run_pfemkit, write_scene

from pfemkit.app import cli

CASE2 = tomllib.loads((REPO / "examples" / "case2.toml").read_text())


def scene_file(tmp_path, **changes):
    """Case 2 with sections replaced (a dict) or removed (None)."""
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in CASE2.items()}
    for section, value in changes.items():
        if value is None:
            data.pop(section)
        else:
            data[section] = value
    return write_scene(tmp_path / "scene.toml", data)


BOWTIE = {"polygon": [[0, 0], [10, 10], [10, 0], [0, 10]]}

CASES = {
    # name: (scene changes, --set overrides, substrings the message must contain)
    "nu out of range": ({}, ["material.nu=0.6"], ["material.nu must be in [0, 0.5)", "0.6"]),
    "self-intersecting polygon": ({"geometry": BOWTIE}, [], ["geometry", "polygon", "not simple"]),
    "unknown material": ({}, ["material.law=granite"], ["material.law", "'granite'", "'mohr-coulomb'"]),
    "unknown backend": ({}, ["solver.backend=abacus"], ["solver.backend", "'abacus'", "'clarabel'"]),
    "non-numeric value": ({}, ["material.E=abc"], ["material.E must be a number", "'abc'"]),
    "missing section": ({"material": None}, [], ["missing section [material]"]),
    "unknown key": ({}, ["mesh.max_aera=0.5"], ["unknown key mesh.max_aera"]),
    "unknown plugin key": ({}, ["material.cohesion=5e3"], ["unknown key material.cohesion"]),
    "plugin key out of range": ({}, ["material.phi=95"], ["material.phi must be in [0, 90)"]),
    "missing key": ({"mesh": {}}, [], ["missing key mesh.max_area"]),
}


@pytest.mark.parametrize("command", ["validate", "fos"])
@pytest.mark.parametrize("name", list(CASES))
def test_invalid_scene_exits_2_naming_key_and_file(tmp_path, capsys, name, command):
    changes, overrides, expected = CASES[name]
    path = scene_file(tmp_path, **changes)
    argv = [command, str(path)] + [f"--set={o}" for o in overrides]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert str(path) in err
    for text in expected:
        assert text in err
    assert "Traceback" not in err


def test_missing_file(tmp_path, capsys):
    missing = tmp_path / "nowhere.toml"
    assert cli.main(["fos", str(missing), "--json"]) == 2
    captured = capsys.readouterr()
    assert f"scene file not found: {missing}" in captured.err
    assert captured.out == ""  # no JSON line on failure


def test_not_toml(tmp_path, capsys):
    path = tmp_path / "broken.toml"
    path.write_text("[mesh\nmax_area = 1\n")
    assert cli.main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "not valid TOML" in err


@pytest.mark.slow
def test_subprocess_exit_status_and_clean_stderr(tmp_path):
    """The real entry point (`python -m pfemkit`) maps SceneError to exit 2 without a traceback."""
    path = scene_file(tmp_path)
    proc = run_pfemkit("fos", path, "--set", "material.nu=0.6", "--json")
    assert proc.returncode == 2
    assert "material.nu must be in [0, 0.5)" in proc.stderr and str(path) in proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""
