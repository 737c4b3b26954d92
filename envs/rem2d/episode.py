"""One rem2d episode: step a world under precomputed joint targets, score it as the study does.

The loop is the same for both engines; a world (:class:`.world.World` on
pymunk, :class:`.box2d_world.Box2DWorld` on Box2D) supplies ``drive`` (per
row of targets: set the motors, step once at 1/50 s; the root's x after each
step, stopping after a step that ends the episode), ``body_states`` and
``extend_ground``. There is no substepping, so physics steps equal
simulation steps.

Every CHECK_INTERVAL steps, and at an early end, the bodies' state is checked
for instability and the world may extend its ground to where the robot can
get before the next check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

CHECK_INTERVAL = 25
# Upstream's success exit: a root beyond x = 100 ends the episode with a bonus.
EXIT_X = 100.0
# Runaway: farther than this from the origin (the terrain is 93 m long) ...
RUNAWAY_POSITION = 1e4
# ... or faster than this (joints turn at a few rad/s, bodies move at a few m/s).
RUNAWAY_SPEED = 1e3
RUNAWAY_ANGULAR_SPEED = 1e4
_LIMITS = np.array([RUNAWAY_POSITION, RUNAWAY_POSITION, RUNAWAY_SPEED, RUNAWAY_SPEED, RUNAWAY_ANGULAR_SPEED])


def ends_episode(x: float) -> bool:
    """Upstream's early ends: the root's x below 0 or beyond EXIT_X."""
    return x < 0.0 or x > EXIT_X


@dataclass(frozen=True)
class Rollout:
    """What happened: the study's fitness, steps taken, and why the simulation was unusable (if it was)."""

    fitness: float
    steps: int
    unstable: str | None


def instability(states: np.ndarray) -> str | None:
    """Why body states ``(n, 5)`` (x, y, vx, vy, w) are unusable, or None if they are fine.

    Unusable: any value NaN or infinite, a position beyond RUNAWAY_POSITION,
    a velocity component beyond RUNAWAY_SPEED or an angular velocity beyond
    RUNAWAY_ANGULAR_SPEED. The comparison fails for NaN, so one test covers all.
    """
    if (np.abs(states) < _LIMITS).all():
        return None
    if not np.isfinite(states).all():
        return "simulation produced NaN or infinite body state"
    module, column = np.argwhere(np.abs(states) >= _LIMITS)[0]
    quantity = ("x position", "y position", "x velocity", "y velocity", "angular velocity")[column]
    return f"runaway: module {module} {quantity} {states[module, column]:.3g} beyond {_LIMITS[column]:g}"


class EpisodeWorld(Protocol):
    """What an engine's world gives the episode loop."""

    def drive(self, targets: np.ndarray, gain: float) -> list[float]: ...

    def body_states(self) -> np.ndarray: ...

    def extend_ground(self, states: np.ndarray, steps: int) -> None: ...


def run_episode(world: EpisodeWorld, targets: np.ndarray, gain: float) -> Rollout:
    """Simulate up to ``len(targets)`` steps; ``targets[k, j]`` is joint j's target at step k.

    Fitness is upstream's (``REM2D_main.evaluate`` with ``Modular2D.step``'s
    reward, the root's x position): the root's x after the last step. The
    episode ends early when the root's x drops below 0 (reward -99; fitness
    stays the last positive x, 0 if there was none) or exceeds 100 (fitness x
    plus the share of the episode left, ``(length - k) / length``).
    """
    length = len(targets)
    fitness = 0.0
    for start in range(0, length, CHECK_INTERVAL):
        for k, x in enumerate(world.drive(targets[start : start + CHECK_INTERVAL], gain), start):
            if x < 0.0:
                return _checked(world, Rollout(fitness, k + 1, None))
            if x > EXIT_X:
                return _checked(world, Rollout(x + (length - k) / length, k + 1, None))
            if x > 0.0:
                fitness = x
        states = world.body_states()
        reason = instability(states)
        if reason is not None:
            return Rollout(math.nan, min(start + CHECK_INTERVAL, length), reason)
        world.extend_ground(states, CHECK_INTERVAL)
    return Rollout(fitness, length, None)


def _checked(world: EpisodeWorld, rollout: Rollout) -> Rollout:
    """``rollout``, unless the bodies' state at this early end is unusable."""
    reason = instability(world.body_states())
    return rollout if reason is None else Rollout(math.nan, rollout.steps, reason)
