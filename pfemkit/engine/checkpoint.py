"""Checkpoints of a dynamic run: one `.npz` with the full `RunState` and the scene used.

Written atomically (temporary file, fsync, `os.replace`), so an interrupted write leaves
the previous checkpoint intact. The file holds no RNG state because the loop uses none.
Alongside the state it keeps the scene data the run was started with (after its --set
overrides) and the ParaView frames written so far, so `--resume DIR` needs nothing else.
"""

from __future__ import annotations

import json
import os
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from pfemkit.engine.state import RunState
from pfemkit.errors import SceneError

FILE = "checkpoint.npz"
FORMAT = 1


def write(directory: str | Path, state: RunState, scene_data: dict, frames: list[tuple[float, str]]) -> Path:
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / FILE
    tmp = directory / (FILE + ".tmp")
    arrays: dict[str, Any] = state.to_arrays()  # Any: savez's stubs type its keyword arguments as its options
    arrays["format"] = np.asarray(FORMAT)
    arrays["scene_json"] = np.asarray(json.dumps(scene_data, default=str))
    arrays["frames_json"] = np.asarray(json.dumps(frames))
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path


def read(directory: str | os.PathLike[str]) -> tuple[RunState, dict, list[tuple[float, str]]]:
    """(state, scene data, frames) of the checkpoint in `directory`."""
    path = Path(directory) / FILE
    if not path.is_file():
        raise SceneError(
            f"--resume {directory}: no {FILE} there (was the run started with --out {directory}?)", key="--resume"
        )
    try:
        with np.load(path, allow_pickle=False) as data:
            if int(data["format"]) != FORMAT:
                raise SceneError(
                    f"{path}: checkpoint format {int(data['format'])}, this pfemkit reads {FORMAT}", key="--resume"
                )
            state = RunState.from_arrays(data)
            scene = json.loads(str(data["scene_json"]))
            frames = [(float(t), str(f)) for t, f in json.loads(str(data["frames_json"]))]
    except (KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        # a truncated or foreign file: name it, never a traceback
        raise SceneError(
            f"{path}: not a readable pfemkit checkpoint ({type(exc).__name__}: {exc})", key="--resume"
        ) from None
    return state, scene, frames
