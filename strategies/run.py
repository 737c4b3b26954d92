"""One run (one strategy x one seed) as a deterministic task scheduler.

The scheduler turns a search plus a strategy plus a total budget into tasks,
and takes results back in any order. It commits results in *canonical order*
(design order; a retrain or a promotion right after the row whose commit
triggered it; a final retrain last), so every cumulative column, every "new
best" and every decision is the same whatever the number of workers. What a
strategy does is its class's (``strategies/budget/``), what an early-stop rule
does its class's (``strategies/early_stop/``): the scheduler only asks them.

Budget decisions are exact: a search task is dispatched only when its whole
allowance (plus the retrain or the promotions it may trigger) fits in what
remains. While earlier tasks are still running their cost is bounded by their
allowances and what they may still trigger; if the task fits under that bound
it certainly fits, otherwise the scheduler waits until the earlier tasks have
settled and decides on their actual cost. So a run on one worker and on many
dispatches exactly the same tasks.

Seeds: a search task's seed derives from the run seed and its design id. A
retrain uses the *same* seed as its design's search training by default
(``retrain_seed="search"``, the study's code), so on a deterministic problem
it replays that training and continues it: the question is then "what does
more budget add to this design's training". ``retrain_seed="fresh"`` derives
an independent seed: a retrain is then a new training, and the question is
"how good is this design when trained again", which exposes the winner's
curse of picking the best of many noisy reduced-budget trainings. Promotions
always use the design's search seed (whatever ``retrain_seed`` says).

A slow search (``Search.slow``) may run apart from the scheduler, in another
process (:class:`SearchApart`): the scheduler then asks it in two steps, the
request when the last batch is told in full and the answer when it is in, and
``next_task`` returns None meanwhile (``waiting_for_search``). It asks with the
same arguments in the same order, so the designs, and every row, are the same.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from typing import Any, Literal, Protocol

import numpy as np

from coopt.envs.base import Design
from coopt.strategies.budget import Strategy
from coopt.strategies.early_stop import early_stop_rule
from coopt.strategies.early_stop.base import NO_REFERENCE, StopReference
from coopt.strategies.search.base import Search
from coopt.strategies.tasks import RETRAIN, SEARCH, Allowance, Charged, Committed, PlannedTask

RetrainSeed = Literal["search", "fresh"]
RETRAIN_SEEDS: tuple[RetrainSeed, ...] = ("search", "fresh")


def derive_seed(run_seed: int, *path: int) -> int:
    """A task or search seed derived from the run's master seed (numpy SeedSequence)."""
    return int(np.random.SeedSequence(run_seed, spawn_key=path).generate_state(1)[0])


class SearchApart(Protocol):
    """A search run apart from the scheduler (a slow one, where asking it delays no other run): asked
    in one call, answered in a later one."""

    def request(self, told: list[float] | None, budget_used: float) -> None:
        """Tell ``told`` (the last batch's fitnesses in order; None before the first batch), then ask
        the next batch, as ``Search.tell`` and ``Search.ask`` do."""

    def answer(self) -> list[Design] | None:
        """The batch last requested once it is in, then None until the next request."""


class _SearchHere:
    """A search asked in the scheduler's own process: the answer is in as soon as it is requested."""

    def __init__(self, search: Search) -> None:
        self.search = search
        self._batch: list[Design] | None = None

    def request(self, told: list[float] | None, budget_used: float) -> None:
        if told is not None:
            self.search.tell(told)
        self._batch = self.search.ask(budget_used)

    def answer(self) -> list[Design] | None:
        batch, self._batch = self._batch, None
        return batch


