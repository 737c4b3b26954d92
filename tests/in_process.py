"""An experiment driven one task at a time in this process, with no Ray, as the dispatcher drives it:
the rows of a small run, for tests that compare runs or run a problem end to end cheaply."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from coopt.services.experiment.engine import ExperimentEngine
from coopt.services.experiment.spec import validate
from coopt.services.storage.evaluation_log import TIMING_COLUMNS
from coopt.services.storage.store import ExperimentStore
from coopt.workers.actor import Trainer


def in_process_rows(spec: dict[str, Any], folder: Path) -> pd.DataFrame:
    """Run ``spec`` into the new ``folder``; its evaluation log without the timing columns."""
    folder.mkdir()
    store = ExperimentStore(folder / "state.sqlite")
    engine, trainer = ExperimentEngine(validate(spec), store), Trainer("in-process")
    while (task := engine.next_task()) is not None:
        engine.flush()  # the reservation is durable before the task runs
        engine.on_result(list(trainer.train(task))[-1])
        engine.flush()
    engine.flush()  # what asking for the last task wrote (the runs finished)
    assert engine.done
    store.export_parquet(folder / "evaluations.parquet")
    store.close()
    return pd.read_parquet(folder / "evaluations.parquet").drop(columns=list(TIMING_COLUMNS))
