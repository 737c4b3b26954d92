"""coopt from Python: run an experiment, read its log, draw its report, simulate a design, talk to a service.

A thin front over the rooms that do the work (``services/``, ``envs/``), so a
notebook or a script needs one import::

    import coopt

    folder = coopt.run("examples/quick-rem2d.yaml", out="runs")   # or a dict, or an ExperimentSpec
    frame = coopt.load(folder)                                    # the evaluation log, one row per training
    coopt.report(folder, confidence=0.9)                          # figures/ and summary.md, redrawn
    coopt.render(folder)                                          # renders/: each configuration's best, as a GIF
    best = frame.loc[frame.fitness.idxmax()]
    env = coopt.make_env(best.problem, json.loads(best.design))   # a gymnasium.Env for that design
    frame = coopt.make_env(best.problem, json.loads(best.design), render_mode="rgb_array").render()
    with coopt.Client("http://127.0.0.1:8000") as client:         # a running `coopt serve`
        client.submit({"name": ..., ...})

Bad input raises :class:`SpecError` (a ValueError) whose message starts with
the field, the same words as ``coopt run``'s. Heavy parts (Ray, matplotlib,
the simulators) are imported when a function needs them, not by ``import coopt``.
"""

from __future__ import annotations

import inspect
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from coopt.services.client.client import ClientError
from coopt.services.client.client import CooptClient as Client
from coopt.services.experiment.spec import (
    Experiment,
    ExperimentSpec,
    SpecError,
    build_problem,
    load_spec_file,
    validate,
)

if TYPE_CHECKING:
    import gymnasium as gym
    import pandas as pd

__all__ = ["Client", "ClientError", "ExperimentSpec", "SpecError", "load", "make_env", "render", "report", "run"]

SpecLike = Mapping[str, Any] | str | os.PathLike | ExperimentSpec


def _experiment(spec: SpecLike) -> Experiment:
    """The validated experiment of ``spec``: a mapping (as the YAML reads), a path to a YAML or JSON
    file, or an :class:`ExperimentSpec`. SpecError names the first bad field."""
    if isinstance(spec, (str, os.PathLike)):
        return load_spec_file(Path(spec))
    if isinstance(spec, ExperimentSpec):
        return validate(spec)
    if isinstance(spec, Mapping):
        return validate(dict(spec))
    raise SpecError(f"spec: must be a mapping, a path or an ExperimentSpec, got {type(spec).__name__}")


def run(
    spec: SpecLike,
    *,
    out: str | os.PathLike = "runs",
    workers: int | None = None,
    ray_address: str | None = None,
    progress: bool = True,
) -> Path:
    """Run (or resume) an experiment to completion, as ``coopt run`` does; return its folder ``out/<name>``.

    ``workers`` caps the trainer actors (default: one per CPU); ``ray_address``
    joins an existing Ray cluster instead of starting a local one. Progress is
    a tqdm bar (a widget in Jupyter). The folder holds ``evaluations.parquet``,
    ``state.sqlite``, ``figures/`` and ``summary.md``; running the same spec
    into the same ``out`` again resumes it from the stored results.
    """
    from coopt.services.experiment.runner import run_experiment  # Ray is imported only when an experiment runs

    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise SpecError(f"workers: must be a positive integer, got {workers!r}")
    return run_experiment(_experiment(spec), Path(out), workers=workers, ray_address=ray_address, progress=progress)


def load(folder: str | os.PathLike, columns: Sequence[str] | None = None) -> pd.DataFrame:
    """An experiment's evaluation log (``evaluations.parquet``) as a pandas DataFrame, all columns
    unless told which; the columns are the README's "Evaluation log"."""
    from coopt.services.analysis.statistics import load as load_log

    return load_log(folder, columns)


