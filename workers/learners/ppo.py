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

SB3's rollout and update run as :class:`_DirectPPO` computes them for the one
environment and network used here: SB3's operations, without its generic
per-step machinery, so bit for bit SB3's training at about half its
overhead per step (``benchmarks/evogym_learner.py``).

Remaining differences from the study's PPO (a2c_ppo_acktr): it normalises
advantages once over the whole rollout, SB3 per minibatch; it clips the value
loss (the larger of the clipped and unclipped squared errors), SB3 does not.
"""

from __future__ import annotations

import base64
import io
import math
from collections import deque
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from typing import Any, ClassVar, Protocol

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from pydantic import Field
from stable_baselines3 import PPO as SB3PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from coopt.envs.base import Design, EpisodeResult
from coopt.envs.params import Params
from coopt.workers.learners.base import Learner, Policy, Stop, TrainingOutcome, TrainingProgress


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


class PPOParams(Params):
    """PPO's settings; the defaults are the study's (evogym's run.py and its ppo.py)."""

    learning_rate: float = Field(2.5e-4, gt=0, description="Adam's learning rate at the first update")
    clip_range: float = Field(0.1, gt=0, description="PPO's clip of the probability ratio")
    n_epochs: int = Field(4, ge=1, description="passes over each rollout")
    minibatches: int = Field(4, ge=1, description="minibatches each pass splits the rollout into")
    gamma: float = Field(0.99, gt=0, le=1, description="discount")
    gae_lambda: float = Field(0.95, gt=0, le=1, description="GAE's lambda")
    ent_coef: float = Field(0.01, ge=0, description="entropy bonus coefficient")
    vf_coef: float = Field(
        0.25,
        ge=0,
        description="value loss coefficient: the study's 0.5 x its loss of 1/2 squared error (SB3's is the squared error)",
    )
    max_grad_norm: float = Field(0.5, gt=0, description="gradient norm clip")
    eval_interval: int = Field(50, ge=1, description="updates between two deterministic evaluation episodes")
    normalize_reward: bool = Field(True, description="normalise rewards by a running return variance, as the study")
    lr_decay_updates: int | None = Field(
        None,
        ge=1,
        description=(
            "updates over which the learning rate decays linearly to 0 (a training stops at its quantity, so a reduced"
            f" budget is the same training stopped earlier); null: the study's {STUDY_ENV_STEPS:,} // length, 78,125 at"
            " length 128; the quantity gives a full decay"
        ),
    )


class PPO(Learner):
    name: ClassVar[str] = "ppo"
    resumable: ClassVar[bool] = True
    stoppable: ClassVar[bool] = True  # at its evaluations, where its best so far can change
    requires = ("make_env", "episode_cap", "physics_substeps")  # RLProblem

    Params = PPOParams
    params: PPOParams

    def policy(self, problem: RLProblem, design: Design, controller: dict[str, Any], length: int) -> Policy:
        """The stored policy's deterministic actions, for at most the episode cap (as :func:`replay` plays it)."""
        act = stored_actor(controller)
        return Policy(lambda observation, step: act(observation), problem.episode_cap)

    def evaluations(self, quantity: int) -> int:
        """The most evaluation episodes a training of ``quantity`` can play: after updates 0, interval, ..."""
        return quantity // self.params.eval_interval + 1

    def allowance(self, problem: RLProblem, quantity: int, length: int) -> int:
        return (quantity + 1) * length + self.evaluations(quantity) * problem.episode_cap

    def decay_horizon(self, length: int) -> int:
        """Updates over which the learning rate falls to 0: the study's 10e6 // length unless set."""
        return self.params.lr_decay_updates or max(1, STUDY_ENV_STEPS // length)

    def train(
        self,
        problem: RLProblem,
        design: Design,
        quantity: int,
        length: int,
        seed: int,
        resume: dict[str, Any] | None = None,
        stop: Stop | None = None,
    ) -> Iterator[TrainingProgress | TrainingOutcome]:
        """Train ``quantity`` updates; with ``resume`` (an earlier outcome's state) continue that training.

        With ``stop``, the training ends after the first evaluation whose progress
        the predicate names (the only points where PPO's best so far moves), with
        the steps it used, ``stopped_early`` and its curve of evaluations.

        A resumed training picks up the policy, Adam's moments, the normaliser's
        statistics, the update count (so the learning rate and the evaluation
        points go on where they were) and the best evaluation so far, and runs
        updates from the next one up to ``quantity``, charging only those steps
        and their evaluations. It is not the uninterrupted training's exact
        continuation: the training episode in progress is not stored, so the
        environment starts a new episode, and action noise is drawn from a
        stream seeded by (seed, updates done).
        """
        problem.validate(design)  # a bad body is the caller's error, not a failed training
        if resume is not None and quantity <= resume["updates"]:
            raise ValueError(f"quantity {quantity} does not continue a training of {resume['updates']} updates")
        _configure_torch()
        # Monitor records finished training episodes (the study's too: ppo/envs.py:51-55, run.py:151-153).
        venv = VecNormalize(
            DummyVecEnv([lambda: Monitor(_TimeLimitIsTerminal(problem.make_env(design)))]),
            norm_obs=True,
            norm_reward=self.params.normalize_reward,
            gamma=self.params.gamma,
        )
        eval_env = problem.make_env(design)
        evaluation_steps = _Counter()
        best: Evaluation | None = None
        controller: dict[str, Any] = {}
        if resume is None:
            model = self._model(venv, length, seed)
            first_update = 0
        else:
            model = self._model(venv, length, _continuation_seed(seed, resume["updates"]))
            _restore(model, venv, resume)
            best = Evaluation(**resume["best"]) if resume["best"] is not None else None
            controller = resume["controller"]
            first_update = resume["updates"] + 1
        start_timesteps = model.num_timesteps
        curve: list[tuple[int, float]] = []
        stopped = False
        error: str | None = None
        try:
            for j in (j for j in _evaluation_points(quantity, self.params.eval_interval) if j >= first_update):
                model.learn((j + 1) * length - model.num_timesteps, reset_num_timesteps=False, log_interval=None)
                _check_finite(model.policy)
                due = j % self.params.eval_interval == 0 and len(model.ep_info_buffer) >= 2  # run.py:184-185
                if not (due or (j == quantity and best is None)):
                    continue
                evaluation = run_episode(
                    _Actor(model.policy, _Normaliser.of(venv)), eval_env, problem.episode_cap, evaluation_steps
                )
                if best is None or evaluation.episode_return > best.episode_return:
                    best = evaluation
                    controller = self._controller(model.policy, _Normaliser.of(venv), j + 1, evaluation)
                steps = model.num_timesteps - start_timesteps + evaluation_steps.value
                progress = TrainingProgress(steps, steps * problem.physics_substeps, best.episode_return)
                curve.append((steps, best.episode_return))
                yield progress
                if stop is not None and j < quantity and stop(progress):
                    stopped = True
                    break
        except Exception as err:  # the design's training broke; the run goes on with the steps it used
            error = f"training stopped after {model.num_timesteps} steps: {type(err).__name__}: {err}"
        finally:
            venv.close()
            eval_env.close()
        steps = model.num_timesteps - start_timesteps + evaluation_steps.value
        failed = error is not None or (best is not None and best.unstable)
        yield TrainingOutcome(
            fitness=best.episode_return if best is not None else problem.failure_fitness,
            steps=steps,
            physics_steps=steps * problem.physics_substeps,
            controller=controller,
            failed=failed,
            failure_reason=error or ("simulation unstable in the best evaluation episode" if failed else None),
            stopped_early=stopped,
            resume=None if error is not None or stopped else _resume_state(model, venv, quantity, best, controller),
            curve=curve if stop is not None else None,
        )

    def _model(self, venv: VecNormalize, length: int, seed: int) -> SB3PPO:
        batch_size = max(1, length // self.params.minibatches)
        model = _DirectPPO(
            "MlpPolicy",
            venv,
            learning_rate=self.params.learning_rate,
            n_steps=length,
            batch_size=batch_size,
            n_epochs=self.params.n_epochs,
            gamma=self.params.gamma,
            gae_lambda=self.params.gae_lambda,
            clip_range=self.params.clip_range,
            ent_coef=self.params.ent_coef,
            vf_coef=self.params.vf_coef,
            max_grad_norm=self.params.max_grad_norm,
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
        lr0, horizon = self.params.learning_rate, self.decay_horizon(length)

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


# the constants of torch's Normal.log_prob and Normal.entropy, computed as torch does (torch/distributions/normal.py)
_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))
_HALF_LOG_2PI_E = 0.5 + 0.5 * math.log(2 * math.pi)


class _DirectPPO(SB3PPO):
    """SB3's PPO computed directly for the one environment and the one network the learner uses.

    A Walker-v0 step costs a few milliseconds; SB3's generic code added about
    half as much again per step: a ``torch.distributions`` object and a dozen
    module calls for each forward pass, the vectorised env's dispatch and deep
    copies of ``info``, ``np.mean`` and ``np.var`` over a single row in
    VecNormalize, tensor clones into the buffer, and in the update the
    statistics it computes only to log them. :meth:`collect_rollouts` is
    SB3's ``OnPolicyAlgorithm.collect_rollouts`` over ``VecNormalize(DummyVecEnv([env]))``
    and :meth:`train` SB3's ``PPO.train`` (without value clipping or a KL
    target, which the learner does not use), each with the same operations on
    tensors of the same shapes in the same order: the same floats, the same
    draws from torch's and numpy's generators, the same gradients, so the same
    training (``test_the_direct_ppo_is_sb3s_ppo``).
    """

    def collect_rollouts(
        self, env: VecNormalize, callback: BaseCallback, rollout_buffer: RolloutBuffer, n_rollout_steps: int
    ) -> bool:
        _check_one_env(env)
        policy = self.policy
        policy.set_training_mode(False)
        rollout_buffer.reset()
        callback.on_rollout_start()
        actor = _layers(policy.mlp_extractor.policy_net, policy.action_net)
        critic = _layers(policy.mlp_extractor.value_net, policy.value_net)
        low, high = self.action_space.low, self.action_space.high
        with torch.inference_mode():
            # DiagGaussianDistribution's scale, ones_like(mean) x exp(log_std), and the terms of
            # Normal.log_prob that depend on it only: log_std is fixed within a rollout
            std = torch.ones((1, self.action_space.shape[0])) * policy.log_std.exp()
            two_var, log_scale = 2 * std**2, std.log()
            for step in range(n_rollout_steps):
                obs = torch.from_numpy(self._last_obs)  # preprocess_obs and Flatten leave a float32 row as it is
                value = _forward(obs, critic)
                mean = _forward(obs, actor)
                action = mean + torch.empty_like(mean).normal_() * std  # Normal.rsample
                log_prob = (-((action - mean) ** 2) / two_var - log_scale - _LOG_SQRT_2PI).sum(dim=1)
                actions = action.numpy()
                new_obs, rewards, dones, info = _step(env, np.clip(actions, low, high))
                self.num_timesteps += 1
                if not callback.on_step():
                    return False
                self._update_info_buffer([info], dones)
                # RolloutBuffer.add, without its copies
                rollout_buffer.observations[step] = self._last_obs
                rollout_buffer.actions[step] = actions
                rollout_buffer.rewards[step] = rewards
                rollout_buffer.episode_starts[step] = self._last_episode_starts
                rollout_buffer.values[step] = value.numpy().flatten()
                rollout_buffer.log_probs[step] = log_prob.numpy()
                rollout_buffer.pos = step + 1
                self._last_obs, self._last_episode_starts = new_obs, dones
            rollout_buffer.full = rollout_buffer.pos == rollout_buffer.buffer_size
            last_values = _forward(torch.from_numpy(self._last_obs), critic)
            rollout_buffer.compute_returns_and_advantage(last_values=last_values, dones=dones)
        callback.on_rollout_end()
        return True

    def train(self) -> None:
        """SB3's ``PPO.train``, without the losses, KL and clip fraction it computes only to log them."""
        policy = self.policy
        policy.set_training_mode(True)
        self._update_learning_rate(policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)
        actor = _layers(policy.mlp_extractor.policy_net, policy.action_net)
        critic = _layers(policy.mlp_extractor.value_net, policy.value_net)
        parameters = list(policy.parameters())
        for _ in range(self.n_epochs):
            for batch in self.rollout_buffer.get(self.batch_size):
                # ActorCriticPolicy.evaluate_actions: the Gaussian's log-probability and entropy as torch's Normal
                obs = batch.observations.float()
                mean = _forward(obs, actor)
                std = torch.ones_like(mean) * policy.log_std.exp()
                log_prob = (-((batch.actions - mean) ** 2) / (2 * std**2) - std.log() - _LOG_SQRT_2PI).sum(dim=1)
                values = _forward(obs, critic).flatten()
                entropy = (_HALF_LOG_2PI_E + torch.log(std)).sum(dim=1)
                advantages = batch.advantages
                if self.normalize_advantage and len(advantages) > 1:
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
                ratio = torch.exp(log_prob - batch.old_log_prob)
                policy_loss = -torch.min(
                    advantages * ratio, advantages * torch.clamp(ratio, 1 - clip_range, 1 + clip_range)
                ).mean()
                value_loss = F.mse_loss(batch.returns, values)
                entropy_loss = -torch.mean(entropy)
                loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
                policy.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(parameters, self.max_grad_norm)
                policy.optimizer.step()
        self._n_updates += self.n_epochs


def _check_one_env(venv: VecNormalize) -> None:
    """The rollout computes VecNormalize(DummyVecEnv) of one flat-observation env, training, directly: nothing else."""
    if not (
        isinstance(venv, VecNormalize)
        and isinstance(venv.venv, DummyVecEnv)
        and venv.num_envs == 1
        and venv.training
        and venv.norm_obs
        and len(venv.observation_space.shape) == 1
    ):
        raise TypeError(f"PPO's rollout needs a training VecNormalize(DummyVecEnv) of one flat env, got {venv}")


def _step(venv: VecNormalize, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
    """``venv.step(actions)`` for its one env: DummyVecEnv's auto-reset and dtypes, then VecNormalize's updates.

    Returns the normalised observation and reward, the done flags and the
    env's own ``info`` (DummyVecEnv's extra keys serve only SB3's bootstrap of
    truncated episodes, which never happen here).
    """
    (env,) = venv.venv.envs
    obs, reward, terminated, truncated, info = env.step(actions[0])
    if truncated:  # SB3 would bootstrap this step from the value of the cut-off state
        raise RuntimeError("PPO's training env must end time limits as terminal (_TimeLimitIsTerminal)")
    if terminated:
        obs, _ = env.reset()
    obs = np.array([obs], dtype=venv.observation_space.dtype)
    rewards = np.array([reward], dtype=np.float32)
    dones = np.array([terminated], dtype=bool)
    venv.old_obs, venv.old_reward = obs, rewards
    _update_with_row(venv.obs_rms, obs)
    venv.returns = venv.returns * venv.gamma + rewards
    _update_with_row(venv.ret_rms, venv.returns)
    normalised = venv._normalize_obs(obs, venv.obs_rms).astype(np.float32)
    rewards = venv.normalize_reward(rewards)
    venv.returns[dones] = 0
    return normalised, rewards, dones, info


def _update_with_row(stats: RunningMeanStd, batch: np.ndarray) -> None:
    """``stats.update(batch)`` for a batch of one row, without np.mean and np.var.

    Over one row they are exact: the mean is the row and the variance
    (row - row)**2 (zero, or NaN where the row is not finite); computed so.
    """
    row = batch[0]
    deviation = row - row
    stats.update_from_moments(row, deviation * deviation, 1)


def _layers(net: torch.nn.Sequential, head: torch.nn.Linear) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """The (weight, bias) of SB3's Linear-Tanh MLP (MlpPolicy's default network) and of its head."""
    modules = list(net)
    if [type(module) for module in modules] != [torch.nn.Linear, torch.nn.Tanh] * (len(modules) // 2):
        raise TypeError(f"expected SB3's MLP of Linear and Tanh layers, got {net}")
    return [(linear.weight, linear.bias) for linear in [*modules[::2], head]]


def _forward(x: torch.Tensor, layers: list[tuple[torch.Tensor, torch.Tensor]]) -> torch.Tensor:
    """The MLP and its head on ``x``: the ops the modules' forward calls, without the module calls."""
    *hidden, (weight, bias) = layers
    for hidden_weight, hidden_bias in hidden:
        x = torch.tanh(F.linear(x, hidden_weight, hidden_bias))
    return F.linear(x, weight, bias)


def _continuation_seed(seed: int, updates: int) -> int:
    """The seed of a training resumed after ``updates``: its own stream, not a repeat of the first one's noise."""
    return int(np.random.SeedSequence([seed, updates]).generate_state(1)[0])


def _resume_state(
    model: SB3PPO, venv: VecNormalize, updates: int, best: Evaluation | None, controller: dict[str, Any]
) -> dict[str, Any]:
    """What :meth:`PPO.train` continues from: weights and Adam's state, normaliser, counters, best so far."""
    buffer = io.BytesIO()
    torch.save({"policy": model.policy.state_dict(), "optimizer": model.policy.optimizer.state_dict()}, buffer)
    return {
        "updates": updates,
        "num_timesteps": model.num_timesteps,
        "weights": base64.b64encode(buffer.getvalue()).decode("ascii"),
        "obs_rms": _running_stats(venv.obs_rms),
        "ret_rms": _running_stats(venv.ret_rms),
        # finished training episodes' return and length (not Monitor's wall-clock "t": a state is reproducible)
        "episodes": [{"r": float(info["r"]), "l": int(info["l"])} for info in model.ep_info_buffer],
        "best": None if best is None else asdict(best),
        "controller": controller,
    }


def _restore(model: SB3PPO, venv: VecNormalize, state: dict[str, Any]) -> None:
    weights = torch.load(io.BytesIO(base64.b64decode(state["weights"])), weights_only=True)
    model.policy.load_state_dict(weights["policy"])
    model.policy.optimizer.load_state_dict(weights["optimizer"])
    for stats, saved in ((venv.obs_rms, state["obs_rms"]), (venv.ret_rms, state["ret_rms"])):
        stats.mean, stats.var, stats.count = np.asarray(saved["mean"]), np.asarray(saved["var"]), saved["count"]
    model.num_timesteps = state["num_timesteps"]
    # SB3 keeps its episode buffers when learning goes on (reset_num_timesteps=False) and creates
    # them only when both are missing; the evaluation rule reads how many training episodes finished.
    model.ep_info_buffer = deque(state["episodes"], maxlen=model._stats_window_size)
    model.ep_success_buffer = deque(maxlen=model._stats_window_size)


def _running_stats(stats) -> dict[str, Any]:
    return {"mean": np.asarray(stats.mean).tolist(), "var": np.asarray(stats.var).tolist(), "count": float(stats.count)}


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

    That is the Gaussian's mean clipped to the action space; computed directly
    (:func:`_forward`), it skips ``predict``'s per-call mode switching, checks
    and module calls, which cost more than the network itself.
    """

    def __init__(self, policy: ActorCriticPolicy, normalise: _Normaliser) -> None:
        policy.set_training_mode(False)
        self.layers = _layers(policy.mlp_extractor.policy_net, policy.action_net)
        self.normalise = normalise
        self.low = policy.action_space.low
        self.high = policy.action_space.high

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            mean = _forward(torch.from_numpy(self.normalise(obs))[None], self.layers)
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


def stored_actor(controller: dict[str, Any]) -> _Actor:
    """A stored PPO controller's deterministic policy, its normaliser frozen as it was at the evaluation."""
    policy = ActorCriticPolicy.load(io.BytesIO(base64.b64decode(controller["policy"])), device="cpu")
    return _Actor(policy, _Normaliser.from_json(controller["normaliser"]))


def replay(problem: RLProblem, design: Design, controller: dict[str, Any]) -> EpisodeResult:
    """Play a stored PPO controller's deterministic episode again (it scores its ``evaluation_return``)."""
    problem.validate(design)
    act = stored_actor(controller)
    env = problem.make_env(design)
    try:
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
    """One thread: the study's budgets are per CPU (process-wide; a worker process runs nothing else with torch)."""
    torch.set_num_threads(1)


def _check_finite(policy: ActorCriticPolicy) -> None:
    """NaN in the network, which no step checks, ends the training at the next evaluation point."""
    if not all(torch.isfinite(p).all() for p in policy.parameters()):
        raise FloatingPointError("the policy's weights are no longer finite (NaN or inf)")
