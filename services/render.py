"""See what was found: replay a logged design with its logged controller and write its episode as a GIF.

``coopt render DIR`` (and ``coopt.render``) reads the experiment's spec from
its store and the rows from its evaluation log, rebuilds the problem with the
spec's ``problem_params``, turns the row's ``controller`` into the actions it
takes in the problem's Gymnasium view (the learner's :meth:`policy`: CMA-ES
and DE through the problem's ``controller_targets``, MPPI's applied inputs,
PPO's stored policy) and plays it there with ``render_mode="rgb_array"``, a
frame every ``stride`` steps (the view's ``render_fps`` over the asked fps,
rounded; the first and last states always). The replayed fitness is the
view's (its last ``info["fitness"]``, or the return where the view has none:
evogym's), and it must equal the logged one bit for bit: a rendering that
does not show what was scored is worse than none, so nothing is written
then (:class:`RenderError` with both numbers). A design whose simulation
failed renders up to the failure, and says so.

Which rows: ``design`` (a ``design_id``; with ``run`` when several runs
have it; with ``phase``, its last row of that phase) or else the best quality
row - of ``run``, or of every configuration (strategy at a budget per design)
when no run is named. Quality is the analysis's
(:func:`~coopt.services.analysis.statistics.quality_rows`): the search's
fitness for ``single_phase``, the full-budget retrain's otherwise. The rows
are the Parquet log's, or, before it is written (an experiment still running,
or one stopped early), the rows the store has committed so far.

Rendering runs only on request, in the calling process: training never draws.
A still (``.png``) draws only the first and the last state, since it shows
the last (the episode is still played whole: its fitness is checked).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
from PIL import Image, ImageDraw, ImageFont
from pydantic import ValidationError

from coopt.envs.registry import make_problem
from coopt.envs.render import DEFAULT_SIZE, MAX_SIDE, MIN_SIDE, check_size
from coopt.services.analysis import LOG_NAME, RENDERS_FOLDER
from coopt.services.analysis.statistics import best_designs, quality_rows
from coopt.services.experiment.spec import Experiment, ExperimentSpec, SpecError, validate
from coopt.services.storage.store import STORE_NAME, evaluations_table, open_read_only, stored_spec
from coopt.strategies.budget import configuration_label
from coopt.strategies.tasks import RETRAIN, SEARCH
from coopt.workers.learners import make_learner
from coopt.workers.learners.base import Policy

DEFAULT_FPS = 25
STILL_SIZE = (300, 200)  # a still in the report's designs figure
SHEET_NAME = "best-designs.png"
CAPTION_HEIGHT = 22
FORMATS = (".gif", ".png")
PHASES = (SEARCH, RETRAIN)
COLUMNS = (
    "run_id",
    "strategy",
    "budget_per_design",
    "phase",
    "design_id",
    "design",
    "learner",
    "length",
    "fitness",
    "controller",
    "complexity",
)
CAPTION = (34, 34, 40)


class RenderError(ValueError):
    """Bad input to a rendering (it names the option or the file), or a replay that does not score the log."""


@dataclass(frozen=True)
class Playback:
    """One episode played in a rendering view: its frames, what it scored, how far it got."""

    frames: list[np.ndarray] = field(repr=False)
    fitness: float
    steps: int
    stride: int  # steps between frames
    render_fps: float  # the view's: steps per second of simulated time
    failed: bool
    reason: str | None

    @property
    def fps(self) -> float:
        """Frames per second of simulated time."""
        return self.render_fps / self.stride


@dataclass(frozen=True)
class Rendering:
    """One replayed row: what it is, what it logged, and its playback."""

    run_id: str
    design_id: int
    configuration: str  # its strategy at its budget per design, as the report labels it
    phase: str
    complexity: int
    logged_fitness: float
    playback: Playback

    @property
    def replayed_fitness(self) -> float:
        return self.playback.fitness

    @property
    def matches(self) -> bool:
        """The replay scored the logged fitness, bit for bit."""
        replayed, logged = self.replayed_fitness, self.logged_fitness
        return replayed == logged or (math.isnan(replayed) and math.isnan(logged))

    def describe(self) -> str:
        """One line for a person: which row, both fitnesses at full precision, what failed."""
        played = self.playback
        failed = f"; the simulation failed at step {played.steps}: {played.reason}" if played.failed else ""
        return (
            f"{self.run_id} design {self.design_id} ({self.phase}, complexity {self.complexity}):"
            f" replayed fitness {self.replayed_fitness!r}, logged {self.logged_fitness!r};"
            f" {len(played.frames)} frames of {played.steps} steps at {played.fps:.4g} fps{failed}"
        )


@dataclass(frozen=True)
class Written:
    """What a rendering wrote: each design's file, and the sheet of stills of them all (when it
    drew each configuration's best)."""

    designs: list[tuple[Rendering, Path]]
    sheet: Path | None = None

    @property
    def paths(self) -> list[Path]:
        return [path for _, path in self.designs] + ([self.sheet] if self.sheet is not None else [])