def report(
    folder: str | os.PathLike,
    *,
    confidence: float = 0.95,
    resamples: int = 2000,
    coverage: float = 0.75,
    formats: Sequence[str] = ("png",),
    reconstruct_retrain_end: bool = False,
    as_study: bool = False,
    designs: bool = False,
    designs_run: str | None = None,
) -> list[Path]:
    """Redraw an experiment's figures and summary from its log, as ``coopt report`` does; return the
    files written. ``as_study`` draws them the study's way, into ``folder/as_study/``. ``designs``
    also draws ``figures/designs``: stills of each configuration's best design and of the new bests
    of ``designs_run``'s search (default: the run that found the best design), each replayed in its
    simulator, as ``coopt render`` replays it."""
    from coopt.services.analysis.report import write_report  # matplotlib is imported only for a report

    stills = None
    if designs:
        from coopt.services.render import stills as replayed  # the simulators are imported only to draw designs

        stills = replayed(folder)
    return write_report(
        folder,
        confidence=confidence,
        resamples=resamples,
        coverage=coverage,
        formats=formats,
        reconstruct_retrain_end=reconstruct_retrain_end,
        as_study=as_study,
        stills=stills,
        designs_run=designs_run,
    )


def render(
    folder: str | os.PathLike,
    *,
    run: str | None = None,
    design: int | None = None,
    phase: str | None = None,
    out: str | os.PathLike | None = None,
    fps: float = 25,
    size: tuple[int, int] = (480, 320),
) -> list[Path]:
    """Replay logged designs with their logged controllers and write their episodes, as ``coopt
    render`` does; return the files written. ``design`` (a ``design_id``, with ``run`` if several runs
    have it; ``phase`` "search" or "retrain" picks its row of that phase), else the best quality
    design of ``run``, else of each configuration; ``out`` (one
    design; ``.gif`` or ``.png``) or ``folder/renders/`` (with ``best-designs.png``, stills of each
    configuration's best, when neither run nor design is named). Raises ``RenderError`` (a ValueError) for
    bad input and for a replay whose fitness is not the logged one (then nothing is written)."""
    from coopt.services.render import render as render_designs  # the simulators are imported only to render

    return render_designs(folder, run=run, design=design, phase=phase, out=out, fps=fps, size=size).paths


def make_env(
    problem: str,
    design: Mapping[str, Any],
    *,
    render_mode: str | None = None,
    render_size: tuple[int, int] | None = None,
    **problem_params: Any,
) -> gym.Env:
    """A Gymnasium Env that simulates ``design`` of ``problem`` (a spec's problem name: built in,
    ``module:Class`` or an entry point), built with the spec's ``problem_params``.

    ``length`` sets the episode length where it is the problem's episode
    (rem2d, rem3d: steps; robogrammar: control steps; evogym's episodes are
    its task's own, Walker-v0's 500 steps, whatever its rollout length; ``task`` picks the task as in a
    spec); ``quantity`` is the
    learner's and changes nothing here. Observations and actions are each
    problem's ``gym_env`` module's; the README's "Python" section lists them.
    Without ``length`` the episode is the problem's ``default_length``, passed
    as a number: a plug-in's ``make_env(design, length)`` never gets None.
    ``render_mode="rgb_array"`` makes ``env.render()`` return the current state as an
    ``H x W x 3`` uint8 frame, ``render_size`` (width, height) pixels (default 480 x 320);
    they are passed on only when given, so a plug-in's ``make_env`` need not take them.
    Raises SpecError for bad params, InvalidDesign (a ValueError) for a bad design, ValueError
    for a render mode or size the view does not take.
    """
    instance, _, knobs = build_problem(problem, problem_params)
    if not callable(getattr(instance, "make_env", None)):
        raise SpecError(f"problem: {problem} has no Gymnasium view (a make_env(design, length) method)")
    instance.validate(dict(design))
    rendering = {
        name: value for name, value in (("render_mode", render_mode), ("render_size", render_size)) if value is not None
    }
    if rendering:
        accepted = inspect.signature(instance.make_env).parameters
        if not all(name in accepted for name in rendering) and not any(
            p.kind is p.VAR_KEYWORD for p in accepted.values()
        ):
            raise ValueError(
                f"render_mode: problem {problem}'s Gymnasium view does not render (its make_env takes no {', '.join(rendering)})"
            )
    return instance.make_env(dict(design), knobs.get("length", instance.default_length), **rendering)
