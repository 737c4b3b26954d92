"""An Evogym task's environment for a body, as a Gymnasium Env: drawn headless, instabilities flagged.

Each task is evogym's own env class (the same world, steps, rewards and ends;
:mod:`.tasks`), combined with :class:`Headless`, registered as
``coopt/<task>`` (``coopt/Walker-v0``, ``coopt/Carrier-v0``, ...) with
evogym's episode cap. What :class:`Headless` adds to it, and nothing else:

- ``render_mode="rgb_array"`` drawn by :mod:`.render` from the simulator's
  point masses instead of evogym's viewer, which needs a display (GLFW)
  that workers have none of; ``render_fps`` 50, one frame per step, as
  evogym's viewer targets.
- ``info["unstable"]`` on the step that ends an episode: evogym's tasks end
  an episode on an unstable simulation (with a penalty of -3) and on their
  own goals alike, and report the first only by printing. The simulator's
  own verdict is what ``EvoGymBase.step`` returns to the task's ``step``;
  :class:`_SimulatorVerdict` sits between the task's class and evogym's
  base in the method order and keeps it.
- a seeded ``reset`` (evogym's base ``reset`` never calls Gymnasium's, so a
  seeded reset left ``np_random`` unset, which ``check_env`` refuses), and
  its own stream of Python's ``random``: Catcher-v0 (the package's offset)
  and BidirectionalWalker-v0 (its goals) draw from the global ``random`` as
  they are built and reset, which would tie an episode to whatever else
  the process drew; here each env draws from a stream of its own, seeded by
  ``reset(seed=...)`` (0 until then), and the global state is left as it was.
"""

from __future__ import annotations

import random
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import gymnasium as gym
import numpy as np
from evogym.envs import BenchmarkBase

from coopt.envs.evogym import render
from coopt.envs.evogym.design import connections
from coopt.envs.evogym.tasks import STUDY_TASK, TASKS, task_spec
from coopt.envs.render import DEFAULT_SIZE, RENDER_MODES, check_render_mode, check_size

# evogym's Sim::step runs physics_updates_per_step = 30 solver updates per env step.
PHYSICS_SUBSTEPS = 30
INSTABILITY_PENALTY = -3.0
EPISODE_CAP = task_spec(STUDY_TASK).episode_cap  # Walker-v0's 500 steps


def env_id(task: str) -> str:
    return f"coopt/{task}"


class _SimulatorVerdict(BenchmarkBase):
    """Keeps what the simulator said of the last step: True when it went unstable."""

    unstable = False

    def step(self, action: dict[str, np.ndarray]) -> bool:
        self.unstable = bool(super().step(action))
        return self.unstable


class Headless:
    """Mixed in before an evogym task's class: headless ``rgb_array`` frames, ``info["unstable"]``,
    a seeded reset and its own ``random`` stream (see the module's docstring)."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 50}

    def __init__(
        self,
        body: np.ndarray,
        connections: np.ndarray | None = None,
        render_mode: str | None = None,
        render_size: tuple[int, int] = DEFAULT_SIZE,
    ) -> None:
        mode = check_render_mode(render_mode)
        self.render_size = check_size(render_size)
        self._random = random.Random(0).getstate()
        with self._own_random():
            super().__init__(body, connections)  # type: ignore[call-arg]  # no render mode: no evogym viewer
        self.render_mode = mode
        self._body = np.asarray(body, dtype=int)
        self._connections = np.asarray(connections, dtype=int)
        self._scene = render.Scene.of(self.world)  # type: ignore[attr-defined]

    @contextmanager
    def _own_random(self) -> Iterator[None]:
        outside = random.getstate()
        random.setstate(self._random)
        try:
            yield
        finally:
            self._random = random.getstate()
            random.setstate(outside)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            gym.Env.reset(self, seed=seed)  # type: ignore[arg-type]
            self._random = random.Random(seed).getstate()
        with self._own_random():
            return super().reset(seed=seed, options=options)  # type: ignore[misc]

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)  # type: ignore[misc]
        if terminated:
            info = {**info, "unstable": self.unstable}  # type: ignore[attr-defined]
        return obs, reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() was called on an env made without a render_mode; pass render_mode='rgb_array'")
            return None
        return render.draw(self, self._body, self._connections, self._scene, self.render_size)

    def close(self) -> None:
        """evogym's close, once: a second call (Gymnasium allows it) finds nothing left to close."""
        if hasattr(self, "_default_viewer"):
            super().close()  # type: ignore[misc]


def headless(task_class: type[gym.Env]) -> type[gym.Env]:
    """``task_class`` (an evogym task) with :class:`Headless` before it and the verdict under it."""
    return type(f"Headless{task_class.__name__}", (Headless, task_class, _SimulatorVerdict), {})


for _task in TASKS:
    _spec = task_spec(_task)
    gym.register(env_id(_task), entry_point=headless(_spec.env_class), max_episode_steps=_spec.episode_cap)


def make_task_env(
    task: str, body: np.ndarray, render_mode: str | None = None, render_size: tuple[int, int] = DEFAULT_SIZE
) -> gym.Env:
    """``task``'s env for ``body`` (already validated), without the env checker's per-step overhead."""
    rendering: dict[str, Any] = {} if render_mode is None else {"render_mode": check_render_mode(render_mode)}
    if render_size != DEFAULT_SIZE:
        rendering["render_size"] = check_size(render_size)
    return gym.make(
        env_id(task),
        body=np.asarray(body, dtype=float),
        connections=connections(body),
        disable_env_checker=True,
        **rendering,
    )
