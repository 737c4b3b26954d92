"""The Stop message at the trainer: a marked task ends at its next episode with the steps it used."""

from __future__ import annotations

from coopt.workers.actor import Trainer
from coopt.workers.protocol import Progress, Result, Task
from tests.test_worker_queue import PROBLEM
from tests.test_worker_queue import task as queued_task

CHARGE = PROBLEM.episode_charge(60)


def task(task_id: str, quantity: int = 12) -> Task:
    """A CMA-ES training of ``quantity`` episodes of 60 steps on gym-rem 2D (pymunk)."""
    return queued_task(task_id, quantity, length=60)


def test_a_stop_ends_the_running_task_after_its_current_episode():
    trainer = Trainer("w")
    stream = trainer.train(task("a"))
    first = next(stream)
    assert isinstance(first, Progress) and first.steps == 4 * CHARGE  # one generation of 4 episodes
    trainer.stop("a")
    result = list(stream)[-1]
    assert isinstance(result, Result) and result.stopped_early and not result.failed
    assert result.steps == 5 * CHARGE < task("a").allowance


def test_a_stop_before_the_task_starts_stops_it_and_one_for_another_task_does_nothing():
    trainer = Trainer("w")
    trainer.stop("early")
    assert list(trainer.train(task("early")))[-1].steps == CHARGE  # after its first episode
    trainer.stop("finished-long-ago")
    whole = list(trainer.train(task("b")))[-1]
    assert not whole.stopped_early and whole.steps == task("b").allowance
    again = list(trainer.train(task("early")))[-1]  # its mark was cleared when it ended
    assert not again.stopped_early and again.steps == task("early").allowance