def render(
    folder: str | Path,
    *,
    run: str | None = None,
    design: int | None = None,
    phase: str | None = None,
    out: str | Path | None = None,
    fps: float = DEFAULT_FPS,
    size: tuple[int, int] = DEFAULT_SIZE,
) -> Written:
    """Render the chosen rows of the experiment in ``folder`` (see the module docstring) and write
    each to ``out`` (one row only) or ``folder/renders/<run_id>-design<id>.gif``; return what was
    written. ``out``'s suffix picks the format: ``.gif`` the episode, ``.png`` its last frame
    (``fps`` is then not used).
    Drawing each configuration's best (no run, design or out named) also writes
    ``folder/renders/best-designs.png``, :func:`sheet`'s stills of them all."""
    folder = Path(folder)
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not fps > 0:
        raise RenderError(f"--fps: must be a positive number, got {fps!r}")
    try:
        size = check_size(size)
    except ValueError:
        raise RenderError(f"--size: must be WIDTHxHEIGHT, each {MIN_SIDE} to {MAX_SIDE} pixels, got {size!r}") from None
    if out is not None and Path(out).suffix.lower() not in FORMATS:
        raise RenderError(f"--out: {out} must end in {' or '.join(FORMATS)}")
    if phase is not None and phase not in PHASES:
        raise RenderError(f"--phase: must be {' or '.join(PHASES)}, got {phase!r}")
    if phase is not None and design is None:
        raise RenderError("--phase: names one row of a design, so it needs --design")
    experiment = experiment_of(folder)
    rows = chosen_rows(read_log(folder), run, design, phase)
    if out is not None and len(rows) > 1:
        raise RenderError(
            f"--out: {len(rows)} designs to render (the best of each configuration); name one with --run or"
            " --design, or leave --out out to write them into the experiment's renders/"
        )
    still = out is not None and Path(out).suffix.lower() == ".png"
    renderings = _checked([replay(experiment, row, None if still else fps, size) for row in rows])
    written = []
    for rendering in renderings:
        path = (
            Path(out)
            if out is not None
            else folder / RENDERS_FOLDER / f"{rendering.run_id}-design{rendering.design_id}.gif"
        )
        write(rendering.playback, path)
        written.append((rendering, path))
    if run is None and design is None and out is None:
        path = folder / RENDERS_FOLDER / SHEET_NAME
        sheet(renderings, path)
        return Written(written, path)
    return Written(written)


def stills(folder: str | Path, size: tuple[int, int] = STILL_SIZE) -> Callable[[pd.DataFrame], list[np.ndarray]]:
    """What ``coopt report --designs`` hands the report (:data:`coopt.services.analysis.report.Stills`):
    for rows of the experiment in ``folder`` (each named by its run_id, design_id and phase, as
    ``--run --design --phase`` names it), each replayed with its logged controller, its last frame;
    RenderError, and no figure, when a replay does not score what was logged."""
    folder = Path(folder)
    experiment, log = experiment_of(folder), read_log(folder)

    def draw(rows: pd.DataFrame) -> list[np.ndarray]:
        chosen = [chosen_rows(log, r.run_id, int(r.design_id), r.phase)[0] for r in rows.itertuples()]
        return [r.playback.frames[-1] for r in _checked([replay(experiment, row, None, size) for row in chosen])]

    return draw


