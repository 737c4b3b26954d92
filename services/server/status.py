"""An experiment's status as the API shows it, rendered from its runs' standing in the store."""

from __future__ import annotations

from coopt.services.analysis import LOG_NAME
from coopt.services.analysis.figures import FIGURES
from coopt.services.server.record import ExperimentRecord
from coopt.services.server.schemas import (
    TERMINAL_STATES,
    ExperimentStatus,
    LedgerStatus,
    Links,
    PhaseSteps,
    RunStatus,
)
from coopt.services.storage.ledger import Balance
from coopt.services.storage.store import RunSummary
from coopt.strategies.budget import quality_phase


def render_status(record: ExperimentRecord, summaries: list[RunSummary]) -> ExperimentStatus:
    """An experiment's status from its runs' standing in the store."""
    experiment = record.experiment
    stored = {s.run_id: s for s in summaries}
    total = experiment.spec.total_steps
    runs: list[RunStatus] = []
    best: dict[str, float | None] = {}
    for config in experiment.runs:
        summary = stored.get(config.run_id) or RunSummary(
            config.run_id, config.index, "pending", Balance(total, {}, {}), 0, 0, {"search": None, "retrain": None}
        )
        label = config.strategy.label
        quality = summary.best[quality_phase(config.strategy.name)]
        current = best.get(label)
        best[label] = quality if current is None else current if quality is None else max(current, quality)
        runs.append(
            RunStatus(
                run_id=config.run_id,
                configuration=label,
                seed=config.seed,
                status=_run_state(summary.status, record.status),  # type: ignore[arg-type]
                ledger=_ledger(summary.balance),
                evaluations=summary.evaluations,
                designs=summary.designs,
                best_search_fitness=summary.best["search"],
                best_retrain_fitness=summary.best["retrain"],
            )
        )
    return ExperimentStatus(
        id=record.name,
        status=record.status,  # type: ignore[arg-type]
        error=record.error,
        problem=experiment.spec.problem,
        submitted_at=record.submitted_at,
        finished_at=record.finished_at,
        steps_total=total * len(runs),
        steps_used=sum(r.ledger.used for r in runs),
        steps_reserved=sum(r.ledger.reserved for r in runs),
        designs=sum(r.designs for r in runs),
        evaluations=sum(r.evaluations for r in runs),
        best=best,
        runs=runs,
        links=links(record.name),
    )


def links(name: str) -> Links:
    base = f"/experiments/{name}"
    return Links(
        status=base,
        events=f"{base}/events",
        cancel=f"{base}/cancel",
        evaluations=f"{base}/{LOG_NAME}",
        summary=f"{base}/summary",
        figures={figure: f"{base}/figures/{figure}.png" for figure in FIGURES},
    )


def _run_state(stored: str, experiment_state: str) -> str:
    if stored in TERMINAL_STATES:
        return stored
    return "running" if experiment_state == "running" else "incomplete"


def _ledger(balance: Balance) -> LedgerStatus:
    used = PhaseSteps(search=balance.used.get("search", 0), retrain=balance.used.get("retrain", 0))
    reserved = PhaseSteps(search=balance.reserved.get("search", 0), retrain=balance.reserved.get("retrain", 0))
    return LedgerStatus(
        total=balance.total,
        used=used.search + used.retrain,
        reserved=reserved.search + reserved.retrain,
        remaining=balance.total - used.search - used.retrain - reserved.search - reserved.retrain,
        used_by_phase=used,
        reserved_by_phase=reserved,
    )
