"""Property-based tests (hypothesis): whatever a user writes, pfemkit ends cleanly.

Generated scenes (random simple polygons, offsets up to 1e7 m, scales 1e-3 to 1e5 m, material
parameters at and beyond their ranges), random `--set` strings and truncated scene and profile
files go through `pfemkit.app.cli.main` in this process. Every case must end with

- exit 0 and finite results (a found FOS is finite and positive; an FOS not found says so),
- exit 2 with a message naming the scene file or a key, or
- exit 3 with a reason,

and never with a traceback (any other exception fails the test) or past its time limit.
The fast tier runs a fixed, derandomized set of examples; the `slow` tier a larger one.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import signal
import tempfile
import tomllib
from pathlib import Path

import pytest
from conftest import REPO, toml_value, write_scene
from hypothesis import HealthCheck, Phase, event, given, settings
from hypothesis import strategies as st

from pfemkit.app import cli

CASE2_TEXT = (REPO / "examples" / "case2.toml").read_text()
CASE2 = tomllib.loads(CASE2_TEXT)
TIME_LIMIT_S = 120  # one case; the slowest generated FOS takes a few seconds

# no "explain" phase: it reruns a failing case hundreds of times to comment on it
PHASES = [Phase.explicit, Phase.reuse, Phase.generate, Phase.shrink]
FAST = settings(
    max_examples=10,
    derandomize=True,
    deadline=None,
    database=None,
    phases=PHASES,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
SLOW = settings(
    max_examples=150,
    derandomize=True,
    deadline=None,
    database=None,
    phases=PHASES,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


class Timeout(Exception):
    pass


@contextlib.contextmanager
def time_limit(seconds: float):
    def on_alarm(signum, frame):
        raise Timeout(f"no answer within {seconds} s")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), time_limit(TIME_LIMIT_S):
        try:
            code = cli.main(argv)
        except SystemExit as exc:  # argparse on a malformed command line: its own exit 2
            code = exc.code
    return code, out.getvalue(), err.getvalue()


def assert_clean(argv: list[str], code: int, out: str, err: str, scene: Path | None) -> None:
    """The contract of every case (see the module docstring)."""
    where = f"pfemkit {' '.join(argv)}\n--- stderr:\n{err}\n--- stdout:\n{out}"
    event(f"{argv[0]}: exit {code}")  # the outcomes, in --hypothesis-show-statistics
    assert "Traceback" not in err, where
    assert code in (0, 2, 3), where
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if code == 2:
        first = next((ln for ln in lines if ln.startswith("error:")), None)
        assert first is not None, where
        named = (scene is not None and str(scene) in first) or any(
            tok in first for tok in ("--set", "--out", "[", ".", "usage")
        )
        assert named, where
    elif code == 3:
        failure = next((ln for ln in lines if ln.startswith("numerical failure:")), None)
        assert failure is not None and len(failure) > len("numerical failure: ") + 10, where
        kinds = {
            "max_area_change": "area guard",
            "max_step_displacement": "displacement guard",
            "non-finite": "non-finite guard",
            "gravity balance": "gravity balance",
            "meshing": "meshing",
        }
        event(f"{argv[0]}: exit 3, " + next((v for k, v in kinds.items() if k in failure), failure[19:60]))
    elif "--json" in argv:
        summary = json.loads(out.strip().splitlines()[-1])
        if "fos" in summary:
            if summary["found"]:
                assert summary["fos"] is not None and math.isfinite(summary["fos"]) and summary["fos"] > 0, where
            else:
                assert summary["fos"] is None and summary.get("detail"), where


# --------------------------------------------------------------------------- strategies


def log_uniform(lo: float, hi: float):
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0**e)


@st.composite
def star_polygon(draw):
    """A simple polygon: vertices at increasing angles around a centre (star-shaped, so never self-crossing)."""
    n = draw(st.integers(3, 8))
    cuts = sorted(draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n, unique=True)))
    angles = [2 * math.pi * (c + i) / n for i, c in enumerate(cuts)]  # one per sector: distinct and ordered
    radii = draw(st.lists(st.floats(0.3, 1.0), min_size=n, max_size=n))
    return [[r * math.cos(a), r * math.sin(a)] for r, a in zip(radii, angles)]


@st.composite
def geometry(draw):
    """(geometry section, length scale L m, area m²) in the user's coordinates."""
    L = draw(log_uniform(1e-3, 1e5))
    off = draw(st.tuples(st.floats(-1e7, 1e7), st.floats(-1e7, 1e7)) | st.just((0.0, 0.0)))
    if draw(st.booleans()):
        poly = [[L * x + off[0], L * y + off[1]] for x, y in draw(star_polygon())]
        geom = {"polygon": poly}
    else:  # the seed's slope builder: its own origin, lengths ×L
        La, Lc = sorted(draw(st.tuples(st.floats(0.2, 1.0), st.floats(0.05, 0.9))))[::-1]
        Lb = draw(st.floats(1.0, 4.0))
        Ld, Le = draw(st.floats(0.0, 0.45)) * Lb, draw(st.floats(0.0, 0.45)) * Lb
        geom = {"slope": {"La": La * L, "Lb": Lb * L, "Lc": Lc * L, "Ld": Ld, "Le": Le}}
        geom["slope"]["Ld"] *= L
        geom["slope"]["Le"] *= L
    return geom, L


