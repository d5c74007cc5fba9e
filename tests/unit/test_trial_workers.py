"""Trials solved beside a strength-reduction search (`engine.trial_workers`): the same search as one
trial at a time, and no solve left running when it returns."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pytest

from pfemkit.app.build import build_model
from pfemkit.app.scene import load_scene
from pfemkit.engine.strength_reduction import factor_of_safety
from pfemkit.engine.trial_workers import TrialWorkers, interrupted_result
from pfemkit.errors import Interrupted
from pfemkit.plugin.contracts import IncrementResult, Stability

CASE1 = Path(__file__).resolve().parents[2] / "examples" / "case1.toml"


def model(*overrides: str):
    return build_model(load_scene(CASE1, ["mesh.max_area=4.0", *overrides]))


@dataclass
class _Script:
    limit: float  # the non-associated slope stands up to this RF
    assoc: float = 1.3820  # the associated load multiplier is assoc / RF
    near: bool = False  # stable checks report λ* = 1.001, as just below a non-associated limit
    calls: list = field(default_factory=list)  # (rf, associated, thread name, interrupted) of every check


class _ConcurrentScripted:
    """A backend with known verdicts whose non-associated checks take a few short 'passes', each of
    which stops if the check is interrupted, as a conic backend's solves do."""

    name = "scripted"
    concurrent_checks = True

    def __init__(self, settings: _Script):
        self.settings = settings
        self.interrupted = threading.Event()

    def solve(self, problem):
        ns = problem.ops.n_components
        return IncrementResult(status="solved", sigma=np.zeros((problem.rfc.size, ns)), du=np.zeros(problem.load.size))

    def stability(self, problem):
        rf = float(problem.rfc[0])
        s = self.settings
        if problem.law.associated:
            s.calls.append((rf, True, threading.current_thread().name, False))
            lam = s.assoc / rf
            return Stability(stable=lam >= 1.0, margin=lam - 1.0, info={"load_multiplier": lam})
        stable = rf <= s.limit
        for _ in range(20 if stable else 5):
            if self.interrupted.is_set():
                s.calls.append((rf, False, threading.current_thread().name, True))
                raise Interrupted("scripted")
            time.sleep(0.002)
        s.calls.append((rf, False, threading.current_thread().name, False))
        if stable and s.near:
            return Stability(stable=True, margin=1e-3, solves=20, info={"substitute_load_multiplier": 1.001})
        return Stability(stable=stable, solves=20 if stable else 5)


def _search(limit: float, workers: int, near: bool = False):
    script = _Script(limit, near=near)
    m = model(f"strength_reduction.workers={workers}")
    m = replace(m, backend=_ConcurrentScripted(script))
    before = threading.active_count()
    res = factor_of_safety(m)
    assert threading.active_count() == before  # no worker thread outlives the search
    return res, script


def _plain(trials):
    return [{k: v for k, v in t.items() if k != "solved_ahead"} for t in trials]


@pytest.mark.parametrize("near", [False, True])
@pytest.mark.parametrize("limit", [1.3700, 1.3586, 1.3575, 1.3539, 1.3479, 1.2, 1.05])
def test_two_workers_run_the_same_search_as_one(limit, near):
    one, _ = _search(limit, 1, near)
    two, script = _search(limit, 2, near)
    assert (two.fos, two.bracket, two.solves) == (one.fos, one.bracket, one.solves)
    assert _plain(two.trials) == _plain(one.trials)
    assert not any("solved_ahead" in t for t in one.trials)
    ahead = [t["rf"] for t in two.trials if t.get("solved_ahead")]
    used = [rf for rf, assoc, thread, stopped in script.calls if thread.startswith("pfemkit-trial") and not stopped]
    assert set(ahead) <= set(used)
    start = two.associated.bracket[0] * (1 - 3 * 0.005)
    if limit < start:
        # the start is unstable: the trial below it was solved beside it, and used
        assert ahead and ahead[0] == two.trials[2]["rf"]
    # the gravity balance ran beside the associated search (the scripted balance is one solve, no check)
    assert all(not a or thread == "MainThread" for _, a, thread, _ in script.calls)


def test_a_trial_solved_ahead_and_not_needed_is_interrupted():
    # the first trial is stable, so the one below it, started beside it, is not needed
    workers = TrialWorkers(_ConcurrentScripted(_Script(2.0)), 2)
    release = threading.Event()

    def long_check(backend):
        release.wait(5)
        return backend.stability(_Problem(1.0))

    with workers:
        future = workers.submit(long_check)
        assert future is not None and workers.submit(long_check) is None  # one spare worker, busy
        workers.cancel(future)
        release.set()
    assert interrupted_result(future) is None


@dataclass
class _Problem:
    rf: float

    @property
    def rfc(self):
        return np.array([self.rf])

    @property
    def law(self):
        return type("Law", (), {"associated": False})()


def test_workers_need_a_backend_that_allows_concurrent_checks():
    class Sequential(_ConcurrentScripted):
        concurrent_checks = False

    assert not TrialWorkers(Sequential(_Script(1.0)), 2).enabled
    assert not TrialWorkers(_ConcurrentScripted(_Script(1.0)), 1).enabled


def test_clarabel_search_in_two_workers_is_the_search_in_one():
    # Case 1 coarse, ψ = 0: the same trials to the last bit, with the balance and one trial solved beside
    one = factor_of_safety(model("strength_reduction.workers=1"))
    two = factor_of_safety(model("strength_reduction.workers=2"))
    assert (two.fos, two.bracket, two.solves) == (one.fos, one.bracket, one.solves)
    assert _plain(two.trials) == _plain(one.trials)


def test_a_chain_skips_a_cancelled_task_and_stops_only_the_running_one():
    gate, ran = threading.Event(), []

    def work(name):
        def run(backend):
            gate.wait(5)
            if backend.interrupted.is_set():
                raise Interrupted(name)
            ran.append(name)
            return name

        return run

    with TrialWorkers(_ConcurrentScripted(_Script(1.0)), 2) as workers:
        chain = workers.submit_chain([work("a"), work("b"), work("c")])
        assert chain is not None
        a, b, c = chain
        while not a.running():
            time.sleep(0.001)
        workers.cancel(a)  # running: stopped at its next solve
        workers.cancel(b)  # pending: never runs
        gate.set()
        assert c.result(5) == "c"  # the next task runs with its own stop flag
    assert interrupted_result(a) is None and b.cancelled() and ran == ["c"]


def test_a_worker_is_idle_again_when_its_last_answer_arrives():
    # the search asks for the next trial ahead right after taking an answer (the gravity balance)
    with TrialWorkers(_ConcurrentScripted(_Script(1.0)), 2) as workers:
        for k in range(20):
            future = workers.submit(lambda backend, k=k: k)
            assert future is not None and future.result(5) == k