def _checked(renderings: list[Rendering]) -> list[Rendering]:
    """``renderings`` if each replay scored its logged fitness; RenderError with both numbers otherwise."""
    wrong = [r for r in renderings if not r.matches]
    if wrong:
        raise RenderError(
            "the replay does not score what was logged, so nothing was written: "
            + "; ".join(r.describe() for r in wrong)
        )
    return renderings


def sheet(renderings: Sequence[Rendering], path: Path, stills: int = 4) -> None:
    """A PNG with one row per rendering: a caption (its configuration, run, design, fitness and
    complexity), then ``stills`` frames evenly along its episode, the first and the last among them,
    at half size: what each configuration found, side by side."""
    font = ImageFont.load_default(size=14)
    rows = []
    for rendering in renderings:
        frames = rendering.playback.frames
        picked = [frames[round(k)] for k in np.linspace(0, len(frames) - 1, min(stills, len(frames)))]
        height, width = picked[0].shape[:2]
        small = [Image.fromarray(frame).resize((width // 2, height // 2), Image.Resampling.BOX) for frame in picked]
        row = Image.new("RGB", (stills * (width // 2), height // 2 + CAPTION_HEIGHT), "white")
        caption = (
            f"{rendering.configuration}: {rendering.run_id} design {rendering.design_id} ({rendering.phase}),"
            f" fitness {rendering.logged_fitness:.4g}, complexity {rendering.complexity}"
        )
        ImageDraw.Draw(row).text((4, 3), caption, fill=CAPTION, font=font)
        for k, image in enumerate(small):
            row.paste(image, (k * (width // 2), CAPTION_HEIGHT))
        rows.append(row)
    picture = Image.new("RGB", (max(r.width for r in rows), sum(r.height for r in rows)), "white")
    top = 0
    for row in rows:
        picture.paste(row, (0, top))
        top += row.height
    path.parent.mkdir(parents=True, exist_ok=True)
    picture.save(path)


def experiment_of(folder: Path) -> Experiment:
    """The experiment whose store is in ``folder``, validated again (plug-ins must still import)."""
    text = stored_spec(folder / STORE_NAME)
    if text is None:
        raise RenderError(f"{folder}: no experiment here (no {STORE_NAME} with a spec)")
    try:
        return validate(ExperimentSpec.model_validate_json(text))
    except (SpecError, ValidationError) as error:
        raise RenderError(f"{folder / STORE_NAME}: its spec no longer validates ({error})") from None


def read_log(folder: Path) -> pd.DataFrame:
    """The log's rows with the columns a rendering needs: the Parquet log's, or the store's rows so
    far while there is none yet (as the server serves the log); RenderError naming the file if it
    has none."""
    path = folder / LOG_NAME
    if path.is_file():
        try:
            frame = pd.read_parquet(path)
        except (OSError, ValueError) as error:
            raise RenderError(f"{path} is not a readable Parquet file: {error}") from None
    else:
        path = folder / STORE_NAME
        conn = open_read_only(path)
        try:
            frame = evaluations_table(conn).to_pandas()
        finally:
            conn.close()
    missing = [c for c in COLUMNS if c not in frame.columns]
    if missing:
        raise RenderError(f"{path} lacks column(s) {', '.join(missing)}")
    if frame.empty:
        raise RenderError(f"{path} has no rows: nothing to render")
    if "rung_budget" not in frame.columns:
        frame["rung_budget"] = 1.0  # a log written before rungs existed: every retrain was at the full budget
    return frame


def chosen_rows(frame: pd.DataFrame, run: str | None, design: int | None, phase: str | None = None) -> list[pd.Series]:
    """The rows to render: ``design`` of ``run`` (its last row of ``phase``), or the best quality
    row of ``run`` or of each configuration."""
    if run is not None:
        runs = list(dict.fromkeys(frame["run_id"]))
        if run not in runs:
            raise RenderError(f"--run: no run {run!r} in the log; its runs: {', '.join(runs)}")
        frame = frame[frame["run_id"] == run]
    where = f"run {run}" if run is not None else "the log"
    quality = quality_rows(frame)
    if design is not None:
        rows = frame[frame["design_id"] == design]
        if rows.empty:
            raise RenderError(f"--design: no design {design} in {where}")
        runs = list(dict.fromkeys(rows["run_id"]))
        if len(runs) > 1:
            raise RenderError(
                f"--design: design {design} is in {len(runs)} runs ({', '.join(runs)}); name one with --run"
            )
        if phase is not None:
            rows = rows[rows["phase"] == phase]
            if rows.empty:
                raise RenderError(f"--phase: design {design} of {runs[0]} has no {phase} row")
            return [rows.iloc[-1]]
        # its quality row if it has one (a retrained design: the retrain), else its last row
        best = rows[quality[rows.index]] if quality[rows.index].any() else rows
        return [best.iloc[-1]]
    if not quality.any():
        raise RenderError(f"{where} has no quality rows yet (a two-phase run's quality is its retrains)")
    # the best of each configuration; of the run's one when a run is named
    return [row for _, row in best_designs(frame).iterrows()]


def replay(experiment: Experiment, row: pd.Series, fps: float | None, size: tuple[int, int]) -> Rendering:
    """Play ``row``'s controller on its design in the problem's view, drawing a frame every stride
    (``fps`` None: the first and the last state only, for a still)."""
    problem = make_problem(experiment.spec.problem, experiment.problem_params)
    learner = make_learner(str(row["learner"]), experiment.learner_params)
    design: dict[str, Any] = json.loads(row["design"])
    try:
        policy = learner.policy(problem, design, json.loads(row["controller"]), int(row["length"]))
        env = problem.make_env(design, policy.length, render_mode="rgb_array", render_size=size)
    except (NotImplementedError, ValueError, TypeError) as error:
        raise RenderError(f"{row['run_id']} design {row['design_id']}: cannot replay it ({error})") from None
    return Rendering(
        run_id=str(row["run_id"]),
        design_id=int(row["design_id"]),
        configuration=configuration_label(str(row["strategy"]), float(row["budget_per_design"])),
        phase=str(row["phase"]),
        complexity=int(row["complexity"]),
        logged_fitness=float(row["fitness"]),
        playback=play(env, policy, fps),
    )


def play(env: gym.Env, policy: Policy, fps: float | None) -> Playback:
    """Play ``policy`` in ``env`` (made with ``render_mode="rgb_array"``) from its reset, for at most
    ``policy.length`` steps, drawing a frame every stride and at the end (``fps`` None: at the
    start and the end only); closes ``env``. The fitness is the view's last ``info["fitness"]``,
    or the episode's return where it has none."""
    render_fps = float(env.metadata["render_fps"])
    stride = max(1, round(render_fps / fps)) if fps is not None else max(1, policy.length)
    try:
        observation, _ = env.reset(seed=0)
        frames = [env.render()]
        total, info, step, ended = 0.0, {}, 0, False
        while step < policy.length and not ended:
            observation, reward, terminated, truncated, info = env.step(policy.act(observation, step))
            total += float(reward)
            step += 1
            ended = terminated or truncated
            if step % stride == 0 or ended or step == policy.length:
                frames.append(env.render())
    finally:
        env.close()
    return Playback(
        frames=_captioned(frames, stride, render_fps, step),
        fitness=float(info["fitness"]) if "fitness" in info else total,
        steps=step,
        stride=stride,
        render_fps=render_fps,
        failed=bool(info.get("failed") or info.get("unstable")),
        reason=info.get("reason") or ("simulation unstable" if info.get("unstable") else None),
    )


def _captioned(frames: Sequence[np.ndarray], stride: int, render_fps: float, steps: int) -> list[np.ndarray]:
    """Each frame with its simulated time in the corner (which also keeps a GIF from merging two
    frames of a robot at rest into one)."""
    font = ImageFont.load_default(size=max(10, frames[0].shape[0] // 24))
    captioned = []
    for k, frame in enumerate(frames):
        step = min(k * stride, steps)
        image = Image.fromarray(frame)
        ImageDraw.Draw(image).text((6, 4), f"{step / render_fps:6.2f} s", fill=CAPTION, font=font)
        captioned.append(np.asarray(image))
    return captioned


def write(playback: Playback, path: Path) -> None:
    """The episode as a looping GIF (one frame per stride), or its last frame as a PNG."""
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(frame) for frame in playback.frames]
    if path.suffix.lower() == ".png":
        images[-1].save(path)
        return
    images[0].save(
        path, save_all=True, append_images=images[1:], duration=round(1000 / playback.fps), loop=0, optimize=False
    )
