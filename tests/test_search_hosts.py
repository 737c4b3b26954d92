"""Slow searches (MCTS) in search hosts, off the coordinator's loop: the same designs as asked inline,
errors that name their run, a run that resumes through a new host, and a host that ends with its
coordinator (a real ``coopt serve`` killed with -9 mid-run, then restarted: the rows of an
uninterrupted run)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from multiprocessing.connection import wait
from pathlib import Path

import numpy as np
import pandas as pd
import psutil
import pytest

from coopt.envs.registry import make_problem
from coopt.services.experiment.engine import ExperimentEngine
from coopt.services.experiment.runner import run_experiment
from coopt.services.experiment.search_hosts import SearchFailed, SearchHosts, SearchSpec
from coopt.services.experiment.spec import ALLOW_MODULE_PLUGINS, validate
from coopt.services.storage.evaluation_log import TIMING_COLUMNS
from coopt.services.storage.store import ExperimentStore
from coopt.strategies.search import make_search
from coopt.strategies.search.base import Search
from coopt.strategies.search.mcts import MCTS
from coopt.strategies.search.tournament_ga import TournamentGA
from coopt.workers.actor import Trainer
from tests.gate import Gate, gated
from tests.service_harness import Server, check_ledger, rows

ANSWER_S = 120.0  # bounds a broken host only: an answer takes milliseconds

SPEC = {  # two MCTS runs of a handful of tiny designs each, one of them retraining at the end
    "name": "apart",
    "problem": "robogrammar",
    "total_steps": 96,
    "seeds": [1],
    "strategies": [
        {"name": "single_phase", "budget_per_design": 1.0},
        {"name": "retrain_end", "budget_per_design": 0.5},
    ],
    "problem_params": {"quantity": 4, "length": 4},
    "learner_params": {"first_samples": 8, "horizon": 4},
}


def answer(search) -> list:
    while (batch := search.answer()) is None:
        assert wait([search.waitable], timeout=ANSWER_S), "the host did not answer"
    return batch


def test_only_searches_that_say_so_are_slow():
    assert MCTS.slow and not TournamentGA.slow and not Search.slow


def test_searches_in_one_host_ask_what_they_ask_inline():
    problem = make_problem("robogrammar", {})
    with SearchHosts(processes=1) as hosts:
        apart = [hosts.open(SearchSpec("mcts", {}, "robogrammar", {}, seed), f"run-{seed}") for seed in (3, 4)]
        assert apart[0].pid == apart[1].pid  # one process holds both: their answers are told apart
        here = [make_search("mcts", problem, np.random.default_rng(seed), {}) for seed in (3, 4)]
        fitness = np.random.default_rng(0)
        told: list[list[float] | None] = [None, None]
        for _ in range(12):
            for search in apart:  # both asked before either answer is taken
                search.request(told[apart.index(search)], 0.0)
            for i, (remote, local) in enumerate(zip(apart, here)):
                if told[i] is not None:
                    local.tell(told[i])
                assert answer(remote) == local.ask(0.0)
                told[i] = [float(fitness.normal())]


def test_a_search_that_raises_fails_naming_its_run_and_the_error():
    with SearchHosts() as hosts:
        search = hosts.open(SearchSpec("mcts", {}, "robogrammar", {}, 0), "exp/single_phase-1-s1")
        search.request(None, 0.0)
        answer(search)
        search.request([1.0, 2.0], 0.0)  # MCTS asked one design: two fitnesses are wrong
        with pytest.raises(SearchFailed, match=r"exp/single_phase-1-s1: the search raised ValueError: mcts: tell"):
            answer(search)


def test_a_host_that_dies_fails_its_run_and_the_next_run_gets_a_new_one():
    with SearchHosts(processes=1) as hosts:
        search = hosts.open(SearchSpec("mcts", {}, "robogrammar", {}, 0), "exp/run-a")
        os.kill(search.pid, signal.SIGKILL)
        psutil.Process(search.pid).wait(timeout=ANSWER_S)
        with pytest.raises(SearchFailed, match=r"exp/run-a: .*search host \(pid \d+\) ended"):
            search.request(None, 0.0)
            answer(search)
        search.close()
        other = hosts.open(SearchSpec("mcts", {}, "robogrammar", {}, 0), "exp/run-b")
        assert other.pid != search.pid
        other.request(None, 0.0)
        assert len(answer(other)) == 1


def test_a_host_ends_when_its_coordinator_is_killed(tmp_path):
    script = (
        "import sys\n"
        "from coopt.services.experiment.search_hosts import SearchHosts, SearchSpec\n"
        "hosts = SearchHosts()\n"
        "search = hosts.open(SearchSpec('mcts', {}, 'robogrammar', {}, 0), 'x')\n"
        "print(search.pid, flush=True)\n"
        "sys.stdin.read()\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", script], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    host = psutil.Process(int(parent.stdout.readline()))
    assert host.is_running()
    parent.kill()  # no close(), no atexit: only the socket's end of file tells the host
    parent.wait()
    host.wait(timeout=ANSWER_S)


def drive_here(engine: ExperimentEngine, results: int | None = None) -> int:
    """Train ``engine``'s tasks one at a time in this process, waiting for its hosts when it asks
    nothing else; stop after ``results`` results (the rest as a killed coordinator leaves it)."""
    trainer, done = Trainer("in-process"), 0
    while not engine.done and done != results:
        task = engine.next_task()
        engine.flush()
        if task is None:
            if engine.done:  # the call that found nothing left finished the last run
                break
            assert engine.searching, "stalled: no task and no search thinking"
            assert wait({s.waitable for s in engine.searching}, timeout=ANSWER_S), "the host did not answer"
            continue
        engine.on_result(list(trainer.train(task))[-1])
        engine.flush()
        done += 1
    return done


def logged(folder: Path) -> pd.DataFrame:
    store = ExperimentStore(folder / "state.sqlite")
    store.export_parquet(folder / "evaluations.parquet")
    store.close()
    return pd.read_parquet(folder / "evaluations.parquet").drop(columns=list(TIMING_COLUMNS))


@pytest.fixture(scope="module")
def inline(tmp_path_factory) -> pd.DataFrame:
    """The spec's rows with every search asked in this process."""
    folder = tmp_path_factory.mktemp("inline")
    store = ExperimentStore(folder / "state.sqlite")
    engine = ExperimentEngine(validate(SPEC), store)
    drive_here(engine)
    assert engine.done and not any(run.apart for run in engine.runs)
    store.close()
    return logged(folder)


