"""Errors the command line turns into exit codes (2: invalid scene, 3: numerical failure)."""

from __future__ import annotations


class SceneError(Exception):
    """An invalid scene or command line: names the key (dotted path) and, when known, the file."""

    def __init__(self, message: str, key: str | None = None, file: str | None = None):
        super().__init__(message)
        self.message = message
        self.key = key
        self.file = file

    def __str__(self) -> str:
        return f"{self.file}: {self.message}" if self.file else self.message


class NumericalFailure(Exception):
    """A solver breakdown or a NaN; the message says what was tried."""


class Interrupted(Exception):
    """A solve stopped because its answer is no longer wanted (`SolverBackend.interrupted`)."""
