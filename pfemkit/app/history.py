"""The time history of a dynamic run as CSV: one row per step (row 0: the gravity balance).

A resumed run appends to the same file after dropping the rows past the checkpoint's step
(a run killed between two checkpoints wrote rows that the resumed run writes again).
"""

from __future__ import annotations

import csv
from pathlib import Path

COLUMNS = (
    "t", "step", "mean_velocity", "D", "max_displacement", "area", "solver_iterations",
    "wall_s", "assembly_s", "solve_s", "remesh_s", "map_s", "n_triangles", "detached",
    # beyond the seed's figures
    "projected", "yield_violation", "below_base", "nonassociated_iterations", "converged", "elapsed_s",
    "substeps",
)


def _fmt(v) -> str:
    if isinstance(v, bool):
        return str(int(v))
    if isinstance(v, float):
        return f"{v:.12g}"
    return str(v)


class History:
    """The rows of a run, kept in `records` and, with a `path`, written as they come."""

    def __init__(self, path: str | Path | None, resume_step: int | None = None):
        self.path = None if path is None else Path(path)
        self.records: list[dict] = []
        self._fh = None
        if self.path is None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        kept: list[list[str]] = []
        if resume_step is not None and self.path.is_file():
            with open(self.path, newline="") as fh:
                rows = list(csv.reader(fh))
            if rows and tuple(rows[0]) == COLUMNS:
                kept = [r for r in rows[1:] if r and int(r[1]) <= resume_step]
        self.records = [{c: _parse(v) for c, v in zip(COLUMNS, r)} for r in kept]
        self._fh = open(self.path, "w", newline="")
        self._writer = csv.writer(self._fh)
        self._writer.writerow(COLUMNS)
        self._writer.writerows(kept)
        self._fh.flush()

    def append(self, row: dict) -> None:
        self.records.append(dict(row))
        if self._fh is not None:
            self._writer.writerow([_fmt(row.get(c, "")) for c in COLUMNS])
            self._fh.flush()

    def columns(self) -> dict[str, list[float]]:
        """The records as columns of floats, as `read` gives them from the file."""
        return {c: [float(r[c]) if r.get(c, "") != "" else float("nan") for r in self.records] for c in COLUMNS}

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()


def _parse(text: str) -> float | str:
    try:
        return float(text)
    except ValueError:
        return text


def read(path: str | Path) -> dict[str, list[float]]:
    """Columns of a history file as lists of floats."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {c: [float(r[c]) if r[c] != "" else float("nan") for r in rows] for c in (rows[0].keys() if rows else COLUMNS)}