# values at and beyond the ranges; booleans, infinities and text where numbers are asked
odd_number = st.sampled_from(
    [0.0, -0.0, -1.0, 1e-300, 1e308, -1e308, math.inf, -math.inf, math.nan, True, False, "abc", "", [1.0], {"a": 1}]
)


@st.composite
def scene_data(draw, extreme: bool):
    geom, L = draw(geometry())
    rho, g = draw(st.floats(1000.0, 3000.0)), 9.81
    data = {
        "name": "generated",
        "geometry": geom,
        "mesh": {"max_area": (L * L) * draw(log_uniform(0.02, 0.1))},  # about 10 to 250 triangles
        "material": {
            "law": "mohr-coulomb",
            "E": rho * g * L * draw(log_uniform(10.0, 1e5)),
            "nu": draw(st.floats(0.0, 0.45)),
            "rho": rho,
            "c": rho * g * L * draw(st.floats(0.0, 1.0)),
            "phi": draw(st.floats(0.0, 45.0)),
        },
        "gravity": {"g": g},
        "strength_reduction": {"tolerance": 0.02},
    }
    data["material"]["psi"] = data["material"]["phi"]  # associated: a few solves a search
    if draw(st.booleans()):  # a graded mesh: max_area near the surface, up to 16 times it at depth
        data["mesh"]["grading"] = {
            "depth": L * draw(st.floats(0.0, 0.5)),
            "transition": L * draw(st.floats(0.0, 1.0)),
            "deep_area": data["mesh"]["max_area"] * draw(log_uniform(1.0, 16.0)),
        }
    if extreme:
        for _ in range(draw(st.integers(1, 3))):
            section, key = draw(
                st.sampled_from(
                    [
                        ("material", "E"),
                        ("material", "nu"),
                        ("material", "rho"),
                        ("material", "c"),
                        ("material", "phi"),
                        ("material", "psi"),
                        ("mesh", "max_area"),
                        ("mesh", "min_angle"),
                        ("gravity", "g"),
                        ("strength_reduction", "tolerance"),
                        ("strength_reduction", "rf_start"),
                        ("strength_reduction", "rf_max"),
                        ("reduction", "rfc"),
                        ("time", "dt"),
                    ]
                )
            )
            data.setdefault(section, {})[key] = draw(odd_number)
    return data


