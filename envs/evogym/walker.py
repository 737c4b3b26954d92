"""The Walker-v0 environment for a body, as a Gymnasium Env, with instabilities flagged.

Walker-v0 (flat ground, 500-step cap): the reward of a step is the change of
the robot's centre-of-mass x; a step where the simulator goes unstable ends
the episode with evogym's penalty of -3 added; reaching x > 9.9 ends it with
+1. Upstream reports an instability only by printing, so :class:`FlagInstability`
tells the two endings apart and sets ``info["unstable"]``.

Nothing here renders: evogym's viewer needs a display (GLFW), workers have none.
"""

from __future__ import annotations

import evogym.envs  # noqa: F401  (registers Walker-v0 with gymnasium)
import gymnasium as gym
import numpy as np

from coopt.envs.evogym.design import connections

ENV_ID = "Walker-v0"
EPISODE_CAP = 500
# evogym's Sim::step runs physics_updates_per_step = 30 solver updates per env step.
PHYSICS_SUBSTEPS = 30
INSTABILITY_PENALTY = -3.0
# WalkingFlat's goal test: centre of mass past 99 voxels of 0.1.
GOAL_X = 99 * 0.1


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


def make_walker(body: np.ndarray) -> gym.Env:
    """Walker-v0 for ``body`` (already validated), without the env checker's per-step overhead."""
    env = gym.make(
        ENV_ID,
        body=np.asarray(body, dtype=float),
        connections=connections(body),
        max_episode_steps=EPISODE_CAP,
        disable_env_checker=True,
    )
    return FlagInstability(SeededReset(env))
