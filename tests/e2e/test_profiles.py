"""Profile CSVs, ground surface of a mesh / run folder, geometry from a profile, plot overlay."""

import json

import numpy as np
import pytest

from pfemkit.app.cli import main
from pfemkit.app.profiles import (
    ProfileError,
    ground_surface,
    plot_profiles,
    polygon_under,
    read_profile,
    run_surface,
    scene_profiles,
    write_profile,
)
from pfemkit.app.scene import load_scene
from pfemkit.app.vtk_output import write_pvd, write_vtu
from pfemkit.errors import SceneError
from pfemkit.fem.geometry import seed_slope
from pfemkit.fem.mesh import Mesh, triangulate_polygon


def test_roundtrip(tmp_path):
    xy = np.array([[0.0, 1.5], [2.0, 3.25], [7.5, -1.0]])
    write_profile(tmp_path / "p.csv", xy)
    np.testing.assert_array_equal(read_profile(tmp_path / "p.csv"), xy)


@pytest.mark.parametrize(
    "text, where",
    [
        ("a,b\n0,1\n1,2\n", "line 1: expected the header"),
        ("x,y\n0,1\n1,zz\n", "line 3: not a number"),
        ("x,y\n0,1\n\n2,2\n2,3\n", "line 5: x = 2 does not increase"),
        ("x,y\n0,1,4\n", "line 2: expected 2 values"),
        ("x,y\n0,1\n", "needs at least 2 points"),
        ("", "empty file"),
    ],
)
def test_read_errors_name_file_and_line(tmp_path, text, where):
    f = tmp_path / "ground.csv"
    f.write_text(text)
    with pytest.raises(ProfileError) as err:
        read_profile(f)
    assert str(f) in str(err.value) and where in str(err.value)


def test_polygon_under_area():
    # ground from (0, 4) to (6, 1) over base 0: a trapezoid of area 6 · (4 + 1) / 2 = 15 m²
    from shapely.geometry import Polygon

    p = polygon_under(np.array([[0, 4], [6, 1]], dtype=float), 0.0)
    assert Polygon(p).area == pytest.approx(15.0, rel=1e-14)
    with pytest.raises(ValueError, match="below the lowest"):
        polygon_under(np.array([[0, 4], [6, 1]], dtype=float), 1.0)


def _slope_top(x, La=7.0, Lb=20.0, Lc=2.0, Ld=5.0, Le=5.0):
    return np.interp(x, [0, Le, Lb - Ld, Lb], [La, La, Lc, Lc])


def test_ground_surface_of_the_seed_slope_mesh():
    mesh = triangulate_polygon(seed_slope(7.0, 20.0, 2.0, 5.0, 5.0), 1.0)
    top = ground_surface(mesh.nodes, mesh.triangles)
    assert top[0, 0] == 0.0 and top[-1, 0] == 20.0 and np.all(np.diff(top[:, 0]) > 0)
    np.testing.assert_allclose(top[:, 1], _slope_top(top[:, 0]), atol=1e-12)
    # the breaks of the slope are vertices of the mesh, so the polyline is exact between them too
    x = np.linspace(0, 20, 401)
    np.testing.assert_allclose(np.interp(x, top[:, 0], top[:, 1]), _slope_top(x), atol=1e-12)


def test_ground_surface_takes_the_top_of_an_overhang():
    # a "T": a 6 m wide cap (y 4..5) on a 2 m wide stem (y 0..4); the top is y = 5 everywhere
    pts = np.array([[2, 0], [4, 0], [4, 4], [6, 4], [6, 5], [0, 5], [0, 4], [2, 4], [3, 4.5]], dtype=float)
    tris = np.array([[0, 1, 2], [0, 2, 7], [7, 2, 8], [2, 3, 8], [3, 4, 8], [8, 4, 5], [8, 5, 6], [8, 6, 7]])
    top = ground_surface(pts, tris)
    np.testing.assert_array_equal(top[:, 0], [0, 2, 4, 6])  # boundary vertices only (node 8 is inside)
    np.testing.assert_allclose(top[:, 1], 5.0)


