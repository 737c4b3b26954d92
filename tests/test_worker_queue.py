"""Each actor's queue of tasks: its depth, withdrawing queued tasks, and work stealing through real Ray.

That the rows do not depend on the queueing is tested in test_end_to_end.py
(the pool's run against one task at a time in-process). The long task's
episodes wait at a gate (tests/gate.py) until the test opens it, so what is
queued behind it is still queued when the test looks, whatever the machine's speed.
"""

from __future__ import annotations

import time
from dataclasses import replace

import pytest
from hypothesis import given
from hypothesis import strategies as st

from coopt.envs.rem2d.problem import Rem2DProblem
from coopt.workers.actor import Trainer
from coopt.workers.pool import LONG_TASK_S, MAX_DEPTH, QUEUE_S, WorkerPool, free_slots, queue_depth
from coopt.workers.protocol import Result, Task
from tests.gate import Gate
from tests.test_successive_halving import design_with_params

PROBLEM = Rem2DProblem(engine="pymunk")
DESIGN = design_with_params(PROBLEM)


def task(task_id: str, quantity: int = 1, length: int = 10) -> Task:
    return Task(
        task_id=task_id,
        run_id="r",
        problem="rem2d",
        problem_params={"engine": "pymunk"},
        learner="cmaes",
        learner_params={"popsize": 4},
        phase="search",
        design_id=0,
        design=DESIGN,
        quantity=quantity,
        length=length,
        allowance=quantity * PROBLEM.episode_charge(length),
        seed=3,
    )


def test_only_short_tasks_are_queued_and_as_many_as_fill_queue_s():
    assert queue_depth(None) == 1  # not measured yet: one task per actor, as with no queue
    assert queue_depth(LONG_TASK_S) == queue_depth(600.0) == 1
    assert queue_depth(QUEUE_S / 4) == 5
    assert queue_depth(1e-9) == MAX_DEPTH


@given(st.integers(1, MAX_DEPTH), st.integers(0, MAX_DEPTH))
def test_an_actor_is_refilled_only_once_half_empty_and_never_beyond_the_depth(depth, held):
    free = free_slots(held, depth)
    assert free >= 0 and (free == 0 or held + free == depth)
    assert (free > 0) == (held <= depth // 2)


def test_withdrawn_tasks_are_skipped_and_begun_ones_cannot_be_withdrawn():
    trainer = Trainer("w")
    stream = trainer.train_all([task("a"), task("b"), task("c")])
    next(stream)  # "a" has begun
    assert trainer.withdraw(["a", "b"]) == ["b"]
    answered = [m.task_id for m in stream if isinstance(m, Result)]
    assert answered == ["a", "c"]
    # a withdrawn task given to this trainer again (another call) runs
    assert [m.task_id for m in trainer.train_all([task("b")]) if isinstance(m, Result)] == ["b"]


def long_task(task_id: str, gate: Gate) -> Task:
    """A task that lasts until ``gate`` opens: short tasks end before it, whatever the machine."""
    short = task(task_id, quantity=4)
    return replace(
        short, problem="tests.gate:GatedRem2D", problem_params={**short.problem_params, "gate": str(gate.folder)}
    )


def drain(pool: WorkerPool, until, timeout_s: float = 120.0) -> list[Result]:
    results: list[Result] = []
    deadline = time.monotonic() + timeout_s
    while not until(results):
        assert time.monotonic() < deadline, f"timed out with {[r.task_id for r in results]}"
        results += [m for m in pool.poll(0.2) if isinstance(m, Result)]
    return results


@pytest.fixture(scope="module")
def pool(ray_session):
    pool = WorkerPool(workers=2)
    deadline = time.monotonic() + 120
    while pool.size < 2:
        assert time.monotonic() < deadline
        pool.poll(0.2)
    yield pool
    pool.shutdown()


def measure_short_tasks(pool: WorkerPool, prefix: str) -> None:
    """Run short tasks until the pool's mean task length makes it queue (a long task raised it)."""
    for i in range(200):
        if pool.depth > 2:
            return
        pool.submit([task(f"{prefix}-{i}-{j}") for j in range(pool.idle)])
        drain(pool, lambda results: not pool.busy)
    raise AssertionError(f"depth {pool.depth} after 200 rounds of short tasks")


def test_an_actor_out_of_work_takes_the_task_queued_behind_a_long_one(pool, tmp_path):
    assert pool.idle == 2  # tasks not measured yet: one per actor
    measure_short_tasks(pool, "warm")
    assert pool.idle == 2 * pool.depth  # short tasks measured: queues
    gate = Gate(tmp_path / "gate")
    pool.submit([long_task("long", gate), task("s1"), task("queued"), task("s2")])
    held = {info.worker: list(info.tasks) for info in pool.info.values()}
    assert sorted(held.values()) == [["long", "queued"], ["s1", "s2"]]
    drain(pool, lambda results: {"s1", "s2"} <= {r.task_id for r in results})
    pool.balance()
    stealer = next(name for name, tasks in held.items() if tasks == ["s1", "s2"])
    assert pool.info[stealer].tasks == ["queued"]
    (queued,) = drain(pool, lambda results: "queued" in {r.task_id for r in results})
    assert queued.worker == stealer  # ... while the long one still waits
    gate.open()
    drain(pool, lambda results: "long" in {r.task_id for r in results})
    assert not pool.busy and all(not info.tasks for info in pool.info.values())


def test_stopping_a_queued_task_withdraws_it_and_no_result_comes(pool, tmp_path):
    measure_short_tasks(pool, "warm-again")  # the long task raised the mean
    gate = Gate(tmp_path / "gate")
    pool.submit([long_task("long-2", gate), task("other"), task("dropped")])
    assert [info.tasks for info in pool.info.values()] == [["long-2", "dropped"], ["other"]]
    pool.stop("dropped")
    gate.open()
    results = drain(pool, lambda results: {"long-2", "other"} <= {r.task_id for r in results})
    assert "dropped" not in {r.task_id for r in results}
    assert not pool.busy
