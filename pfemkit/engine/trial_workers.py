"""Solves of a strength-reduction search run beside the calling thread, each on its own backend.

A backend whose checks depend on nothing but their increment (`SolverBackend.concurrent_checks`:
no `backend_state`, no state kept on the instance between calls) and whose solver releases the
GIL (Clarabel) lets a search solve the trials it may need next while the current one runs: on 2
cores two Case 1 limit analyses took 2.33 s one after the other and 1.36 s in two threads
(docs/benchmarks.md, Tuning notes). The search asks for exactly the trials it would ask for one at
a time, so its trials, bracket and FOS are the same; a trial solved ahead and then not needed is
cancelled before it starts or interrupted at its next solve.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Generic, TypeVar

from pfemkit.errors import Interrupted
from pfemkit.plugin.contracts import SolverBackend

T = TypeVar("T")


class _Task(Generic[T]):
    def __init__(self, work: Callable[[SolverBackend], T]):
        self.work = work
        self.future: Future[T] = Future()
        self.stop = threading.Event()  # set: the task's solves raise `Interrupted`


class TrialWorkers:
    """`workers − 1` spare backend instances, each running one chain of tasks at a time in its thread."""

    def __init__(self, backend: SolverBackend, workers: int):
        n = workers - 1 if workers > 1 and getattr(backend, "concurrent_checks", False) else 0
        self._idle: list[SolverBackend] = [type(backend)(backend.settings) for _ in range(n)]
        self._lock = threading.Lock()
        self._tasks: dict[Future, _Task] = {}
        self._executor = ThreadPoolExecutor(max_workers=n, thread_name_prefix="pfemkit-trial") if n else None

    @property
    def enabled(self) -> bool:
        return self._executor is not None

    def submit(self, work: Callable[[SolverBackend], T]) -> Future[T] | None:
        """Run `work(backend)` on an idle spare backend; None when every spare is busy (or there are none)."""
        chain = self.submit_chain([work])
        return None if chain is None else chain[0]

    def submit_chain(self, works: Sequence[Callable[[SolverBackend], T]]) -> list[Future[T]] | None:
        """Run the works one after the other on one idle spare backend (a cancelled one is skipped);
        their futures, or None when every spare is busy (or there are none)."""
        with self._lock:
            if self._executor is None or not self._idle:
                return None
            backend = self._idle.pop()
            tasks = [_Task(w) for w in works]
            for task in tasks:
                self._tasks[task.future] = task
        self._executor.submit(self._run_chain, backend, tasks)
        return [task.future for task in tasks]

    def _run_chain(self, backend: SolverBackend, tasks: list[_Task]) -> None:
        released = False

        def release() -> None:
            # before the last answer is handed over, so that a caller woken by it finds the worker idle
            nonlocal released
            if not released:
                released = True
                backend.interrupted = threading.Event()
                with self._lock:
                    for task in tasks:
                        self._tasks.pop(task.future, None)
                    self._idle.append(backend)

        try:
            for i, task in enumerate(tasks):
                if not task.future.set_running_or_notify_cancel():
                    continue  # cancelled before it started
                backend.interrupted = task.stop
                try:
                    answer, error = task.work(backend), None
                except BaseException as exc:  # handed to whoever asks for the answer
                    answer, error = None, exc
                if i == len(tasks) - 1:
                    release()
                if error is None:
                    task.future.set_result(answer)
                else:
                    task.future.set_exception(error)
        finally:
            release()

    def cancel(self, future: Future) -> None:
        """Stop a task no longer needed: not started, it never runs; running, it stops at its next solve."""
        if not future.cancel():
            with self._lock:
                task = self._tasks.get(future)
            if task is not None:
                task.stop.set()

    def close(self) -> None:
        """Stop every task still pending or running and wait for the threads (no solve outlives the search)."""
        with self._lock:
            pending = list(self._tasks)
        for future in pending:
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
