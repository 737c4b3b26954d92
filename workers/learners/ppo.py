"""PPO (stable-baselines3) with the study's Evogym settings (evogym 1.0's PPO).

quantity = PPO updates, length = rollout steps per update (1 environment).
Settings: Adam lr 2.5e-4 decayed linearly (update j of N runs at
lr * (1 - j/N), as evogym 1.0's ``update_linear_schedule``), clip 0.1,
4 epochs of 4 minibatches (batch = length // 4: 32 for the 128-step rollout),
gamma 0.99, GAE lambda 0.95, entropy 0.01, value coefficient 0.5, gradient
norm 0.5, a 64x64 tanh MLP for actor and critic, and VecNormalize.
Observations are normalised as the study says; evogym 1.0's code (which the
study ran) also normalises rewards with gamma, and so do we by default
(``normalize_reward=False`` gives observation normalisation only).

Every ``eval_interval`` updates (50), and after the last update, the policy
plays one deterministic episode (at most ``problem.episode_cap`` steps) in a
separate env with the normaliser frozen. Those steps are charged too. Fitness
is the best evaluation return, and the controller kept is the policy and
normaliser statistics at that evaluation, so :func:`replay` reproduces the
fitness exactly. Where the study differs: it runs N+1 updates for quantity N
and skips evaluations until two training episodes have finished.

Accounting is exact: ``steps`` = quantity x length training steps plus every
evaluation step; ``physics_steps`` = steps x the problem's substeps (30 for
Evogym; a step on which the simulator goes unstable stops within it but is
counted whole). The allowance, quantity x length + evaluations x cap, is the
bound a training can reach when every evaluation runs the full episode.

A simulation that goes unstable scores evogym's penalty (in its reward) and,
if it happens in the evaluation that gives the fitness, flags the result.
A training that breaks (NaN in the network, a simulator error) ends there,
flagged, with the steps it used and its best evaluation so far (or the
problem's failure fitness), so the run goes on.
"""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO as SB3PPO
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from envs.base import Design, EpisodeResult
from workers.learners.base import Learner, TrainingOutcome, TrainingProgress


class RLProblem(Protocol):
    """The view PPO needs of a problem: a Gymnasium env per design, and how steps are counted."""

    episode_cap: int
    physics_substeps: int
    failure_fitness: float

    def validate(self, design: Design) -> None: ...

    def make_env(self, design: Design) -> gym.Env: ...


@dataclass(frozen=True)
class Evaluation:
    """One deterministic episode: its return, its length, and whether the simulator gave up."""

    episode_return: float
    steps: int
    unstable: bool


