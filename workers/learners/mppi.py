"""MPPI (model-predictive path integral control) as RoboGrammar runs it, on ``mujoco.rollout``.

quantity = samples per control step, length = control steps. Per control
step: sample ``quantity`` joint-target sequences over a ``horizon`` of control
steps, roll each out from the current state, weight them by
exp(kappa (R - max R)) where R is the return discounted per control step,
apply the first target of their weighted mean for one control step, then
shift the plan by one step (warm start, zero at the end). Before the first
control step one update with ``first_samples`` samples (512) plans from rest.

Sampling is RoboGrammar's ``DefaultInputSampler``: even-numbered samples
repeat recent motion (the last 9..16 applied targets, blended in linearly
over the horizon) with noise std 0.05, odd-numbered ones are the warm-started
plan with noise std 0.25; noise is low-pass filtered with its 5-tap FIR
(passband below 2 Hz at 15 Hz control rate). Samples whose return is not
finite get weight 0. Fitness is the mean per-physics-step objective along
the executed trajectory, as the problem's ``score`` gives it: it flags
non-finite results and results above its bound as instability, and says
what they score (MuJoCo also reports a diverging simulation on stdout and in
MUJOCO_LOG.TXT in the working directory). A simulation that diverges stops
the training at once and scores the problem's penalty.

Step accounting. ``steps`` is the study's unit, samples x control steps:
``quantity x length`` (8,192 at 64 x 128). The study did not count the
first 512-sample update (its counter starts inside the control loop), so
by default neither does this learner; ``charge_first_update=True`` adds
``first_samples`` to both the allowance and the charge. ``physics_steps``
counts every physics step taken: ``first_samples x horizon x substeps`` for
the first update, then per control step ``quantity x horizon x substeps``
for planning plus ``substeps`` for the executed step (2,230,272 at default).
RoboGrammar also advanced one simulator copy per sample by each executed
step; here every sample starts from the executed trajectory's state, which
gives the same rollouts without those copies, so they are neither run nor
counted.

Threads: ``threads`` rollout threads (a ``mujoco.rollout.Rollout`` pool);
the default 1 suits a worker that owns one CPU. Results do not depend on the
number of threads.

The problem view this learner needs is :class:`ModelPredictiveProblem`.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Protocol, runtime_checkable

import mujoco
import numpy as np
from mujoco import rollout
from pydantic import Field

from coopt.envs.base import Design
from coopt.envs.params import Params
from coopt.workers.learners.base import Learner, Policy, TrainingOutcome, TrainingProgress

FIR = np.array([0.10422766377112629, 0.3239870556899027, 0.3658903830367387, 0.3239870556899027, 0.10422766377112629])
HISTORY_STD = 0.05
WARM_START_STD = 0.25
PROGRESS_EVERY = 16  # control steps between progress reports


class RolloutModel(Protocol):
    """One design ready for batched rollouts (e.g. :class:`coopt.envs.robogrammar.simulation.RolloutModel`)."""

    model: mujoco.MjModel  # controls = model.nu joint targets
    initial_state: np.ndarray  # mjSTATE_FULLPHYSICS
    substeps: int  # physics steps per control step
    horizon: int  # control steps a sample plans ahead, unless the learner is told (the task's)

    def rewards(self, states: np.ndarray) -> np.ndarray:
        """Objective after each physics step, for states of shape (..., nstate)."""

    def score(self, rewards: np.ndarray) -> tuple[float, str | None]:
        """Fitness of an executed trajectory's rewards (the problem's penalty if it rejects them), and why
        it is flagged, if it is."""


@runtime_checkable
class ModelPredictiveProblem(Protocol):
    """The narrow view of a problem that MPPI trains on."""

    failure_fitness: float

    def rollout_model(self, design: Design) -> RolloutModel:
        """The design as a model to roll out; raises InvalidDesign for a bad design."""


class MPPIParams(Params):
    """MPPI's settings; the defaults are RoboGrammar's."""

    threads: int = Field(1, ge=1, description="rollout threads; results do not depend on them")
    first_samples: int = Field(512, ge=1, description="samples of the one update that plans from rest")
    charge_first_update: bool = Field(
        False, description="charge that first update's samples (the study did not count them)"
    )
    horizon: int | None = Field(
        None,
        ge=2,
        description=(
            "control steps each sample plans ahead; by default the task's (RoboGrammar: 16, its wall tasks 32,"
            " as tasks.py sets them)"
        ),
    )
    kappa: float = Field(1.0, gt=0, description="the weights' temperature: exp(kappa (R - max R))")
    discount: float = Field(0.99, gt=0, le=1, description="discount per control step of a sample's return")


class MPPI(Learner):
    name = "mppi"
    requires = ("rollout_model",)  # ModelPredictiveProblem

    Params = MPPIParams
    params: MPPIParams

    def allowance(self, problem: ModelPredictiveProblem, quantity: int, length: int) -> int:
        return quantity * length + (self.params.first_samples if self.params.charge_first_update else 0)

    def policy(self, problem: ModelPredictiveProblem, design: Design, controller: dict, length: int) -> Policy:
        """The applied targets, one per control step: the executed trajectory (cut where it diverged)."""
        inputs = np.asarray(controller["inputs"], dtype=float)
        return Policy(lambda observation, step: inputs[step], len(inputs))

    def train(
        self, problem: ModelPredictiveProblem, design: Design, quantity: int, length: int, seed: int
    ) -> Iterator[TrainingProgress | TrainingOutcome]:
        if not isinstance(problem, ModelPredictiveProblem):
            raise TypeError(f"learner mppi needs a problem with a rollout_model view; {problem.name!r} has none")
        view = problem.rollout_model(design)
        rng = np.random.default_rng(np.random.SeedSequence(seed))
        substeps = view.substeps
        applied = np.zeros((length, view.model.nu))
        rewards = np.full(length * substeps, np.nan)
        steps = self.params.first_samples if self.params.charge_first_update else 0
        physics = 0
        failure: str | None = None
        with rollout.Rollout(nthread=self.params.threads if self.params.threads > 1 else 0) as pool:
            planner = _Planner(view, self.params, rng, pool)
            physics += planner.update(self.params.first_samples)
            done = 0
            while done < length:
                physics += planner.update(quantity)
                chunk = planner.execute()
                applied[done] = planner.history[-1]
                rewards[done * substeps : (done + 1) * substeps] = chunk
                done += 1
                steps += quantity
                physics += substeps
                if not np.isfinite(chunk).all():
                    failure = f"simulation diverged (non-finite state) at control step {done}"
                    break
                if done % PROGRESS_EVERY == 0 and done < length:
                    yield TrainingProgress(steps, physics, float(np.mean(rewards[: done * substeps])))
        fitness, reason = view.score(rewards[: done * substeps])
        if failure:
            fitness = problem.failure_fitness
        failure = failure or reason
        yield TrainingOutcome(
            fitness=fitness,
            steps=steps,
            physics_steps=physics,
            controller={"learner": self.name, "substeps": substeps, "inputs": applied[:done].tolist()},
            failed=failure is not None,
            failure_reason=failure,
        )


class _Planner:
    """The MPPI state of one training: current physics state, plan, applied history."""

    def __init__(self, view: RolloutModel, params: MPPIParams, rng: np.random.Generator, pool: rollout.Rollout) -> None:
        self.view = view
        self.model = view.model
        self.kappa = params.kappa
        self.rng = rng
        self.pool = pool
        self.data = [mujoco.MjData(self.model) for _ in range(params.threads)]
        self.state = view.initial_state.copy()
        horizon, nu = params.horizon or view.horizon, self.model.nu
        self.plan = np.zeros((horizon, nu))
        self.history = np.zeros((horizon, nu))
        self.discounts = params.discount ** np.arange(horizon)
        # repetition periods of the history samples: horizon/2 + 1 .. horizon
        self.half = horizon // 2

    def update(self, samples: int) -> int:
        """Replan from the current state with ``samples`` rollouts; return the physics steps taken."""
        horizon, substeps = len(self.plan), self.view.substeps
        sequences = self._sample(samples)
        states, _ = self.pool.rollout(
            self.model,
            self.data,
            np.broadcast_to(self.state, (samples, self.state.size)),
            np.repeat(sequences, substeps, axis=1),
        )
        rewards = self.view.rewards(states).reshape(samples, horizon, substeps).sum(axis=2)
        returns = rewards @ self.discounts
        returns[~np.isfinite(returns)] = -np.inf
        best = returns.max()
        if best > -np.inf:  # if every sample diverged, keep the plan
            weights = np.exp(self.kappa * (returns - best))
            self.plan = np.tensordot(weights, sequences, axes=1) / weights.sum()
        return samples * horizon * substeps

    def execute(self) -> np.ndarray:
        """Apply the plan's first target for one control step; return the rewards of its physics steps."""
        target = self.plan[0].copy()
        controls = np.broadcast_to(target, (1, self.view.substeps, target.size))
        states, _ = self.pool.rollout(self.model, self.data, self.state[None], controls)
        self.state = states[0, -1].copy()
        self.history = np.roll(self.history, -1, axis=0)
        self.history[-1] = target
        self.plan = np.roll(self.plan, -1, axis=0)
        self.plan[-1] = 0.0
        return self.view.rewards(states[0])

    def _sample(self, samples: int) -> np.ndarray:
        """RoboGrammar's DefaultInputSampler, for all samples at once: (samples, horizon, nu)."""
        horizon, nu = self.plan.shape
        sequences = np.repeat(self.plan[None], samples, axis=0)
        std = np.full(samples, WARM_START_STD)
        even = np.arange(0, samples, 2)
        period = (even // 2) % self.half + self.half + 1
        source = horizon - period[:, None] + np.arange(horizon)[None, :] % period[:, None]
        blend = ((np.arange(horizon) + 1) / horizon)[None, :, None]
        sequences[even] = blend * self.history[source] + (1 - blend) * self.plan[None]
        std[even] = HISTORY_STD
        noise = self.rng.standard_normal((samples, horizon + len(FIR) - 1, nu)) * std[:, None, None]
        windows = np.lib.stride_tricks.sliding_window_view(noise, len(FIR), axis=1)  # (samples, horizon, nu, taps)
        return sequences + windows @ FIR
