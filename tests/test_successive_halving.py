"""successive_halving: rungs, ASHA promotions decided in canonical order, resumed controllers."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopt.envs.rem2d.problem import Rem2DProblem
from coopt.services.experiment.spec import SpecError, validate
from coopt.strategies.budget import Strategy
from coopt.strategies.run import RunScheduler
from coopt.strategies.search.tournament_ga import TournamentGA
from coopt.strategies.tasks import Allowance
from coopt.workers.learners import make_learner
from coopt.workers.protocol import stop_predicate
from tests.fakes import VectorProblem
from tests.service_harness import TINY
from tests.test_retrain_seed import RecordingRem2D
from tests.test_strategies import simulate as simulate_run

QUANTITY, LENGTH = 40, 100


@dataclass(frozen=True)
class FakeResult:
    fitness: float
    steps: int
    resume: dict[str, Any] | None = None
    curve: list[tuple[int, float]] | None = None
    stopped_early: bool = False


def fake_train(task) -> FakeResult:
    """A training whose episode ``i`` scores a fixed noisy value of (design, seed, i): fitness is
    the best of the first ``quantity`` episodes, a resumed training charges only its new ones, and
    with an early-stopping rule it reports progress every 4 episodes and stops where the worker's
    rule (``stop_predicate``) says so."""
    genes = float(np.sum(task.design["genes"]))
    scores = genes * (1 - 1 / (2 + np.arange(task.quantity))) + np.random.default_rng(task.seed).normal(
        0, 0.1, task.quantity
    )
    start = len(task.resume["scores"]) if task.resume else 0
    end, curve, stopped = task.quantity, None, False
    stop = stop_predicate(task)
    if stop is not None:
        curve = []
        for done in range(min(start + 4, end), end + 1, 4):
            curve.append(((done - start) * task.length, float(scores[:done].max())))
            if stop(*curve[-1]) and done < end:
                end, stopped = done, True
                break
    return FakeResult(
        float(scores[:end].max()), (end - start) * task.length, {"scores": scores[:end].tolist()}, curve, stopped
    )


def sh_scheduler(
    budget: float,
    total: int,
    *,
    eta: int = 3,
    resumes: bool = True,
    early_stop=None,
    seed: int = 1,
    population: int = 8,
):
    strategy = Strategy("successive_halving", budget, eta=eta, early_stop=early_stop)
    rungs = [Allowance(q, n, q * n) for q, n in strategy.rungs(QUANTITY, LENGTH)]
    search = TournamentGA(VectorProblem(), np.random.default_rng(seed), population=population, tournament_size=2)
    return RunScheduler(strategy, search, total, rungs[0], rungs[-1], seed, rungs=rungs, resumes=resumes)


def simulate(s: RunScheduler, workers: int = 1, order_seed: int = 0, train=fake_train):
    """The strategies' simulation (tests/test_strategies.py), trained by ``fake_train`` by default."""
    return simulate_run(s, workers, order_seed, train)


def summary(committed):
    return [
        (c.task.key, c.task.allowance, c.task.stop_below, c.result.fitness, c.steps_total, c.best_fitness)
        for c in committed
    ]


def test_rungs_grow_by_eta_up_to_the_full_budget():
    assert Strategy("successive_halving", 0.1).rung_fractions() == [0.1, 0.3, 0.9, 1.0]
    assert Strategy("successive_halving", 0.25, eta=3).rungs(64, 424) == [(16, 424), (48, 424), (64, 424)]
    assert Strategy("successive_halving", 0.25, knob="length", eta=2).rungs(64, 424) == [
        (64, 106),
        (64, 212),
        (64, 424),
    ]
    assert Strategy("retrain_end", 0.25).rung_fractions() == [0.25]