def test_run_surface_reads_the_latest_pvd_frame(tmp_path, capsys):
    mesh = triangulate_polygon(seed_slope(7.0, 20.0, 2.0, 5.0, 5.0), 2.0)
    moved = Mesh(nodes=mesh.nodes + [0.0, 0.0], triangles=mesh.triangles, n_corners=mesh.n_corners)
    # frame 2 (t = 2 s) lifts every node by 0.5 m; it is listed first in the .pvd to check the ordering
    moved.nodes[:, 1] += 0.5
    write_vtu(tmp_path / "frames" / "f_0001.vtu", mesh)
    write_vtu(tmp_path / "frames" / "f_0002.vtu", moved)
    write_pvd(tmp_path / "run.pvd", [(2.0, "frames/f_0002.vtu"), (1.0, "frames/f_0001.vtu")])
    top, frame = run_surface(tmp_path)
    assert frame.name == "f_0002.vtu"
    np.testing.assert_allclose(top[:, 1], _slope_top(top[:, 0]) + 0.5, atol=1e-12)
    # the command writes the same polyline
    assert main(["profile", str(tmp_path), "--out", str(tmp_path / "final.csv"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["out"] == str(tmp_path / "final.csv")
    np.testing.assert_allclose(read_profile(tmp_path / "final.csv"), top, rtol=1e-9)


def test_run_surface_prefers_a_later_checkpoint(tmp_path):
    mesh = triangulate_polygon(seed_slope(7.0, 20.0, 2.0, 5.0, 5.0), 2.0)
    write_vtu(tmp_path / "frame_00001.vtu", mesh)
    write_pvd(tmp_path / "run.pvd", [(1.0, "frame_00001.vtu")])
    lifted = mesh.nodes + [0.0, 0.25]
    np.savez(tmp_path / "checkpoint.npz", nodes=lifted, triangles=mesh.triangles, t=np.asarray(1.5))
    top, source = run_surface(tmp_path)
    assert source.name == "checkpoint.npz"
    np.testing.assert_allclose(top[:, 1], _slope_top(top[:, 0]) + 0.25, atol=1e-12)
    # an older checkpoint loses to the frame
    np.savez(tmp_path / "checkpoint.npz", nodes=lifted, triangles=mesh.triangles, t=np.asarray(0.5))
    top, source = run_surface(tmp_path)
    assert source.name == "frame_00001.vtu"
    np.testing.assert_allclose(top[:, 1], _slope_top(top[:, 0]), atol=1e-12)


def test_profile_command_without_frames_exits_2(tmp_path, capsys):
    assert main(["profile", str(tmp_path)]) == 2
    assert "no checkpoint.npz, .pvd or .vtu" in capsys.readouterr().err


SCENE = """
[geometry]
{geometry}
[mesh]
max_area = 1.0
[material]
E = 1e7
nu = 0.3
rho = 2000.0
c = 1e4
phi = 30.0
[profiles]
initial = "ground.csv"
observed = "obs.csv"
"""


def _scene(tmp_path, geometry, ground="x,y\n0,8\n4,8\n10,2\n14,2\n"):
    (tmp_path / "ground.csv").write_text(ground)
    (tmp_path / "obs.csv").write_text("x,y\n0,7\n14,3\n")
    f = tmp_path / "s.toml"
    f.write_text(SCENE.format(geometry=geometry))
    return f


def test_geometry_from_profile(tmp_path, monkeypatch):
    f = _scene(tmp_path, 'profile = "ground.csv"\nbase_y = -1.0')
    monkeypatch.chdir("/")  # paths are relative to the scene file, not the working directory
    loaded = load_scene(f)
    v = loaded.scene.geometry.vertices()
    from shapely.geometry import Polygon

    # area under the ground to y = -1: 4·9 + 6·(9 + 3)/2 + 4·3 = 36 + 36 + 12 = 84 m²
    assert Polygon(v).area == pytest.approx(84.0, rel=1e-14)
    assert v[:, 1].min() == -1.0 and v[:, 0].max() == 14.0
    profiles = scene_profiles(loaded)
    assert set(profiles) == {"initial", "observed"}


@pytest.mark.parametrize(
    "geometry, ground, key, text",
    [
        ('profile = "ground.csv"', None, "geometry", "'base_y' goes with 'profile'"),
        ('profile = "ground.csv"\nbase_y = 3.0', None, "geometry", "below the lowest"),
        (
            'profile = "ground.csv"\nbase_y = 0.0\nslope = {La = 7.0, Lb = 20.0, Lc = 2.0, Ld = 5.0, Le = 5.0}',
            None,
            "geometry",
            "exactly one of",
        ),
        ('profile = "ground.csv"\nbase_y = 0.0', "x,y\n0,8\n0,2\n", "geometry.profile", "line 3"),
        ('profile = "missing.csv"\nbase_y = 0.0', None, "geometry.profile", "not found"),
    ],
)
def test_geometry_profile_errors(tmp_path, geometry, ground, key, text):
    f = _scene(tmp_path, geometry, **({"ground": ground} if ground else {}))
    with pytest.raises(SceneError) as err:
        load_scene(f)
    assert err.value.key == key and text in str(err.value) and str(f) in str(err.value)


def test_plot_profiles_adds_a_line_per_profile(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    loaded = load_scene(_scene(tmp_path, "polygon = [[0, 0], [14, 0], [14, 2], [0, 8]]"))
    fig, ax = plt.subplots()
    plot_profiles(ax, scene_profiles(loaded))
    labels = sorted(line.get_label() for line in ax.get_lines())
    plt.close(fig)
    assert labels == ["initial profile", "observed deposit"]
