"""PPO (stable-baselines3) with the study's Evogym settings (evogym 1.0's PPO).

quantity = PPO updates, length = rollout steps per update (1 environment).
As the study's ``examples/ppo/run.py`` (other_repos/evogym/examples/ppo/
run.py:128, 204), a training of quantity N runs updates j = 0..N, i.e. N + 1
rollouts: its loop tests ``get_inner_quantity() <= j`` after update j.

Settings: Adam lr 2.5e-4 (eps 1e-5), clip 0.1, 4 epochs of 4 minibatches
(batch = length // 4: 32 for the 128-step rollout), gamma 0.99, GAE lambda
0.95, entropy 0.01, gradient norm 0.5, a 64x64 tanh MLP for actor and
critic, and VecNormalize on observations and (with gamma) rewards, as the
study's ``make_vec_envs`` (``normalize_reward=False`` normalises observations
only). The pieces where stable-baselines3's defaults differ from the study's
code are set to the study's:

- learning rate: update j runs at lr x (1 - j / lr_decay_updates), the
  study's ``update_linear_schedule(j, num_updates)`` with ``num_updates =
  10e6 // length`` (run.py:119-135): 78,125 updates at length 128, so the rate
  barely decays and a shorter training is the same training stopped earlier.
  The default (None) is that horizon; ``lr_decay_updates`` = quantity decays
  to 0 at the end of the training instead (what coopt did before);
- value loss: the study's is value_loss_coef 0.5 x 0.5 x squared error
  (a2c_ppo_acktr/algo/ppo.py:74-80), so ``vf_coef`` (SB3 multiplies the
  squared error itself) defaults to 0.25;
- initial weights: the action mean's layer is orthogonal with gain 1
  (a2c_ppo_acktr/distributions.py:80-83) and the value head with gain sqrt(2)
  (model.py:205-216), not SB3's 0.01 and 1. With SB3's 0.01 every early mean
  is near 0 and evogym clips it to 0.6, so an early deterministic policy plays
  one constant action whatever it has learnt;
- time limits: the study ignores them (``use_proper_time_limits`` False), so
  the 500-step cap ends an episode like a terminal state, without SB3's
  bootstrap from the value of the truncated state.

Evaluations follow run.py:184-201: after update j, when j is a multiple of
``eval_interval`` (50) and at least two training episodes have finished, the
policy plays one deterministic episode (at most ``problem.episode_cap``
steps) in a separate env with the normaliser frozen. Fitness is the best
evaluation return, and the controller kept is the policy and normaliser
statistics at that evaluation, so :func:`replay` reproduces the fitness
exactly. Where the study would end a training with no evaluation at all (a
quantity below the interval; it then scores -inf) one evaluation follows the
last update instead.

Accounting is exact, the study's: ``steps`` = (quantity + 1) x length
training steps plus every evaluation step; ``physics_steps`` = steps x the
problem's substeps (30 for Evogym; a step on which the simulator goes
unstable stops within it but is counted whole). The allowance, (quantity + 1)
x length + (quantity // eval_interval + 1) x cap, is the bound a training can
reach when every possible evaluation runs the full episode.

Training depends on the seed and the update count only, never on quantity
(which only says where to stop), so a longer training with the same seed
replays a shorter one exactly and continues it.

A simulation that goes unstable scores evogym's penalty (in its reward) and,
if it happens in the evaluation that gives the fitness, flags the result.
A training that breaks (NaN in the network, a simulator error) ends there,
flagged, with the steps it used and its best evaluation so far (or the
problem's failure fitness), so the run goes on.

Remaining differences from the study's PPO (a2c_ppo_acktr): it normalises
advantages once over the whole rollout, SB3 per minibatch; it clips the value
loss (the larger of the clipped and unclipped squared errors), SB3 does not.
"""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO as SB3PPO
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from envs.base import Design, EpisodeResult
from workers.learners.base import Learner, TrainingOutcome, TrainingProgress


@runtime_checkable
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


# The study's num_env_steps: the learning rate's horizon is this many steps' worth of updates (run.py:119-120).
STUDY_ENV_STEPS = 10_000_000


