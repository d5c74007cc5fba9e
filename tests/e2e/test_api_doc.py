"""docs/api.md: its worked script runs and prints what the page says it prints."""

from __future__ import annotations

import contextlib
import io
import os
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def blocks(text: str, language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", text, flags=re.S)


@pytest.mark.slow
def test_the_api_page_script_prints_its_documented_output(tmp_path):
    page = (REPO / "docs" / "api.md").read_text()
    (script,) = blocks(page, "python")
    (expected,) = blocks(page, "text")
    (tmp_path / "examples").symlink_to(REPO / "examples")
    out = io.StringIO()
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        with contextlib.redirect_stdout(out):
            exec(compile(script, "docs/api.md", "exec"), {"__name__": "__main__"})
    finally:
        os.chdir(cwd)
    assert out.getvalue() == expected
    assert (tmp_path / "sweep-c" / "sweep.csv").is_file()


def test_the_api_names_are_exported():
    import pfemkit

    for name in pfemkit.__all__:
        assert hasattr(pfemkit, name), name
    assert {"load_scene", "factor_of_safety", "run", "resume", "sweep"} <= set(pfemkit.__all__)


def test_overrides_given_as_python_values_reach_the_scene_exactly():
    import pfemkit

    polygon = [[0.0, 0.0], [10.0, 0.0], [10.0, 5.0], [0.0, 5.0]]
    scene = pfemkit.load_scene(
        REPO / "examples" / "case2.toml",
        {
            "geometry": {"polygon": polygon},
            "material.c": 5.0e3 + 0.1,
            "mesh.max_area": 2,
            "strength_reduction.associated_bound": False,
            "name": "from-python",
        },
    )
    sc = scene.scene
    assert sc.geometry.polygon == [tuple(p) for p in polygon] and sc.geometry.slope is None
    assert sc.material.plugin_keys()["c"] == 5000.1 and sc.mesh.max_area == 2.0
    assert sc.strength_reduction.associated_bound is False and sc.name == "from-python"


@pytest.mark.slow
def test_resume_of_a_stopped_run_takes_no_step_and_writes_nothing(tmp_path):
    import pfemkit

    out = tmp_path / "run"
    first = pfemkit.run(REPO / "examples" / "case2.toml", {"mesh.max_area": 2.0}, out=out)
    assert first.stopped
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    again = pfemkit.resume(out)
    assert again.summary["already_stopped"] and again.summary["steps_this_run"] == 0
    assert again.steps == first.steps
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before
