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