KEYS = [
    "material.E",
    "material.nu",
    "material.rho",
    "material.c",
    "material.phi",
    "material.psi",
    "material.law",
    "mesh.max_area",
    "mesh.min_angle",
    "mesh.max_triangles",
    "mesh.grading",
    "mesh.grading.depth",
    "mesh.grading.deep_area",
    "geometry.slope.La",
    "geometry.slope.Ld",
    "geometry.polygon",
    "geometry.profile",
    "gravity.g",
    "solver.backend",
    "solver.tol_feas",
    "solver.max_iter",
    "reduction.rfc",
    "time.dt",
    "time.t_end",
    "name",
    "output.every",
    "profiles.observed",
    "strength_reduction.mode",
    "remesh.every",
    "weakening.law",
]
set_value = st.one_of(
    st.sampled_from(
        [
            "inf",
            "-inf",
            "nan",
            "true",
            "false",
            "0",
            "-1",
            "1e-300",
            "1e308",
            "1e16",
            "5e-5",
            '"x"',
            "[1, 2]",
            "[[0,0],[1,0],[1,1]]",
            "{a = 1}",
            "[[",
            '"../../x"',
            '"/tmp"',
            "'",
            "=",
            "",
        ]
    ),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(max_size=12),
)
set_string = st.one_of(
    st.tuples(st.sampled_from(KEYS), set_value).map(lambda kv: f"{kv[0]}={kv[1]}"),
    st.text(max_size=20),  # anything at all
)


# --------------------------------------------------------------------------- the properties