class RunScheduler:
    def __init__(
        self,
        strategy: Strategy,
        search: Search | SearchApart,
        total_steps: int,
        search_allowance: Allowance,
        retrain_allowance: Allowance,
        seed: int,
        retrain_seed: RetrainSeed = "search",
        rungs: Sequence[Allowance] = (),
        resumes: bool = False,
    ) -> None:
        """``rungs``: successive_halving's allowance of each rung (cumulative, rung 0 =
        ``search_allowance``, the last = ``retrain_allowance``); ``resumes``: whether a
        promotion continues the previous rung's training (and so is charged its new steps)."""
        if retrain_seed not in RETRAIN_SEEDS:
            raise ValueError(f"retrain_seed must be one of {', '.join(RETRAIN_SEEDS)}, not {retrain_seed!r}")
        self.strategy = strategy
        self.search = search
        self._asker: SearchApart = _SearchHere(search) if isinstance(search, Search) else search
        self._asking = False  # a batch is requested and its answer not yet in
        self.total_steps = total_steps
        self.search_allowance = search_allowance
        self.retrain_allowance = retrain_allowance
        self.seed = seed
        self.retrain_seed = retrain_seed
        self.resumes = resumes
        self._budget = strategy.for_run(search_allowance, retrain_allowance, rungs, resumes)
        self._early_stop = early_stop_rule(
            strategy.early_stop, search_allowance.steps, total_steps, strategy.early_stop_params
        )
        self._next_design_id = 0
        self._batch: list[Design] = []
        self._batch_start = 0
        self._batch_fitness: dict[int, float] = {}
        self._search_over = False
        self._final_retrain_planned = False
        self._planned: dict[str, PlannedTask] = {}  # dispatched or queued, not yet committed
        self._retrain_queue: deque[PlannedTask] = deque()  # planned, not yet dispatched
        self._canonical: deque[str] = deque()  # keys awaiting commit, in canonical order
        self._received: dict[str, Charged] = {}
        self._steps = 0
        self._search_steps = 0
        self._best: dict[tuple[str, int], float] = {}
        self._best_search_design: tuple[int, Design] | None = None

    # ---- what the coordinator asks -------------------------------------------------

    @property
    def done(self) -> bool:
        return self._search_over and not self._planned and self._final_retrain_settled()

    @property
    def waiting_for_search(self) -> bool:
        """Whether the next design waits for a search running apart to answer (nothing else does)."""
        return self._asking

    @property
    def steps_used(self) -> int:
        return self._steps

    @property
    def unused_steps(self) -> int:
        return self.total_steps - self._steps

    def next_task(self) -> PlannedTask | None:
        """The next task to dispatch, or None when nothing can be dispatched now."""
        if self._retrain_queue:
            return self._retrain_queue.popleft()
        if self._search_over:
            return self._maybe_final_retrain()
        design = self._next_design()
        if design is None:
            return None if self._asking else self._maybe_final_retrain()
        upper, uncertain = self._charge_bound()
        if upper + self._budget.one_design > self.total_steps:
            if not uncertain:
                self._search_over = True
                return self._maybe_final_retrain()
            return None
        design_id = self._next_design_id
        self._next_design_id += 1
        task = self._plan(SEARCH, design_id, design, self.search_allowance, reference=self._early_stop.reference)
        self._canonical.append(task.key)
        return task

    def record(self, key: str, result: Charged) -> list[Committed]:
        """Take a task's result; return the results that became committable, in order."""
        if key not in self._planned:
            raise KeyError(f"no planned task {key!r} awaits a result")
        self._received[key] = result
        committed = []
        while self._canonical and self._canonical[0] in self._received:
            committed.append(self._commit(self._canonical.popleft()))
        return committed

    # ---- internals -----------------------------------------------------------------

    def _next_design(self) -> Design | None:
        """The next design of the current batch, asking for a new batch when allowed."""
        offset = self._next_design_id - self._batch_start
        if offset < len(self._batch):
            return self._batch[offset]
        if len(self._batch_fitness) < len(self._batch):
            return None  # wait: the batch must be told in full before the next is asked
        if not self._asking:
            told = [self._batch_fitness[i] for i in range(len(self._batch))] if self._batch else None
            self._asker.request(told, self._search_steps / self.total_steps)
            self._asking = True
        batch = self._asker.answer()
        if batch is None:
            return None  # wait: the search (running apart) has not answered yet
        self._asking = False
        self._batch = batch
        self._batch_start = self._next_design_id
        self._batch_fitness = {}
        self._early_stop.new_batch()  # every earlier batch is committed: what it tells is final
        if not self._batch:
            self._search_over = True
            return None
        return self._batch[0]

    def _charge_bound(self) -> tuple[int, bool]:
        """Upper bound of everything charged so far, and whether it is still uncertain."""
        upper = self._steps
        for task in self._planned.values():
            upper += task.allowance + self._budget.may_add(task)
        return upper, bool(self._planned)

    def _maybe_final_retrain(self) -> PlannedTask | None:
        """Once every search result is in, retrain the best design (if the strategy ends so)."""
        if (
            not self._budget.final_retrain
            or self._final_retrain_planned
            or self._best_search_design is None
            or any(t.phase == SEARCH for t in self._planned.values())
        ):
            return None
        self._final_retrain_planned = True
        design_id, design = self._best_search_design
        task = self._plan(RETRAIN, design_id, design, self.retrain_allowance)
        self._canonical.append(task.key)
        return task

    def _final_retrain_settled(self) -> bool:
        if not self._budget.final_retrain or self._best_search_design is None:
            return True
        return self._final_retrain_planned and not self._planned

    def _plan(
        self,
        phase: str,
        design_id: int,
        design: Design,
        allowance: Allowance,
        *,
        rung: int = 0,
        resume: dict[str, Any] | None = None,
        reference: StopReference = NO_REFERENCE,
    ) -> PlannedTask:
        task = PlannedTask(
            key=f"{phase}-{design_id}" if rung == 0 else f"rung{rung}-{design_id}",
            phase=phase,
            design_id=design_id,
            design=design,
            quantity=allowance.quantity,
            length=allowance.length,
            allowance=allowance.steps,
            seed=self.task_seed(SEARCH if rung else phase, design_id),
            rung=rung,
            rung_budget=self._budget.rung_budget(phase, rung),
            resume=resume,
            send_resume=self._budget.sends_resume(rung),
            stop_below=reference.stop_below,
            stop_final=reference.stop_final,
            stop_index=reference.stop_index,
        )
        self._planned[task.key] = task
        return task

    def task_seed(self, phase: str, design_id: int) -> int:
        """The training seed of a design's search task or retrain (see the module docstring)."""
        fresh = phase == RETRAIN and self.retrain_seed == "fresh"
        return derive_seed(self.seed, 2 if fresh else 1, design_id)

    def _commit(self, key: str) -> Committed:
        task = self._planned.pop(key)
        result = self._received.pop(key)
        if result.steps > task.allowance:
            raise ValueError(f"task {key} used {result.steps} steps, over its allowance {task.allowance}")
        self._steps += result.steps
        if task.phase == SEARCH:
            self._search_steps += result.steps
            self._batch_fitness[task.design_id - self._batch_start] = result.fitness
            self._early_stop.observe(result)
        where = (task.phase, task.rung)
        is_new_best = result.fitness > self._best.get(where, -np.inf)
        if is_new_best:
            self._best[where] = result.fitness
        if task.phase == SEARCH and is_new_best:
            self._best_search_design = (task.design_id, task.design)
        triggered = [
            self._plan(RETRAIN, t.design_id, t.design, t.allowance, rung=t.rung, resume=t.resume)
            for t in self._budget.triggers(task, result, is_new_best)
        ]
        self._retrain_queue.extend(triggered)
        self._canonical.extendleft(reversed([t.key for t in triggered]))
        return Committed(
            task=task,
            result=result,
            search_steps_total=self._search_steps,
            steps_total=self._steps,
            best_fitness=self._best[where],
            is_new_best=is_new_best,
        )
