"""The time history of a dynamic run as CSV: one row per step (row 0: the gravity balance).

A resumed run appends to the same file after dropping the rows past the checkpoint's step
(a run killed between two checkpoints wrote rows that the resumed run writes again). That
rewrite is atomic (temporary file, `os.replace`), and every row is one write of a whole line, so
a killed run leaves at most a partial last line, which the readers here drop: the history is
its complete rows.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path

COLUMNS = (
    "t",
    "step",
    "mean_velocity",
    "D",
    "max_displacement",
    "area",
    "solver_iterations",
    "wall_s",
    "assembly_s",
    "solve_s",
    "remesh_s",
    "map_s",
    "n_triangles",
    "detached",
    # beyond the seed's figures
    "projected",
    "yield_violation",
    "below_base",
    "nonassociated_iterations",
    "converged",
    "elapsed_s",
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
            kept = [r for r in complete_rows(self.path) if int(float(r[1])) <= resume_step]
        self.records = [{c: _parse(v) for c, v in zip(COLUMNS, r)} for r in kept]
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(COLUMNS)
            w.writerows(kept)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.path)
        self._fh = open(self.path, "a", newline="")

    def append(self, row: dict) -> None:
        self.records.append(dict(row))
        if self._fh is not None:
            line = io.StringIO()
            csv.writer(line).writerow([_fmt(row.get(c, "")) for c in COLUMNS])
            self._fh.write(line.getvalue())  # the whole line in one write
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


def _complete(row: list[str], n: int) -> bool:
    if len(row) != n:
        return False
    try:
        for v in row:
            if v != "":
                float(v)
    except ValueError:
        return False
    return True


def _table(path: str | Path) -> tuple[list[str], list[list[str]]]:
    """(header, complete data rows) of a CSV: rows with every column present and numeric (a partial
    last line, left by a run killed while writing it, is dropped)."""
    with open(path, newline="", encoding="utf-8", errors="replace") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        return list(COLUMNS), []
    return rows[0], [r for r in rows[1:] if _complete(r, len(rows[0]))]


def complete_rows(path: str | Path) -> list[list[str]]:
    """The complete data rows of a history file of this format ([] for another header)."""
    header, rows = _table(path)
    return rows if tuple(header) == COLUMNS else []


def read(path: str | Path) -> dict[str, list[float]]:
    """Columns of a history file as lists of floats (its complete rows)."""
    header, rows = _table(path)
    return {c: [float(r[i]) if r[i] != "" else float("nan") for r in rows] for i, c in enumerate(header)}
