"""The Walker-v0 environment for a body, as a Gymnasium Env, with instabilities flagged.

Walker-v0 (flat ground, 500-step cap): the reward of a step is the change of
the robot's centre-of-mass x; a step where the simulator goes unstable ends
the episode with evogym's penalty of -3 added; reaching x > 9.9 ends it with
+1. Upstream reports an instability only by printing, so :class:`FlagInstability`
tells the two endings apart and sets ``info["unstable"]``.

The env is :class:`RenderedWalker`, registered as ``coopt/Walker-v0``:
evogym's ``WalkingFlat`` itself (the same world, steps and rewards), with
``render_mode="rgb_array"`` drawn by :mod:`.render` from the simulator's
point masses instead of evogym's viewer, which needs a display (GLFW) that
workers have none of. Its ``render_fps`` is 50, one frame per step, as
evogym's viewer targets.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from evogym.envs.walk import WalkingFlat

from coopt.envs.evogym import render
from coopt.envs.evogym.design import connections
from coopt.envs.render import DEFAULT_SIZE, RENDER_MODES, check_render_mode, check_size

ENV_ID = "coopt/Walker-v0"
EPISODE_CAP = 500
# evogym's Sim::step runs physics_updates_per_step = 30 solver updates per env step.
PHYSICS_SUBSTEPS = 30
INSTABILITY_PENALTY = -3.0
# WalkingFlat's goal test: centre of mass past 99 voxels of 0.1.
GOAL_X = 99 * 0.1


class RenderedWalker(WalkingFlat):
    """evogym's Walker-v0 (``WalkingFlat``) whose ``rgb_array`` frames are drawn headless by :mod:`.render`."""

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
        super().__init__(body, connections)  # no render mode: evogym's viewer is never made
        self.render_mode = mode
        self._body = np.asarray(body, dtype=int)
        self._connections = np.asarray(connections, dtype=int)
        self._ground = [
            (obj.pos.x + x, obj.pos.y + y)
            for name, obj in self.world.objects.items()
            if name != "robot"
            for y, x in zip(*np.nonzero(obj.grid))
        ]

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() was called on a Walker made without a render_mode; pass render_mode='rgb_array'")
            return None
        return render.draw(self, self._body, self._connections, self._ground, self.render_size)

    def close(self) -> None:
        """evogym's close, once: a second call (Gymnasium allows it) finds nothing left to close."""
        if hasattr(self, "_default_viewer"):
            super().close()


gym.register(ENV_ID, entry_point=RenderedWalker, max_episode_steps=EPISODE_CAP)


class FlagInstability(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Marks steps that ended the episode because the simulation became unstable."""

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)  # so the wrapped env's spec can be recreated
        gym.Wrapper.__init__(self, env)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated:
            sim = self.env.unwrapped
            x = float(np.mean(sim.object_pos_at_time(sim.get_time(), "robot")[0]))
            info = {**info, "unstable": not x > GOAL_X}
        return obs, reward, terminated, truncated, info


class SeededReset(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Seeds ``np_random`` on ``reset(seed=...)``, as Gymnasium's ``Env.reset`` does.

    evogym's base ``reset`` never calls Gymnasium's, so a seeded reset leaves the
    generator unset (``check_env`` refuses that). Walker-v0 draws nothing from it.
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            gym.Env.reset(self.env.unwrapped, seed=seed)
        return self.env.reset(seed=seed, options=options)


def make_walker(
    body: np.ndarray, render_mode: str | None = None, render_size: tuple[int, int] = DEFAULT_SIZE
) -> gym.Env:
    """Walker-v0 for ``body`` (already validated), without the env checker's per-step overhead."""
    rendering = {} if render_mode is None else {"render_mode": check_render_mode(render_mode)}
    if render_size != DEFAULT_SIZE:
        rendering["render_size"] = check_size(render_size)
    env = gym.make(
        ENV_ID,
        body=np.asarray(body, dtype=float),
        connections=connections(body),
        max_episode_steps=EPISODE_CAP,
        disable_env_checker=True,
        **rendering,
    )
    return FlagInstability(SeededReset(env))
