"""Bad `[water]`, `[[loads]]`, `[seismic]`, `[boundary]`, `material.rho` and `rho_sat` input: exit 2 naming the key."""

import tomllib

import pytest
from conftest import REPO, write_scene

from pfemkit.app import cli

CASE1 = tomllib.loads((REPO / "examples" / "case1.toml").read_text())
WATER = {"phreatic": [[0, 12], [12, 12], [32, 5], [45, 5]], "rho_w": 1000.0}
CREST = {"from": [0.0, 15.0], "to": [12.0, 15.0], "q": 20000.0}

CASES = {
    # name: (sections added, --set overrides, substrings of the message)
    "phreatic short of the domain": (
        {"water": {"phreatic": [[5, 12], [45, 5]]}},
        [],
        ["water.phreatic", "spans x = 5 to 45", "x = 0 to 45"],
    ),
    "phreatic x not increasing": (
        {"water": {"phreatic": [[0, 12], [20, 5], [10, 5], [45, 5]]}},
        [],
        ["water.phreatic", "x must increase"],
    ),
    "phreatic one point": ({"water": {"phreatic": [[0, 12]]}}, [], ["water.phreatic", "at least two"]),
    "negative rho_w": ({"water": WATER}, ["water.rho_w=-1000"], ["water.rho_w must be in [0, 100000]"]),
    "rho_sat below rho": ({}, ["material.rho_sat=1500"], ["material.rho_sat", "must not be below rho"]),
    "rho given as a unit weight": (
        {},
        ["material.rho=20"],
        ["material.rho must be in [100, 100000] (got 20)", "not a unit weight", "2039 kg/m³"],
    ),
    "region rho given as a unit weight": (
        {"regions": [{"name": "base", "polygon": [[0, 0], [45, 0], [45, 3], [0, 3]], "material": {"rho": 19.0}}]},
        [],
        ["regions.0.material.rho must be in [100, 100000] (got 19.0)", "not a unit weight", "1937 kg/m³"],
    ),
    "unknown water key": ({"water": WATER}, ["water.level=3"], ["unknown key water.level"]),
    "load point off the boundary": (
        {"loads": [{**CREST, "from": [5.0, 10.0]}]},
        [],
        ["loads.0.from", "(5, 10)", "boundary"],
    ),
    "second load point off": ({"loads": [CREST, {**CREST, "to": [12.0, 16.0]}]}, [], ["loads.1.to"]),
    "load with q and traction": (
        {"loads": [{**CREST, "traction": [0.0, -1.0]}]},
        [],
        ["loads.0", "exactly one of 'q'"],
    ),
    "load without a value": (
        {"loads": [{"from": [0.0, 15.0], "to": [12.0, 15.0]}]},
        [],
        ["loads.0", "exactly one of 'q'"],
    ),
    "load without to": ({"loads": [{"from": [0.0, 15.0], "q": 1.0}]}, [], ["missing key loads.0.to"]),
    "kh out of range": ({}, ["seismic.kh=1.5"], ["seismic.kh must be in [-1, 1]"]),
    "kv out of range": ({}, ["seismic.kv=-1"], ["seismic.kv must be in (-1, 1]"]),
    "unknown sides": ({}, ["boundary.sides=free"], ["boundary.sides", "'roller' or 'fixed'", "'free'"]),
    "unknown base": ({}, ["boundary.base=hinged"], ["boundary.base", "'fixed' or 'roller'", "'hinged'"]),
}


@pytest.mark.parametrize("command", ["validate", "fos"])
@pytest.mark.parametrize("name", list(CASES))
def test_bad_site_input_exits_2_naming_the_key(tmp_path, capsys, name, command):
    sections, overrides, expected = CASES[name]
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in CASE1.items()}
    data.update(sections)
    path = write_scene(tmp_path / "scene.toml", data)
    assert cli.main([command, str(path)] + [f"--set={o}" for o in overrides]) == 2
    err = capsys.readouterr().err
    assert str(path) in err
    for text in expected:
        assert text in err, err
    assert "Traceback" not in err


def test_valid_site_sections_validate(tmp_path, capsys):
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in CASE1.items()}
    data.update({"water": WATER, "loads": [CREST], "seismic": {"kh": 0.1}, "boundary": {"sides": "fixed"}})
    data["material"]["rho_sat"] = 2100.0
    path = write_scene(tmp_path / "scene.toml", data)
    assert cli.main(["validate", str(path)]) == 0
