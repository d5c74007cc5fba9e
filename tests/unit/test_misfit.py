"""Misfit index (seed eqs. 1-3) against areas worked by hand."""

import json

import numpy as np
import pytest

from pfemkit.app.cli import main
from pfemkit.app.misfit import misfit_index

FLAT = np.array([[0.0, 10.0], [10.0, 10.0]])
# a triangular bump on the flat ground: base 4 m (x 2..6), height 2 m -> area 4 m²
BUMP_LEFT = np.array([[0, 10], [2, 10], [4, 12], [6, 10], [10, 10]], dtype=float)
# the same bump moved 2 m right (x 4..8)
BUMP_RIGHT = np.array([[0, 10], [4, 10], [6, 12], [8, 10], [10, 10]], dtype=float)


def test_identical_observed_and_numerical_give_zero():
    m = misfit_index(FLAT, BUMP_LEFT, BUMP_LEFT.copy())
    assert m.mi == pytest.approx(0.0, abs=1e-12)
    assert m.area_changed_observed == pytest.approx(4.0, rel=1e-12)
    assert m.area_overlap == pytest.approx(4.0, rel=1e-12)


def test_disjoint_changes_give_one():
    # deposition on x 0..4 (triangle 0..4 of height 1, area 2) against a dip on x 6..10 (area 2)
    obs = np.array([[0, 10], [2, 11], [4, 10], [10, 10]], dtype=float)
    num = np.array([[0, 10], [6, 10], [8, 9], [10, 10]], dtype=float)
    m = misfit_index(FLAT, obs, num)
    assert m.mi == pytest.approx(1.0, abs=1e-12)
    assert m.area_changed_observed == pytest.approx(2.0, rel=1e-12)
    assert m.area_changed_numerical == pytest.approx(2.0, rel=1e-12)
    assert m.area_overlap == pytest.approx(0.0, abs=1e-12)


def test_shifted_triangles_by_hand():
    # ΔP_O = triangle (2,10) (4,12) (6,10), ΔP_N = triangle (4,10) (6,12) (8,10), each 4 m².
    # On x 4..6 O's top is y = 16 − x and N's is y = x + 6: they cross at (5, 11), so the overlap is
    # the triangle (4,10) (5,11) (6,10): ½ · 2 · 1 = 1 m². Union 4 + 4 − 1 = 7 m²; MI = 1 − 1/7 = 6/7.
    m = misfit_index(FLAT, BUMP_LEFT, BUMP_RIGHT)
    assert m.area_overlap == pytest.approx(1.0, rel=1e-12)
    assert m.area_union == pytest.approx(7.0, rel=1e-12)
    assert m.mi == pytest.approx(6 / 7, rel=1e-12)


def test_strip_against_triangle_by_hand():
    # N raises the whole ground by 1 m: ΔP_N is the 10 m × 1 m strip (10 m²). The observed bump
    # (4 m², height 2) above y = 11 is a similar triangle of half the size: ¼ · 4 = 1 m², so the
    # overlap is 4 − 1 = 3 m², the union 10 + 4 − 3 = 11 m², MI = 1 − 3/11 = 8/11.
    raised = np.array([[0.0, 11.0], [10.0, 11.0]])
    m = misfit_index(FLAT, BUMP_LEFT, raised)
    assert m.area_changed_numerical == pytest.approx(10.0, rel=1e-12)
    assert m.area_overlap == pytest.approx(3.0, rel=1e-12)
    assert m.mi == pytest.approx(8 / 11, rel=1e-12)


def test_only_the_common_x_range_counts():
    # the numerical profile runs on to x = 20 with a big bump there; outside x 0..10 it is ignored
    longer = np.vstack([BUMP_RIGHT, [[14, 30], [20, 10]]])
    m = misfit_index(FLAT, BUMP_LEFT, longer)
    assert m.x_range == (0.0, 10.0)
    assert m.mi == pytest.approx(6 / 7, rel=1e-12)


def test_no_change_at_all_is_zero():
    m = misfit_index(FLAT, FLAT, FLAT)
    assert m.mi == 0.0 and m.area_union == 0.0


def test_no_common_range_is_an_error():
    with pytest.raises(ValueError, match="no common x-range"):
        misfit_index(FLAT, FLAT, FLAT + [20.0, 0.0])


def _csv(path, xy):
    path.write_text("x,y\n" + "".join(f"{x},{y}\n" for x, y in xy))
    return str(path)


def test_command_json(tmp_path, capsys):
    args = [
        "misfit",
        "--initial",
        _csv(tmp_path / "i.csv", FLAT),
        "--observed",
        _csv(tmp_path / "o.csv", BUMP_LEFT),
        "--numerical",
        _csv(tmp_path / "n.csv", BUMP_RIGHT),
        "--json",
    ]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["mi"] == pytest.approx(6 / 7, rel=1e-12)
    assert out["area_changed_observed"] == pytest.approx(4.0, rel=1e-12)
    assert out["area_changed_numerical"] == pytest.approx(4.0, rel=1e-12)
    assert out["area_overlap"] == pytest.approx(1.0, rel=1e-12)


def test_command_bad_file_exits_2(tmp_path, capsys):
    bad = tmp_path / "o.csv"
    bad.write_text("x,y\n0,1\n0,2\n")
    args = [
        "misfit",
        "--initial",
        _csv(tmp_path / "i.csv", FLAT),
        "--observed",
        str(bad),
        "--numerical",
        _csv(tmp_path / "n.csv", FLAT),
    ]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "o.csv, line 3" in err and "does not increase" in err
