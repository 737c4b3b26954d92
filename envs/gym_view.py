"""The Gymnasium view of one design: a thin ``gymnasium.Env`` over a problem's own simulation.

A problem's ``make_env(design, length)`` returns one, so any RL library
(stable-baselines3, CleanRL, ...) can train a controller for a coopt design.
It is an adapter, not a second contract: the physics, the early ends and the
score are the problem's (each problem's ``gym_env`` module says which of its
functions it drives), and this base only turns them into Gymnasium's
``reset`` / ``step``:

- action: one number per actuated joint, the joint targets the study's
  controllers produce, clipped to ``[-bound, bound]``;
- reward: the change of the problem's fitness-so-far, with the fitness 0
  before the first step. So an episode's return is the problem's fitness
  for the same actions (up to float rounding of the sum), and the last
  step's ``info["fitness"]`` is that fitness exactly, as ``episode`` or
  ``replay`` scores it;
- termination follows the problem: its early ends (gym-rem 2D's falls and
  finish line) and a simulation that blows up terminate, with the problem's
  ``failure_fitness`` as the fitness and ``info["failed"]``/``info["reason"]``;
  the problem's episode length (its ``length``, default ``default_length``)
  truncates;
- observations are float32; a non-finite one ends the episode as a failure
  (its values are zeroed so a normaliser is not poisoned).

Episodes are deterministic (as the problems'): ``reset(seed=...)`` seeds
only ``np_random``, which nothing in the simulation uses.

Rendering follows Gymnasium's convention: a view made with
``render_mode="rgb_array"`` (its ``metadata["render_modes"]``; None, the
default, renders nothing) returns from :meth:`DesignEnv.render` an
``H x W x 3`` uint8 frame of the current state, ``render_size`` (width,
height) pixels, and ``metadata["render_fps"]`` is one frame per step of the
problem's time. What each problem draws is in its ``render`` module
(:mod:`coopt.envs.render` has what they share); drawing only reads the
simulation, so the episode is the same with or without it.
"""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from coopt.envs.render import DEFAULT_SIZE, check_render_mode, check_size


@dataclass(frozen=True)
class Advance:
    """What one step of the simulation gave: the observation, the fitness if the episode ended now,
    whether the problem ends it here, why the simulation is unusable (if it is: the fitness becomes
    the problem's penalty), and ``flag``, a reason the problem flags a fitness it scored itself."""

    observation: np.ndarray
    fitness: float
    ended: bool = False
    unstable: str | None = None
    flag: str | None = None


class DesignEnv(gym.Env[np.ndarray, np.ndarray]):
    """Subclasses build the simulation in :meth:`_start` and step it in :meth:`_advance`; one that
    renders declares ``rgb_array`` in its ``metadata`` and draws the current state in :meth:`_frame`."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        n_actions: int,
        bound: float,
        n_observations: int,
        length: int,
        failure_fitness: float,
        render_mode: str | None = None,
        render_size: tuple[int, int] = DEFAULT_SIZE,
    ) -> None:
        if isinstance(length, bool) or not isinstance(length, (int, np.integer)) or length < 1:
            raise ValueError(f"length must be a positive int, got {length!r}")
        self.render_mode = check_render_mode(render_mode, self.metadata["render_modes"])
        self.render_size = check_size(render_size)
        self.action_space = spaces.Box(-bound, bound, (n_actions,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (n_observations,), np.float32)
        self.length = int(length)
        self.failure_fitness = float(failure_fitness)
        self._bound = float(bound)
        self._t = 0
        self._fitness = 0.0

    @abstractmethod
    def _start(self) -> np.ndarray:
        """Build the design's simulation at rest; its first observation."""

    @abstractmethod
    def _advance(self, action: np.ndarray, t: int) -> Advance:
        """Apply ``action`` (float64, clipped) for step ``t`` (0-based) of the episode."""

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._t, self._fitness = 0, 0.0
        return self._observation(self._start()), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = np.clip(np.asarray(action, dtype=float).reshape(self.action_space.shape), -self._bound, self._bound)
        advance = self._advance(action, self._t)
        self._t += 1
        observation = np.asarray(advance.observation, dtype=np.float64)
        unstable = advance.unstable
        if unstable is None and not np.isfinite(observation).all():
            unstable = "simulation produced a NaN or infinite state"
        fitness = self.failure_fitness if unstable is not None else float(advance.fitness)
        terminated = advance.ended or unstable is not None
        truncated = not terminated and self._t >= self.length
        reward = fitness - self._fitness
        self._fitness = fitness
        info: dict[str, Any] = {}
        if terminated or truncated:
            reason = unstable or advance.flag
            info = {"fitness": fitness, "failed": reason is not None, "reason": reason}
        if unstable is not None:
            observation = np.zeros_like(observation)
        return self._observation(observation), float(reward), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """The current state as an ``H x W x 3`` uint8 frame (``render_mode="rgb_array"``); None without a render mode."""
        if self.render_mode is None:
            gym.logger.warn("render() was called on a view made without a render_mode; pass render_mode='rgb_array'")
            return None
        return self._frame(self.render_size)

    def _frame(self, size: tuple[int, int]) -> np.ndarray:
        """Draw the current state, ``size`` (width, height) pixels; only views that declare ``rgb_array`` do."""
        raise NotImplementedError(f"{type(self).__name__} does not render")

    @staticmethod
    def _observation(values: np.ndarray) -> np.ndarray:
        return np.asarray(values, dtype=np.float32)