@pytest.mark.parametrize(
    "strategy, message",
    [
        (
            {"name": "successive_halving", "budget_per_design": 0.25, "eta": 1},
            "strategies.0.eta: Input should be greater than or equal to 2",
        ),
        ({"name": "successive_halving", "budget_per_design": 0.25, "eta": 2.5}, "strategies.0.eta"),
        (
            {"name": "retrain_end", "budget_per_design": 0.25, "eta": 3},
            "strategies.0.eta: eta is only for successive_halving",
        ),
        (
            {"name": "successive_halving", "budget_per_design": 0.1},
            "strategies.0.budget_per_design: budget_per_design 0.1 leaves quantity at 0",
        ),
        (
            {"name": "successive_halving", "budget_per_design": 1.0},
            "strategies.0.budget_per_design: budget_per_design must be below 1",
        ),
        (  # its rung 0 would be rounded to the full budget (schemathesis found it: a 500 before)
            {"name": "successive_halving", "budget_per_design": 0.9999999999999999},
            "strategies.0.budget_per_design: budget_per_design must be below 1",
        ),
    ],
)
def test_bad_successive_halving_specs_name_the_field(strategy, message):
    with pytest.raises(SpecError, match="^" + message.replace("(", r"\(").replace(")", r"\)")):
        validate({**TINY, "strategies": [strategy]})


def test_spec_resolves_rungs_and_charges_resumed_promotions_only_their_new_steps():
    experiment = validate(
        {
            **TINY,
            "problem_params": {"quantity": 12, "length": 100},
            "strategies": [{"name": "successive_halving", "budget_per_design": 0.25, "eta": 4}],
        }
    )
    run = experiment.runs[0]
    assert [(r.quantity, r.length) for r in run.rung_allowances] == [(3, 100), (12, 100)]
    assert run.resumes and run.search_allowance == run.rung_allowances[0]
    assert run.retrain_allowance == run.rung_allowances[-1]
    on_length = validate(
        {**TINY, "knob": "length", "strategies": [{"name": "successive_halving", "budget_per_design": 0.5}]}
    )
    assert not on_length.runs[0].resumes  # a longer episode cannot continue a shorter one's optimiser


