"""Sweeps: grid parsing, local pool == serial, rerun skips, failed points, Dask cluster, run + MI."""

import csv
import json
from pathlib import Path

import pytest

from pfemkit.app.cli import main
from pfemkit.app.sweep import parse_grid, sweep
from pfemkit.errors import SceneError

CASE2 = str(Path(__file__).resolve().parents[2] / "examples" / "case2.toml")
# a very coarse Case 2 and a wide FOS bracket: a point is a few coarse solves
COARSE = ["mesh.max_area=2.0", "strength_reduction.tolerance=0.05"]
GRID = [("material.c", [4e3, 5e3]), ("material.phi", [25, 30])]
ARGS = ["--grid", "material.c=4e3,5e3", "--grid", "material.phi=25,30"]


def read_csv(out):
    with open(Path(out) / "sweep.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def by_values(rows):
    return {(float(r["material.c"]), float(r["material.phi"])): r for r in rows}


def test_parse_grid():
    key, values = parse_grid("reduction.rff=1:2:0.1")
    assert key == "reduction.rff" and len(values) == 11
    assert values == [1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.7, 1.8, 1.9, 2.0]  # the decimal values, no binary noise
    assert parse_grid('solver.backend=clarabel,"cvxpy"') == ("solver.backend", ["clarabel", "cvxpy"])
    assert parse_grid("material.c=5e3, 6000") == ("material.c", [5000.0, 6000])
    for bad in ("material.c", "=1,2", "material.c=1:0:0.1", "material.c=0:1:0", "material.c=1,,2", "material.c=1,1"):
        with pytest.raises(SceneError):
            parse_grid(bad)


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    res = sweep(CASE2, GRID, out, overrides=COARSE, command="fos", workers=1, progress=False)
    assert (res.points, res.ran, res.failed) == (4, 4, 0)
    return by_values(read_csv(out))


@pytest.mark.slow
def test_serial_points_are_the_fos_of_each_scene(serial):
    from pfemkit.app.build import build_model
    from pfemkit.app.scene import load_scene
    from pfemkit.engine.strength_reduction import factor_of_safety

    model = build_model(load_scene(CASE2, COARSE + ["material.c=4e3", "material.phi=30"]))
    assert float(serial[(4e3, 30.0)]["fos"]) == factor_of_safety(model).fos
    # stronger material, larger FOS, in both directions of the grid
    fos = {k: float(r["fos"]) for k, r in serial.items()}
    assert fos[(4e3, 25.0)] < fos[(5e3, 25.0)] < fos[(5e3, 30.0)] and fos[(4e3, 25.0)] < fos[(4e3, 30.0)]


@pytest.mark.slow
def test_two_workers_equal_serial_and_rerun_skips(serial, tmp_path, capsys):
    out = tmp_path / "sw"
    argv = [
        "sweep",
        CASE2,
        "--command",
        "fos",
        *sum((["--set", s] for s in COARSE), []),
        *ARGS,
        "--workers",
        "2",
        "--out",
        str(out),
        "--json",
    ]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert {k: summary[k] for k in ("points", "ran", "skipped", "failed")} == {
        "points": 4,
        "ran": 4,
        "skipped": 0,
        "failed": 0,
    }
    rows = read_csv(out)
    assert list(rows[0])[:3] == ["point", "material.c", "material.phi"]
    for key, r in by_values(rows).items():
        assert r["status"] == "done" and r["fos"] == serial[key]["fos"] and r["solves"] == serial[key]["solves"]
        assert (out / "points" / r["point"] / "result.json").is_file()
    assert (out / "heatmap_fos.png").stat().st_size > 0
    assert main(argv) == 0
    again = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (again["ran"], again["skipped"], again["failed"]) == (0, 4, 0)
    assert read_csv(out) == rows
    # a moved sweep folder still skips its points
    moved = tmp_path / "moved"
    out.rename(moved)
    assert main(argv[:-2] + [str(moved), "--json"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["skipped"] == 4
    moved.rename(out)
    # a different --set is a different point: nothing is skipped
    assert main(argv[:-1] + ["--set", "gravity.g=9.8", "--json"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["skipped"] == 0


@pytest.mark.slow
def test_failed_point_is_recorded_and_the_others_finish(tmp_path):
    res = sweep(
        CASE2, [("material.phi", [30, 95])], tmp_path, overrides=COARSE, command="fos", workers=2, progress=False
    )
    assert (res.points, res.ran, res.failed) == (2, 2, 1)
    rows = {r["material.phi"]: r for r in read_csv(tmp_path)}
    assert rows["30"]["status"] == "done" and float(rows["30"]["fos"]) > 1
    assert rows["95"]["status"] == "failed" and "material.phi" in rows["95"]["error"] and rows["95"]["fos"] == ""
    assert not (tmp_path / "points" / rows["95"]["point"] / "result.json").exists()
    # a rerun retries the failed point only
    res = sweep(
        CASE2, [("material.phi", [30, 95])], tmp_path, overrides=COARSE, command="fos", workers=1, progress=False
    )
    assert (res.ran, res.skipped, res.failed) == (1, 1, 1)


def test_bad_scene_or_grid_exits_2(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "none.toml"), "--grid", "material.c=1,2", "--out", str(tmp_path)]) == 2
    assert main(["sweep", CASE2, "--grid", "material.c=2:1:1", "--out", str(tmp_path)]) == 2
    assert "STOP >= START" in capsys.readouterr().err


@pytest.mark.slow
def test_dask_cluster_gives_the_serial_results(serial, tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    cluster = None
    try:
        cluster = distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        )
        argv = [
            "sweep",
            CASE2,
            "--command",
            "fos",
            *sum((["--set", s] for s in COARSE), []),
            *ARGS,
            "--scheduler",
            cluster.scheduler_address,
            "--out",
            str(tmp_path),
            "--json",
        ]
        assert main(argv) == 0
    finally:
        if cluster is not None:
            cluster.close()
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (summary["points"], summary["ran"], summary["failed"]) == (4, 4, 0)
    for key, r in by_values(read_csv(tmp_path)).items():
        assert r["fos"] == serial[key]["fos"] and r["solves"] == serial[key]["solves"]


def test_run_sweep_rows_carry_the_misfit_index(tmp_path):
    # the observed deposit is the initial Case 2 top (seed Fig. 2) raised 1 m everywhere; a run
    # that barely moves leaves ΔP_N ≈ 0 against ΔP_O = the 20 m × 1 m strip, so MI ≈ 1
    (tmp_path / "observed.csv").write_text("x,y\n0,8\n5,8\n15,3\n20,3\n")
    scene = tmp_path / "case2.toml"
    scene.write_text(Path(CASE2).read_text() + '\n[profiles]\nobserved = "observed.csv"\n')
    res = sweep(
        scene,
        [("reduction.rff", [1.0, 2.5])],
        tmp_path / "sw",
        workers=1,
        progress=False,
        overrides=["mesh.max_area=2.0", "time.t_end=1.0", "reduction.rfc=1.0", "output.plots=false"],
    )
    assert res.failed == 0, res.rows
    rows = {r["reduction.rff"]: r for r in read_csv(tmp_path / "sw")}
    for r in rows.values():
        assert r["status"] == "done" and int(r["steps"]) >= 1
        assert 0.0 <= float(r["mi"]) <= 1.0
        assert (tmp_path / "sw" / "points" / r["point"] / "final_profile.csv").is_file()
    # at full strength the slope stands: tiny motion, the numerical change misses the observed strip
    assert float(rows["1.0"]["mi"]) > 0.95
    # the row's MI is that of the point's final profile against the scene's profiles
    from pfemkit.app.misfit import misfit_index
    from pfemkit.app.profiles import polygon_top, read_profile
    from pfemkit.fem.geometry import seed_slope

    r = rows["2.5"]
    final = read_profile(tmp_path / "sw" / "points" / r["point"] / "final_profile.csv")
    initial = polygon_top(seed_slope(7.0, 20.0, 2.0, 5.0, 5.0))
    mi = misfit_index(initial, read_profile(tmp_path / "observed.csv"), final).mi
    assert float(r["mi"]) == pytest.approx(mi, rel=1e-9)
    assert float(rows["1.0"]["max_displacement"]) < float(rows["2.5"]["max_displacement"])