class PPO(Learner):
    name: ClassVar[str] = "ppo"
    trains = RLProblem

    def __init__(
        self,
        learning_rate: float = 2.5e-4,
        clip_range: float = 0.1,
        n_epochs: int = 4,
        minibatches: int = 4,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        ent_coef: float = 0.01,
        vf_coef: float = 0.25,
        max_grad_norm: float = 0.5,
        eval_interval: int = 50,
        normalize_reward: bool = True,
        lr_decay_updates: int | None = None,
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
        if lr_decay_updates is not None and (
            isinstance(lr_decay_updates, bool) or not isinstance(lr_decay_updates, int) or lr_decay_updates < 1
        ):
            raise ValueError(
                "learner_params.lr_decay_updates must be a positive int (or null: the study's"
                f" {STUDY_ENV_STEPS} // length), got {lr_decay_updates!r}"
            )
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
        self.lr_decay_updates = lr_decay_updates

    def evaluations(self, quantity: int) -> int:
        """The most evaluation episodes a training of ``quantity`` can play: after updates 0, interval, ..."""
        return quantity // self.eval_interval + 1

    def allowance(self, problem: RLProblem, quantity: int, length: int) -> int:
        return (quantity + 1) * length + self.evaluations(quantity) * problem.episode_cap

    def decay_horizon(self, length: int) -> int:
        """Updates over which the learning rate falls to 0: the study's 10e6 // length unless set."""
        return self.lr_decay_updates or max(1, STUDY_ENV_STEPS // length)

    def train(
        self, problem: RLProblem, design: Design, quantity: int, length: int, seed: int
    ) -> Iterator[TrainingProgress | TrainingOutcome]:
        problem.validate(design)  # a bad body is the caller's error, not a failed training
        _configure_torch()
        # Monitor records finished training episodes (the study's too: ppo/envs.py:51-55, run.py:151-153).
        venv = VecNormalize(
            DummyVecEnv([lambda: Monitor(_TimeLimitIsTerminal(problem.make_env(design)))]),
            norm_obs=True,
            norm_reward=self.normalize_reward,
            gamma=self.gamma,
        )
        eval_env = problem.make_env(design)
        model = self._model(venv, length, seed)
        evaluation_steps = _Counter()
        best: Evaluation | None = None
        controller: dict[str, Any] = {}
        error: str | None = None
        try:
            for j in _evaluation_points(quantity, self.eval_interval):
                model.learn((j + 1) * length - model.num_timesteps, reset_num_timesteps=False, log_interval=None)
                _check_finite(model.policy)
                due = j % self.eval_interval == 0 and len(model.ep_info_buffer) >= 2  # run.py:184-185
                if not (due or (j == quantity and best is None)):
                    continue
                evaluation = run_episode(
                    _Actor(model.policy, _Normaliser.of(venv)), eval_env, problem.episode_cap, evaluation_steps
                )
                if best is None or evaluation.episode_return > best.episode_return:
                    best = evaluation
                    controller = self._controller(model.policy, _Normaliser.of(venv), j + 1, evaluation)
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

    def _model(self, venv: VecNormalize, length: int, seed: int) -> SB3PPO:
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
        # The study's initial heads (see the module docstring); seeded, so part of the replay.
        with torch.no_grad():
            for head, gain in ((model.policy.action_net, 1.0), (model.policy.value_net, math.sqrt(2))):
                torch.nn.init.orthogonal_(head.weight, gain=gain)
                head.bias.zero_()
        lr0, horizon = self.learning_rate, self.decay_horizon(length)

        # SB3 decays by the progress of one learn() call; training runs in chunks
        # between evaluations, so the schedule reads the update count instead.
        # train() runs right after update j's rollout, when num_timesteps = (j + 1) x length.
        def linear_decay(_progress_remaining: float) -> float:
            update = max(model.num_timesteps // length - 1, 0)
            return lr0 * max(0.0, 1.0 - update / horizon)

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


def _evaluation_points(quantity: int, interval: int) -> list[int]:
    """The updates after which training pauses: every possible evaluation (0, interval, ...) and the last, quantity."""
    return sorted({*range(0, quantity + 1, interval), quantity})


class _TimeLimitIsTerminal(gym.Wrapper):
    """An episode cut by the time limit ends as if terminal, as in the study (``use_proper_time_limits`` False).

    SB3 would otherwise bootstrap the last reward with the value of the cut-off state.
    """

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated or truncated, False, info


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