def test_mcts_runs_in_hosts_write_the_rows_asked_inline(inline, tmp_path):
    store = ExperimentStore(tmp_path / "state.sqlite")
    with SearchHosts(processes=1) as hosts:  # both runs' searches in one host
        engine = ExperimentEngine(validate(SPEC), store, search_hosts=hosts)
        assert all(run.apart is not None for run in engine.runs)
        drive_here(engine)
    assert engine.done
    store.close()
    frame = logged(tmp_path)
    assert set(frame.phase) == {"search", "retrain"}
    pd.testing.assert_frame_equal(frame, inline)


def test_a_run_stopped_mid_search_resumes_through_a_new_host_to_the_same_rows(inline, tmp_path):
    store = ExperimentStore(tmp_path / "state.sqlite")
    with SearchHosts() as hosts:  # the first coordinator: a third of the results in, then gone
        first = ExperimentEngine(validate(SPEC), store, search_hosts=hosts)
        assert drive_here(first, results=len(inline) // 3) == len(inline) // 3
    assert not first.done
    store.close()
    store = ExperimentStore(tmp_path / "state.sqlite")
    with SearchHosts() as hosts:
        second = ExperimentEngine(validate(SPEC), store, search_hosts=hosts)
        drive_here(second)
    assert second.done
    store.close()
    pd.testing.assert_frame_equal(logged(tmp_path), inline)


def search_hosts_of(process: psutil.Process) -> list[psutil.Process]:
    return [
        child
        for child in process.children(recursive=True)
        if "coopt.services.experiment.search_hosts" in " ".join(child.cmdline())
    ]


def test_kill_9_mid_mcts_run_ends_its_hosts_and_a_restart_matches_an_uninterrupted_run(ray_session, tmp_path):
    gate = Gate(tmp_path / "gate")
    served = gated(SPEC, gate)
    reference_gate = Gate(tmp_path / "reference-gate")
    reference_gate.open()
    reference = rows(
        run_experiment(validate(gated(SPEC, reference_gate)), tmp_path / "reference", workers=1, progress=False)
        / "evaluations.parquet"
    )
    trainings = len(reference)

    data = tmp_path / "data"
    first = Server(data, "--workers", "2", ALLOW_MODULE_PLUGINS).start()
    try:
        assert first.submit(served).status_code == 201

        def a_third_in() -> dict | None:
            status = first.status(served["name"])
            return status if status["evaluations"] >= trainings // 3 else None

        at_kill = gate.hold_until(a_third_in, step=1, limit=trainings - 1, alive=lambda: True)
        hosts = search_hosts_of(psutil.Process(first.process.pid))
        assert hosts, "the MCTS runs' searches are not in a search host"
        first.kill()
        for host in hosts:
            host.wait(timeout=ANSWER_S)  # gone with its coordinator: nothing left behind
    finally:
        first.stop()
        gate.open()
    assert at_kill["status"] == "running" and at_kill["evaluations"] < trainings

    second = Server(data, "--workers", "2", ALLOW_MODULE_PLUGINS).start()
    try:
        status = second.wait_status(served["name"], "finished")
        log = rows(second.parquet(served["name"]))
    finally:
        second.stop()
    check_ledger(status, log)
    pd.testing.assert_frame_equal(log, reference)
    assert json.loads(log.design.iloc[0])["rules"]  # real MCTS designs