def promotions_follow_the_asha_rule(committed, eta, top_rung):
    """Replay the commits: every promotion to rung k+1 is a design in the top floor(n/eta) of
    rung k at the commit just before it, and every such design is promoted (unless stopped early)."""
    rows: dict[int, list[tuple[float, int]]] = {}
    promoted: dict[int, set[int]] = {}
    stopped = {(c.task.rung, c.task.design_id) for c in committed if c.result.stopped_early}
    for i, c in enumerate(committed):
        rung = c.task.rung
        if rung:
            assert c.task.design_id in promoted.setdefault(rung - 1, set())
        if rung == top_rung:
            continue
        rows.setdefault(rung, []).append((c.result.fitness, c.task.design_id))
        top = sorted(rows[rung], key=lambda r: (-r[0], r[1]))[: len(rows[rung]) // eta]
        fresh = [d for _, d in top if d not in promoted.setdefault(rung, set())]
        assert len(fresh) <= 1
        if fresh:
            promoted[rung].add(fresh[0])
            if (rung, fresh[0]) in stopped:  # a training stopped early is never promoted
                continue
            nxt = committed[i + 1].task  # a promotion always fits, so it commits right after
            assert (nxt.rung, nxt.design_id) == (rung + 1, fresh[0])
    return promoted


def test_promotions_follow_asha_and_the_top_rung_is_the_full_budget():
    s = sh_scheduler(0.1, 60_000)
    committed = simulate(s, workers=3)
    promoted = promotions_follow_the_asha_rule(committed, 3, top_rung=3)
    top = [c for c in committed if c.task.rung == 3]
    assert top and all(c.task.quantity == QUANTITY and c.task.rung_budget == 1.0 for c in top)
    assert all(c.task.phase == ("search" if c.task.rung == 0 else "retrain") for c in committed)
    designs = sum(c.task.rung == 0 for c in committed)
    # as in ASHA, a design entering the top 1/eta later is promoted too: at least n/eta overall
    assert designs // 3 <= len(promoted[0]) < designs
    # resumed promotions are charged their new episodes only: 4 -> 12 -> 36 -> 40
    assert {c.task.rung: c.task.allowance for c in committed} == {0: 400, 1: 800, 2: 2400, 3: 400}
    assert committed[-1].steps_total == s.steps_used == sum(c.result.steps for c in committed) <= 60_000


def test_the_search_is_told_rung_zero_fitness():
    s = sh_scheduler(0.25, 40_000)
    told = []
    tell = s.search.tell
    s.search.tell = lambda fitnesses: (told.extend(fitnesses), tell(fitnesses))
    committed = simulate(s, workers=2)
    rung0 = [c.result.fitness for c in committed if c.task.rung == 0]
    assert told and told == rung0[: len(told)]


@settings(max_examples=25, deadline=None)
@given(
    budget=st.sampled_from([0.1, 0.25, 0.5]),
    eta=st.sampled_from([2, 3, 4]),
    resumes=st.booleans(),
    early_stop=st.sampled_from([None, "median"]),
    total=st.integers(8_000, 60_000),
    workers=st.integers(2, 6),
    order_seed=st.integers(0, 1000),
)
def test_any_number_of_workers_and_finishing_order_gives_the_same_run(
    budget, eta, resumes, early_stop, total, workers, order_seed
):
    def make():
        return sh_scheduler(budget, total, eta=eta, resumes=resumes, early_stop=early_stop)

    sequential = simulate(make())
    if not sequential:  # one design's whole chain of promotions does not fit (the spec refuses it)
        return
    parallel_s = make()
    parallel = simulate(parallel_s, workers=workers, order_seed=order_seed)
    assert summary(parallel) == summary(sequential)
    assert parallel_s.steps_used <= total  # the ledger never exceeds the total
    assert parallel and parallel[-1].steps_total == parallel_s.steps_used
    promotions_follow_the_asha_rule(parallel, eta, len(parallel_s.strategy.rung_fractions()) - 1)


def test_unresumed_promotions_restart_with_the_search_seed_and_are_charged_in_full():
    s = sh_scheduler(0.25, 60_000, resumes=False)
    committed = simulate(s, workers=2)
    seeds = {c.task.design_id: c.task.seed for c in committed if c.task.rung == 0}
    promoted = [c for c in committed if c.task.rung]
    assert promoted and all(c.task.resume is None and c.task.seed == seeds[c.task.design_id] for c in promoted)
    assert {c.task.rung: c.task.allowance for c in promoted} == {1: 3000, 2: 4000}


# -- resumed controllers on the real gym-rem 2D problem ---------------------------------------------


def design_with_params(problem, minimum=8):
    rng = np.random.default_rng(11)
    return next(d for d in (problem.sample_design(rng) for _ in range(50)) if problem.n_params(d) >= minimum)


def train(learner_name, design, quantity, seed=5, resume=None):
    problem = RecordingRem2D()
    learner = make_learner(learner_name, {})
    outcome = list(learner.train(problem, design, quantity, 60, seed, resume=resume))[-1]
    return outcome, problem.episodes


@pytest.mark.parametrize("learner_name, cuts", [("cmaes", [5, 19, 40]), ("de", [7, 40])])
def test_resuming_gives_exactly_the_uninterrupted_training(learner_name, cuts):
    """Rung after rung (cuts inside a CMA-ES generation of 14 included), the resumed training
    ends with the uninterrupted one's controller and fitness, simulating only its new episodes."""
    design = design_with_params(Rem2DProblem())
    whole, whole_episodes = train(learner_name, design, cuts[-1])
    state, simulated, charged = None, [], 0
    for quantity in cuts:
        outcome, episodes = train(learner_name, design, quantity, resume=state)
        simulated += episodes
        charged += outcome.steps
        state = outcome.resume
    assert simulated == whole_episodes  # the same episodes, each simulated once
    assert (outcome.fitness, outcome.controller) == (whole.fitness, whole.controller)
    assert charged == whole.steps and outcome.steps < whole.steps
    assert outcome.resume["fitnesses"] == whole.resume["fitnesses"]


# -- end to end: coopt run's pipeline with real Ray, SQLite and Parquet ------------------------------

BEYOND = {
    "name": "beyond",
    "problem": "rem2d",
    "total_steps": 8_000,
    "seeds": [1],
    "strategies": [
        {"name": "successive_halving", "budget_per_design": 0.25, "eta": 2},
        {"name": "retrain_end", "budget_per_design": 0.25, "early_stop": "median"},
    ],
    "problem_params": {"quantity": 16, "length": 60},
    "search_params": {"population": 4},
}


@pytest.fixture(scope="module")
def beyond_runs(ray_session, tmp_path_factory):
    """BEYOND through ``coopt run``'s pipeline on 1 and on 2 workers: the two experiment folders."""
    from coopt.services.experiment.runner import run_experiment

    out = tmp_path_factory.mktemp("beyond")
    return [run_experiment(validate(BEYOND), out / f"w{n}", workers=n, progress=False) for n in (1, 2)]


def test_end_to_end_on_one_and_two_workers(beyond_runs):
    import sqlite3

    import pandas as pd
    import pyarrow.parquet as pq

    from coopt.services.analysis import statistics
    from coopt.services.storage.evaluation_log import TIMING_COLUMNS

    folders = beyond_runs
    one, two = (
        pq.read_table(f / "evaluations.parquet").to_pandas().drop(columns=list(TIMING_COLUMNS)) for f in folders
    )
    pd.testing.assert_frame_equal(one, two)
    conn = sqlite3.connect(folders[0] / "state.sqlite")
    for run_id, group in one.groupby("run_id"):
        used = conn.execute("SELECT SUM(used) FROM ledger WHERE run_id = ?", (run_id,)).fetchone()[0]
        assert used == group.steps.sum() == group.steps_total.iloc[-1] <= BEYOND["total_steps"]
    halving = one[one.strategy == "successive_halving"]
    assert (
        set(halving.rung) == {0, 1, 2}
        and (halving.phase == halving.rung.map({0: "search", 1: "retrain", 2: "retrain"})).all()
    )
    assert list(halving.groupby("rung").quantity.first()) == [4, 8, 16]
    promoted = halving[halving.rung > 0]
    assert (promoted.steps == 4 * 61 * 2 ** (promoted.rung - 1)).all()  # charged their new episodes only
    stopped = one[one.strategy == "retrain_end"]
    assert stopped.stopped_early.any() and not stopped[stopped.phase == "retrain"].stopped_early.any()
    assert (stopped[stopped.stopped_early].steps < 4 * 61).all()
    quality = {c.label: c for c in statistics.curves(statistics.load(folders[0]))}
    top = halving[halving.rung == 2].fitness.max()
    assert statistics.final_values(quality["successive_halving @ 0.25"])[0] == top


def test_through_the_service_rows_events_and_summary_equal_coopt_runs(beyond_runs, tmp_path):
    import pandas as pd

    from tests.service_harness import Server, check_ledger, rows

    server = Server(tmp_path / "data", "--workers", "2").start()
    try:
        assert server.submit(BEYOND).status_code == 201
        events = list(server.events("beyond"))
        status = server.status("beyond")
        served = rows(server.parquet("beyond"))
        summary = server.http.get("/experiments/beyond/summary").json()
        figure = server.http.get("/experiments/beyond/figures/best_so_far.png")
    finally:
        server.stop()
    assert status["status"] == "finished"
    check_ledger(status, served)
    ran = rows(beyond_runs[0] / "evaluations.parquet")
    pd.testing.assert_frame_equal(served, ran)
    evaluations = [data for kind, _, data in events if kind == "evaluation"]
    assert {e["rung"] for e in evaluations} == {0, 1, 2} and any(e["stopped_early"] for e in evaluations)
    table = {row["configuration"]: row for row in summary["table"]}
    top = ran[(ran.strategy == "successive_halving") & (ran.rung == 2)].fitness.max()
    assert table["successive_halving @ 0.25"]["final_mean"] == pytest.approx(top)
    assert figure.status_code == 200 and figure.content.startswith(b"\x89PNG")
