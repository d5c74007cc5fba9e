"""`pfemkit compare`: one scene on several backends, differences against the first.

clarabel and cvxpy (with its default solver, Clarabel) build the same SOCP, so their
answers agree to the interior-point tolerance: a real check of the difference columns,
not only of the table's shape.
"""

import json

import pytest
from conftest import REPO

from pfemkit.app.cli import main

CASE2 = str(REPO / "examples" / "case2.toml")
COARSE = ["--set", "mesh.max_area=1.0", "--set", "material.psi=30.0"]


def _json(capsys) -> dict:
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


@pytest.mark.parametrize("mode", ["static", "steps"])
def test_static_and_steps_agree_between_the_two_conic_backends(capsys, mode):
    assert (
        main(["compare", CASE2, "--backends", "clarabel,cvxpy", "--mode", mode, "--steps", "2", *COARSE, "--json"]) == 0
    )
    out = _json(capsys)
    assert out["mode"] == mode and out["reference"] == "clarabel"
    ref, other = out["backends"]
    assert ref["status"] == other["status"] == "solved"
    assert "max_dsigma" not in ref  # the reference is not compared with itself
    assert other["compared_steps"] == (1 if mode == "static" else 2)
    assert other["max_dsigma_rel"] < 1e-6 and other["max_du_rel"] < 1e-6


def test_fos_mode_reports_fos_bracket_and_difference(capsys):
    assert main(["compare", CASE2, "--backends", "clarabel,cvxpy", *COARSE, "--json"]) == 0
    text, last = capsys.readouterr().out.strip().rsplit("\n", 1)
    assert "FOS" in text.splitlines()[0]  # the table on stdout before the JSON line
    rows = json.loads(last)["backends"]
    for r in rows:
        lo, hi = r["bracket"]
        assert lo <= r["fos"] <= hi and hi - lo <= 0.005
        assert r["solves"] >= 2 and r["wall_s"] > 0
    assert abs(rows[1]["dfos"]) <= 0.005 and rows[1]["dfos"] == pytest.approx(rows[1]["fos"] - rows[0]["fos"])


def test_per_backend_override_and_failure_exit_3(capsys):
    # an interior-point limit of 2 iterations only for the second backend: it breaks down, the first still runs
    code = main(
        [
            "compare",
            CASE2,
            "--backends",
            "clarabel,cvxpy",
            "--mode",
            "static",
            *COARSE,
            "--set",
            "cvxpy:solver.solver_options={max_iter = 2}",
            "--json",
        ]
    )
    captured = capsys.readouterr()
    out = json.loads(captured.out.strip().splitlines()[-1])
    assert code == 3
    assert out["backends"][0]["status"] == "solved"
    assert out["backends"][1]["status"] == "failed" and out["backends"][1]["error"]
    assert "numerical failure in cvxpy" in captured.err


@pytest.mark.parametrize(
    "argv",
    [
        ["--backends", "clarabel,no-such-backend"],
        ["--backends", "clarabel", "--set", "osqp:solver.n_sides=8"],  # backend not compared
        ["--backends", "clarabel,cvxpy", "--set", "cvxpy:solver.no_such_key=1"],
        ["--backends", ","],
    ],
)
def test_bad_arguments_exit_2(capsys, argv):
    assert main(["compare", CASE2, "--mode", "static", *argv]) == 2
    assert "error" in capsys.readouterr().err


def test_steps_mode_without_a_time_section_exits_2_naming_it(tmp_path, capsys):
    import tomllib

    from conftest import write_scene

    data = tomllib.loads((REPO / "examples" / "case2.toml").read_text())
    del data["time"]
    scene = write_scene(tmp_path / "no_time.toml", data)
    assert main(["compare", str(scene), "--mode", "steps", "--backends", "clarabel"]) == 2
    err = capsys.readouterr().err
    assert "[time]" in err and "no_time.toml" in err
