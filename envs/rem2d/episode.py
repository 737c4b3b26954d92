"""One rem2d episode: step the world under precomputed joint targets, score it as the study does.

The loop holds only physics and control. Per step, every joint motor gets
``rate = gain * (joint angle - target)`` (pymunk's sign for upstream's
``motorSpeed = 1.9 * (target - angle)``) and the space steps once at 1/50 s;
there is no substepping, so physics steps equal simulation steps.

For speed the loop calls the Chipmunk functions pymunk wraps
(``pymunk._chipmunk_cffi.lib``) instead of pymunk's properties and
``Space.step``: the values are the same, the per-call cost is 2-3 times lower,
and at 30 solver iterations an 8-module step takes only about 8 us, so Python
overhead decides the throughput. ``Space.step``'s own bookkeeping (deferred
adds and removes, post-step callbacks) is not used by an episode.

Every CHECK_INTERVAL steps, and after the last step, the bodies' state is
checked for instability and the ground is extended to where the robot can get
before the next check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymunk._chipmunk_cffi import lib

from envs.rem2d.world import DT, GROUND_MARGIN, World

CHECK_INTERVAL = 25
# Upstream's success exit: a root beyond x = 100 ends the episode with a bonus.
EXIT_X = 100.0
# Runaway: farther than this from the origin (the terrain is 93 m long) ...
RUNAWAY_POSITION = 1e4
# ... or faster than this (joints turn at a few rad/s, bodies move at a few m/s).
RUNAWAY_SPEED = 1e3
RUNAWAY_ANGULAR_SPEED = 1e4
_LIMITS = np.array([RUNAWAY_POSITION, RUNAWAY_POSITION, RUNAWAY_SPEED, RUNAWAY_SPEED, RUNAWAY_ANGULAR_SPEED])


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


def run_episode(world: World, targets: np.ndarray, gain: float) -> Rollout:
    """Simulate up to ``len(targets)`` steps; ``targets[k, j]`` is joint j's target at step k.

    Fitness is upstream's (``REM2D_main.evaluate`` with ``Modular2D.step``'s
    reward, the root's x position): the root's x after the last step. The
    episode ends early when the root's x drops below 0 (reward -99; fitness
    stays the last positive x, 0 if there was none) or exceeds 100 (fitness x
    plus the share of the episode left, ``(length - k) / length``).
    """
    step, space = lib.cpSpaceStep, world.space._space
    get_angle, set_rate, get_position = lib.cpBodyGetAngle, lib.cpSimpleMotorSetRate, lib.cpBodyGetPosition
    bodies = [body._body for body in world.bodies]
    root = bodies[0]
    joints = [(motor._constraint, parent, j + 1) for j, (motor, parent) in enumerate(zip(world.motors, world.parents))]
    rows = targets.tolist()
    length = len(rows)
    fitness = 0.0
    for start in range(0, length, CHECK_INTERVAL):
        for k, row in enumerate(rows[start : start + CHECK_INTERVAL], start):
            angles = list(map(get_angle, bodies))
            for (motor, parent, child), target in zip(joints, row):
                set_rate(motor, gain * (angles[child] - angles[parent] - target))
            step(space, DT)
            x = get_position(root).x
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
        reach = GROUND_MARGIN + 2 * CHECK_INTERVAL * DT * float(np.abs(states[:, 2]).max())
        world.ground.cover(float(states[:, 0].min()) - reach, float(states[:, 0].max()) + reach)
    return Rollout(fitness, length, None)


def _checked(world: World, rollout: Rollout) -> Rollout:
    """``rollout``, unless the bodies' state at this early end is unusable."""
    reason = instability(world.body_states())
    return rollout if reason is None else Rollout(math.nan, rollout.steps, reason)