def check_generated_scene(data: dict, command: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = write_scene(Path(tmp) / "scene.toml", data)
        argv = [command, str(path)] + (["--no-files", "--json"] if command == "fos" else ["--json"])
        assert_clean(argv, *run_cli(argv), scene=path)


def check_set_strings(overrides: list[str]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        data = dict(CASE2, mesh={"max_area": 1.0})
        path = write_scene(Path(tmp) / "scene.toml", data)
        argv = ["validate", str(path), *[f"--set={o}" for o in overrides]]
        assert_clean(argv, *run_cli(argv), scene=path)


def check_truncated(cut: float, which: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if which == "scene":
            text = CASE2_TEXT[: int(cut * len(CASE2_TEXT))]
            path = tmp / "scene.toml"
            path.write_text(text)
        else:  # a ground profile cut anywhere, the scene naming it
            profile = "x,y\n" + "".join(f"{x},{5 + 0.1 * x * (x % 3)}\n" for x in range(0, 40, 2))
            (tmp / "ground.csv").write_text(profile[: int(cut * len(profile))])
            data = {k: v for k, v in CASE2.items() if k != "geometry"}
            data["geometry"] = {"profile": "ground.csv", "base_y": 0.0}
            data["mesh"] = {"max_area": 2.0}
            path = write_scene(tmp / "scene.toml", data)
        argv = ["validate", str(path), "--json"]
        code, out, err = run_cli(argv)
        assert_clean(argv, code, out, err, scene=path)


# --------------------------------------------------------------------------- fast tier (fixed seed)


@FAST
@given(data=scene_data(extreme=False))
def test_generated_scenes_solve_cleanly(data):
    check_generated_scene(data, "fos")


@FAST
@given(data=scene_data(extreme=True))
def test_parameters_beyond_their_ranges_are_refused_or_solved(data):
    check_generated_scene(data, "fos")


@settings(FAST, max_examples=150)
@given(data=scene_data(extreme=True))
def test_generated_scenes_validate_cleanly(data):
    check_generated_scene(data, "validate")


@settings(FAST, max_examples=150)
@given(overrides=st.lists(set_string, min_size=1, max_size=3))
def test_random_set_strings(overrides):
    check_set_strings(overrides)


@settings(FAST, max_examples=60)
@given(cut=st.floats(0.0, 1.0), which=st.sampled_from(["scene", "profile"]))
def test_truncated_files(cut, which):
    check_truncated(cut, which)


# --------------------------------------------------------------------------- slow tier (larger profile)


@pytest.mark.slow
@SLOW
@given(data=scene_data(extreme=False))
def test_generated_scenes_solve_cleanly_large(data):
    check_generated_scene(data, "fos")


@pytest.mark.slow
@SLOW
@given(data=scene_data(extreme=True), nonassociated=st.booleans())
def test_parameters_beyond_their_ranges_large(data, nonassociated):
    if nonassociated and isinstance(data["material"].get("phi"), float):
        data["material"]["psi"] = 0.0
    check_generated_scene(data, "fos")


@pytest.mark.slow
@settings(SLOW, max_examples=2000)
@given(data=scene_data(extreme=True))
def test_generated_scenes_validate_cleanly_large(data):
    check_generated_scene(data, "validate")


@pytest.mark.slow
@settings(SLOW, max_examples=2000)
@given(overrides=st.lists(set_string, min_size=1, max_size=4))
def test_random_set_strings_large(overrides):
    check_set_strings(overrides)


def test_toml_value_writes_what_the_generator_makes():
    # the scenes above go through conftest.write_scene: non-finite floats must come out as TOML inf/nan
    assert tomllib.loads(f"v = {toml_value(math.inf)}")["v"] == math.inf
    assert math.isnan(tomllib.loads(f"v = {toml_value(math.nan)}")["v"])


def check_one_step_run(data: dict) -> None:
    data = dict(data)
    data["time"] = {"dt": 0.5, "t_end": 0.5}
    data["output"] = {"vtu": False, "plots": False}
    with tempfile.TemporaryDirectory() as tmp:
        path = write_scene(Path(tmp) / "scene.toml", data)
        argv = ["run", str(path), "--out", str(Path(tmp) / "out"), "--json"]
        code, out, err = run_cli(argv)
        assert_clean(argv, code, out, err, scene=path)
        if code == 0:
            summary = json.loads(out.strip().splitlines()[-1])
            assert all(math.isfinite(summary[k]) for k in ("max_displacement", "mean_displacement", "area_final"))


_FINISHED: dict[str, Path] = {}


def finished_run() -> Path:
    """One short run of the coarse Case 2, made once for the truncation cases."""
    if "dir" not in _FINISHED:
        tmp = Path(tempfile.mkdtemp(prefix="pfemkit-props-"))
        argv = [
            "run",
            str(REPO / "examples" / "case2.toml"),
            "--set",
            "mesh.max_area=1.0",
            "--set",
            "time.t_end=1.0",
            "--set",
            "output.plots=false",
            "--out",
            str(tmp / "run"),
        ]
        assert run_cli(argv)[0] == 0
        _FINISHED["dir"] = tmp / "run"
    return _FINISHED["dir"]


def check_truncated_run_files(cut: float, name: str, command: str) -> None:
    import shutil

    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        shutil.copytree(finished_run(), run)
        f = run / name
        data = f.read_bytes()
        f.write_bytes(data[: int(cut * len(data))])
        argv = (
            ["run", "--resume", str(run), "--set", "time.t_end=1.5", "--json"]
            if command == "resume"
            else ["profile", str(run), "--json"]
        )
        code, out, err = run_cli(argv)
        assert_clean(argv, code, out, err, scene=f)
        if code == 2:
            assert str(f) in err or str(run) in err


@pytest.mark.slow
@settings(SLOW, max_examples=40)
@given(data=scene_data(extreme=False))
def test_one_step_runs_end_cleanly(data):
    check_one_step_run(data)


@pytest.mark.slow
@settings(SLOW, max_examples=40)
@given(
    cut=st.floats(0.0, 0.999),
    name=st.sampled_from(["checkpoint.npz", "history.csv", "run.pvd"]),
    command=st.sampled_from(["resume", "profile"]),
)
def test_truncated_run_files(cut, name, command):
    check_truncated_run_files(cut, name, command)
