"""Evogym's tasks: every env evogym 2.0 registers, by its own id, each one a coopt task.

The study ran Walker-v0 only; evogym registers 32 tasks (evogym/envs/__init__.py)
in six groups: walking and traversal, jumping and flipping, balancing,
object manipulation (a package, a beam), shape change and climbing. In every
one the robot is a voxel grid placed into a world evogym builds from its JSON
files, and the env, not coopt, decides the rest: the observation (its length
depends on the body and, for tasks with terrain sensors or a package, on the
task), the actions (one target in [0.6, 1.6] per actuator voxel), the reward,
when an episode ends (its own cap, ``max_episode_steps``, from 300 to 1000
steps) and the other objects in the world (simulated by evogym itself, so
their fidelity is evogym's). Every task therefore takes the GA's bodies and
PPO as Walker-v0 does. One is left out (:data:`LEFT_OUT`): Traverser-v0,
whose world has a one-voxel block, for which evogym 2.0's ``EvoSim`` passes
the simulator an uninitialised connection array (``np.empty((2, 1))``,
evogym/sim.py:84-85): its garbage indices crash the process at random
(a segmentation fault in tests/test_evogym_tasks.py, in the third env a
process built).

Body shape: evogym's examples run every task at 5x5 (``structure_shape``,
examples/run_ga.py and the paper's benchmark), and every task builds and
steps every random 5x5 body (tests/test_evogym_tasks.py), so 5x5 stays the
default everywhere; :class:`~coopt.envs.evogym.problem.EvogymParams`'s
``body_shape`` sets another grid for any task, as ``structure_shape`` does
upstream.

:data:`TASKS` lists the ids in evogym's order; a test checks it and
:data:`LEFT_OUT` against evogym's registry, so an evogym that adds or drops
a task fails loudly.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Literal, get_args

import gymnasium as gym

Task = Literal[
    "Walker-v0",
    "BridgeWalker-v0",
    "CaveCrawler-v0",
    "Jumper-v0",
    "Flipper-v0",
    "Balancer-v0",
    "Balancer-v1",
    "UpStepper-v0",
    "DownStepper-v0",
    "ObstacleTraverser-v0",
    "ObstacleTraverser-v1",
    "Hurdler-v0",
    "GapJumper-v0",
    "PlatformJumper-v0",
    "Lifter-v0",
    "Carrier-v0",
    "Carrier-v1",
    "Pusher-v0",
    "Pusher-v1",
    "BeamToppler-v0",
    "BeamSlider-v0",
    "Thrower-v0",
    "Catcher-v0",
    "AreaMaximizer-v0",
    "AreaMinimizer-v0",
    "WingspanMazimizer-v0",
    "HeightMaximizer-v0",
    "Climber-v0",
    "Climber-v1",
    "Climber-v2",
    "BidirectionalWalker-v0",
]
TASKS: tuple[str, ...] = get_args(Task)
STUDY_TASK = "Walker-v0"
LEFT_OUT = {
    "Traverser-v0": (
        "its one-voxel block gets an uninitialised connection array from evogym 2.0 (np.empty((2, 1)),"
        " evogym/sim.py:84-85), which crashes the process at random"
    )
}


@dataclass(frozen=True)
class TaskSpec:
    """One evogym task as its registration states it: the env class and its episode cap."""

    name: str
    env_class: type[gym.Env]
    episode_cap: int


def evogym_registrations() -> dict[str, gym.envs.registration.EnvSpec]:
    """The envs evogym registers (by entry point: Gymnasium's MuJoCo ``Pusher-v0`` is not evogym's)."""
    import evogym.envs  # noqa: F401  (registers evogym's envs)

    return {name: spec for name, spec in gym.registry.items() if str(spec.entry_point).startswith("evogym.envs")}


@cache
def task_spec(name: str) -> TaskSpec:
    """The task ``name`` (one of :data:`TASKS`) as evogym registers it."""
    if name not in TASKS:
        raise ValueError(f"task: unknown task {name!r}; known: {', '.join(TASKS)}")
    spec = evogym_registrations()[name]
    return TaskSpec(name, gym.envs.registration.load_env_creator(spec.entry_point), int(spec.max_episode_steps))


def misfit(name: str, shape: tuple[int, int]) -> str | None:
    """Why a ``shape`` (rows, columns) body cannot start ``name``, or None when it can.

    A task places the body's whole grid at its start and refuses one that overlaps the terrain
    (Climber-v0's chimney is 5 voxels wide, Carrier-v0's start 5 high): evogym's own check, on a
    grid of actuators, since only the grid's extent counts."""
    import numpy as np

    try:
        task_spec(name).env_class(np.full(shape, 3)).close()
    except ValueError as error:
        return f"a {shape[0]}x{shape[1]} body does not fit {name}'s start ({error})"
    return None