class PPO(Learner):
    name: ClassVar[str] = "ppo"

    def __init__(
        self,
        learning_rate: float = 2.5e-4,
        clip_range: float = 0.1,
        n_epochs: int = 4,
        minibatches: int = 4,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        ent_coef: float = 0.01,
        vf_coef: float = 0.5,
        max_grad_norm: float = 0.5,
        eval_interval: int = 50,
        normalize_reward: bool = True,
    ) -> None:
        for name, value in (("n_epochs", n_epochs), ("minibatches", minibatches), ("eval_interval", eval_interval)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"learner_params.{name} must be a positive int, got {value!r}")
        for name, value, low, high in (
            ("learning_rate", learning_rate, 0.0, math.inf),
            ("clip_range", clip_range, 0.0, math.inf),
            ("gamma", gamma, 0.0, 1.0),
            ("gae_lambda", gae_lambda, 0.0, 1.0),
            ("max_grad_norm", max_grad_norm, 0.0, math.inf),
        ):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not low < value <= high:
                raise ValueError(f"learner_params.{name} must be in ({low}, {high}], got {value!r}")
        for name, value in (("ent_coef", ent_coef), ("vf_coef", vf_coef)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
                raise ValueError(f"learner_params.{name} must be a non-negative number, got {value!r}")
        if not isinstance(normalize_reward, bool):
            raise ValueError(f"learner_params.normalize_reward must be a bool, got {normalize_reward!r}")
        self.learning_rate = float(learning_rate)
        self.clip_range = float(clip_range)
        self.n_epochs = n_epochs
        self.minibatches = minibatches
        self.gamma = float(gamma)
        self.gae_lambda = float(gae_lambda)
        self.ent_coef = float(ent_coef)
        self.vf_coef = float(vf_coef)
        self.max_grad_norm = float(max_grad_norm)
        self.eval_interval = eval_interval
        self.normalize_reward = normalize_reward

    def evaluations(self, quantity: int) -> int:
        """Evaluation episodes in a training of ``quantity`` updates: every interval, and after the last."""
        return math.ceil(quantity / self.eval_interval)

    def allowance(self, problem: RLProblem, quantity: int, length: int) -> int:
        return quantity * length + self.evaluations(quantity) * problem.episode_cap

    def train(
        self, problem: RLProblem, design: Design, quantity: int, length: int, seed: int
    ) -> Iterator[TrainingProgress | TrainingOutcome]:
        problem.validate(design)  # a bad body is the caller's error, not a failed training
        _configure_torch()
        venv = VecNormalize(
            DummyVecEnv([lambda: problem.make_env(design)]),
            norm_obs=True,
            norm_reward=self.normalize_reward,
            gamma=self.gamma,
        )
        eval_env = problem.make_env(design)
        model = self._model(venv, quantity, length, seed)
        evaluation_steps = _Counter()
        best: Evaluation | None = None
        controller: dict[str, Any] = {}
        error: str | None = None
        updates = 0
        try:
            while updates < quantity:
                chunk = min(self.eval_interval, quantity - updates)
                model.learn(chunk * length, reset_num_timesteps=False, log_interval=None)
                updates += chunk
                _check_finite(model.policy)
                evaluation = run_episode(
                    _Actor(model.policy, _Normaliser.of(venv)), eval_env, problem.episode_cap, evaluation_steps
                )
                if best is None or evaluation.episode_return > best.episode_return:
                    best = evaluation
                    controller = self._controller(model.policy, _Normaliser.of(venv), updates, evaluation)
                steps = model.num_timesteps + evaluation_steps.value
                yield TrainingProgress(steps, steps * problem.physics_substeps, best.episode_return)
        except Exception as err:  # the design's training broke; the run goes on with the steps it used
            error = f"training stopped after {model.num_timesteps} steps: {type(err).__name__}: {err}"
        finally:
            venv.close()
            eval_env.close()
        steps = model.num_timesteps + evaluation_steps.value
        failed = error is not None or (best is not None and best.unstable)
        yield TrainingOutcome(
            fitness=best.episode_return if best is not None else problem.failure_fitness,
            steps=steps,
            physics_steps=steps * problem.physics_substeps,
            controller=controller,
            failed=failed,
            failure_reason=error or ("simulation unstable in the best evaluation episode" if failed else None),
        )

    def _model(self, venv: VecNormalize, quantity: int, length: int, seed: int) -> SB3PPO:
        batch_size = max(1, length // self.minibatches)
        model = SB3PPO(
            "MlpPolicy",
            venv,
            learning_rate=self.learning_rate,
            n_steps=length,
            batch_size=batch_size,
            n_epochs=self.n_epochs,
            gamma=self.gamma,
            gae_lambda=self.gae_lambda,
            clip_range=self.clip_range,
            ent_coef=self.ent_coef,
            vf_coef=self.vf_coef,
            max_grad_norm=self.max_grad_norm,
            normalize_advantage=batch_size > 1,  # one-sample minibatches have no spread to normalise by
            # SB3's Adam settings (eps 1e-5, as evogym 1.0's), with the fused kernel: fewer ops per step
            policy_kwargs={"optimizer_kwargs": {"eps": 1e-5, "fused": True}},
            seed=seed,
            device="cpu",
            verbose=0,
        )
        lr0 = self.learning_rate

        # SB3 decays by the progress of one learn() call; training runs in chunks
        # between evaluations, so the schedule reads the update count instead.
        # train() runs right after update j's rollout, when num_timesteps = (j + 1) x length.
        def linear_decay(_progress_remaining: float) -> float:
            update = max(model.num_timesteps // length - 1, 0)
            return lr0 * (1.0 - update / quantity)

        model.lr_schedule = linear_decay
        return model

    def _controller(
        self, policy: ActorCriticPolicy, normaliser: _Normaliser, updates: int, evaluation: Evaluation
    ) -> dict[str, Any]:
        buffer = io.BytesIO()
        policy.save(buffer)
        return {
            "learner": self.name,
            "format": "stable-baselines3 ActorCriticPolicy.save, base64",
            "policy": base64.b64encode(buffer.getvalue()).decode("ascii"),
            "normaliser": normaliser.to_json(),
            "updates": updates,
            "evaluation_return": evaluation.episode_return,
            "evaluation_steps": evaluation.steps,
        }


@dataclass(frozen=True)
class _Normaliser:
    """VecNormalize's observation transform with its statistics frozen."""

    mean: np.ndarray
    var: np.ndarray
    clip: float
    epsilon: float

    @classmethod
    def of(cls, venv: VecNormalize) -> _Normaliser:
        return cls(venv.obs_rms.mean.copy(), venv.obs_rms.var.copy(), float(venv.clip_obs), float(venv.epsilon))

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> _Normaliser:
        return cls(np.asarray(data["mean"]), np.asarray(data["var"]), float(data["clip"]), float(data["epsilon"]))

    def to_json(self) -> dict[str, Any]:
        return {"mean": self.mean.tolist(), "var": self.var.tolist(), "clip": self.clip, "epsilon": self.epsilon}

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        # VecNormalize._normalize_obs, then its float32 cast
        return np.clip((obs - self.mean) / np.sqrt(self.var + self.epsilon), -self.clip, self.clip).astype(np.float32)


class _Actor:
    """The policy's deterministic action, as ``policy.predict(obs, deterministic=True)`` gives it.

    That is the Gaussian's mean clipped to the action space; computed directly,
    it skips ``predict``'s per-call mode switching and checks, which cost more
    than the network itself.
    """

    def __init__(self, policy: ActorCriticPolicy, normalise: _Normaliser) -> None:
        policy.set_training_mode(False)
        self.policy = policy
        self.normalise = normalise
        self.low = policy.action_space.low
        self.high = policy.action_space.high

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        policy = self.policy
        with torch.no_grad():
            features = policy.extract_features(torch.as_tensor(self.normalise(obs))[None], policy.pi_features_extractor)
            mean = policy.action_net(policy.mlp_extractor.forward_actor(features))
        return np.clip(mean.numpy()[0], self.low, self.high)


class _Counter:
    """Steps taken so far, kept up to date inside an episode so a crash mid-episode is still counted."""

    def __init__(self) -> None:
        self.value = 0


def run_episode(act: _Actor, env: gym.Env, cap: int, counter: _Counter | None = None) -> Evaluation:
    """One deterministic episode of at most ``cap`` steps from the env's reset state."""
    counter = counter or _Counter()
    obs, _ = env.reset(seed=0)
    total = 0.0
    for step in range(1, cap + 1):
        obs, reward, terminated, truncated, info = env.step(act(obs))
        counter.value += 1
        total += float(reward)
        if terminated or truncated:
            return Evaluation(total, step, bool(info.get("unstable", False)))
    return Evaluation(total, cap, False)


def replay(problem: RLProblem, design: Design, controller: dict[str, Any]) -> EpisodeResult:
    """Play a stored PPO controller's deterministic episode again (it scores its ``evaluation_return``)."""
    problem.validate(design)
    policy = ActorCriticPolicy.load(io.BytesIO(base64.b64decode(controller["policy"])), device="cpu")
    env = problem.make_env(design)
    try:
        act = _Actor(policy, _Normaliser.from_json(controller["normaliser"]))
        evaluation = run_episode(act, env, problem.episode_cap)
    finally:
        env.close()
    return EpisodeResult(
        fitness=evaluation.episode_return,
        steps=evaluation.steps,
        physics_steps=evaluation.steps * problem.physics_substeps,
        failed=evaluation.unstable,
        reason="simulation unstable" if evaluation.unstable else None,
    )


def _configure_torch() -> None:
    """One thread (the study's budgets are per CPU), and no argument checks in torch.distributions.

    The checks run on every action sampled and every minibatch, about a tenth
    of PPO's overhead per step; what they would catch (NaN in the network) is
    checked once per evaluation instead, by :func:`_check_finite`. Both
    settings are process-wide: a worker process runs nothing else with torch.
    """
    torch.set_num_threads(1)
    torch.distributions.Distribution.set_default_validate_args(False)


def _check_finite(policy: ActorCriticPolicy) -> None:
    if not all(torch.isfinite(p).all() for p in policy.parameters()):
        raise FloatingPointError("the policy's weights are no longer finite (NaN or inf)")
