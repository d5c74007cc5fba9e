"""Solves of a strength-reduction search run beside the calling thread, each on its own backend.

A backend whose checks depend on nothing but their increment (`SolverBackend.concurrent_checks`:
no `backend_state`, no state kept on the instance between calls) and whose solver releases the
GIL (Clarabel) lets a search solve the trial it will need next if the current one comes out a
certain way while the current one runs: on 2 cores two Case 1 limit analyses took 2.33 s one after
the other and 1.36 s in two threads (docs/benchmarks.md, Tuning notes). The search asks for
exactly the trials it would ask for one at a time, so its trials, bracket and FOS are the same;
a trial solved beside it and then not asked for is interrupted at its next solve.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TypeVar

from pfemkit.errors import Interrupted
from pfemkit.plugin.contracts import SolverBackend

T = TypeVar("T")


class TrialWorkers:
    """`workers − 1` spare backend instances, each solving one task at a time in its own thread."""

    def __init__(self, backend: SolverBackend, workers: int):
        n = workers - 1 if workers > 1 and getattr(backend, "concurrent_checks", False) else 0
        self._idle: list[SolverBackend] = [type(backend)(backend.settings) for _ in range(n)]
        self._busy: dict[Future, SolverBackend] = {}
        self._executor = ThreadPoolExecutor(max_workers=n, thread_name_prefix="pfemkit-trial") if n else None

    @property
    def enabled(self) -> bool:
        return self._executor is not None

    def submit(self, task: Callable[[SolverBackend], T]) -> Future[T] | None:
        """Run `task(backend)` on an idle spare backend; None when every spare is busy (or there are none)."""
        if self._executor is None or not self._idle:
            return None
        backend = self._idle.pop()
        future = self._executor.submit(task, backend)
        self._busy[future] = backend
        future.add_done_callback(self._release)
        return future

    def _release(self, future: Future) -> None:
        backend = self._busy.pop(future, None)
        if backend is not None:
            backend.interrupted.clear()
            self._idle.append(backend)

    def cancel(self, future: Future) -> None:
        """Stop a task no longer needed: not started, it never runs; running, it stops at its next solve."""
        if not future.cancel():
            backend = self._busy.get(future)
            if backend is not None:
                backend.interrupted.set()

    def close(self) -> None:
        """Stop every task still running and wait for the threads (no solve outlives the search)."""
        for future in list(self._busy):
            self.cancel(future)
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None

    def __enter__(self) -> TrialWorkers:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def interrupted_result(future: Future[T]) -> T | None:
    """The task's answer, or None if it was cancelled or interrupted."""
    if future.cancelled():
        return None
    try:
        return future.result()
    except Interrupted:
        return None
