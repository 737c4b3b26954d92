"""A planar walker in pymunk: a template for bringing your own problem to coopt.

Copy this file, change the body and the episode, keep the contract
(``envs/base.py``): coopt's strategies, searches, learners, ledger, Ray
workers and report then work on it unchanged. Name it in a spec as
``problem: planar_walker:PlanarWalker`` (this file importable: run from its
folder or put it on PYTHONPATH), or install this folder (``pip install
examples/custom_problem``), whose ``pyproject.toml`` registers the entry point
``planar_walker`` in the group ``coopt.problems``, and write ``problem: planar_walker``.

Design: a rigid torso (a box of ``torso`` m, 0.1 m high) with one to four
legs, each hung at ``at`` (a fraction of the torso's length, -0.5 to 0.5 from
its centre) by a hip, with a thigh and a shin (capsules of the given lengths)
joined by a knee. A design is plain JSON::

    {"torso": 0.8, "legs": [{"at": -0.3, "thigh": 0.3, "shin": 0.25}, {"at": 0.3, ...}]}

Control: an open-loop sinusoid per joint (hips and knees), one shared
frequency: ``1 + 3 x joints`` numbers in [0, 1], scaled to a frequency of
0.5..3 Hz and per joint an amplitude of 0..1 rad, a phase of 0..2 pi and an
offset of -0.5..0.5 rad. It is the view CMA-ES and DE train through
(:class:`coopt.envs.base.ParametricProblem`), so ``learner: cmaes`` or ``de`` works as is.

Episode: ``length`` steps of 1/60 s on flat ground (friction 1, gravity
-9.81); every motor turns at ``GAIN x (target - angle)`` with its torque
capped at ``MAX_TORQUE``; robot parts never collide with each other. Fitness
is how far the torso's centre moved along x. Episodes are deterministic
(a fresh pymunk Space each time), so ``seed`` is unused. One step is one
physics step. A simulation that blows up (NaN, or the torso 1 km away)
scores ``failure_fitness`` = -10 and is flagged.

Complexity: the number of joints (two per leg), the legs in the detail.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pymunk
from pydantic import Field

from coopt.envs.base import Complexity, Design, EpisodeResult, InvalidDesign, ParametricProblem
from coopt.envs.params import Params

TORSO_RANGE = (0.4, 1.2)  # m
SEGMENT_RANGE = (0.15, 0.5)  # m, thigh and shin
AT_RANGE = (-0.5, 0.5)  # fraction of the torso's length from its centre
MAX_LEGS = 4
TORSO_HEIGHT, LEG_RADIUS = 0.1, 0.03
DENSITY, FRICTION, GRAVITY = 10.0, 1.0, -9.81
DT = 1 / 60
GAIN, MAX_TORQUE = 8.0, 5.0
FREQUENCY_RANGE = (0.5, 3.0)  # Hz
AMPLITUDE, OFFSET = 1.0, 0.5  # rad
JOINT_LIMIT = math.pi / 2
RUNAWAY = 1e3  # m
ROBOT = pymunk.ShapeFilter(group=1)  # shapes of one group never collide with each other


class PlanarWalkerParams(Params):
    """The walker's mutation: a spec's problem_params, checked and documented by this model."""

    mutation_sigma: float = Field(0.05, gt=0, description="std of a mutation's change to lengths and positions, m")
    leg_change_prob: float = Field(0.2, ge=0, le=1, description="the chance a mutation adds or removes a leg")


class PlanarWalker(ParametricProblem):
    """Torso and legs in pymunk; its keyword parameters are :class:`PlanarWalkerParams`."""

    name = "planar_walker"
    default_quantity = 32  # CMA-ES episodes per design
    default_length = 300  # steps per episode: 5 s
    quantity_unit = "episodes"
    step_unit = "physics step (1/60 s)"
    failure_fitness = -10.0
    default_learner = "cmaes"
    default_search = "tournament_ga"
    default_search_params = {"population": 20, "tournament_size": 3}

    Params = PlanarWalkerParams
    params: PlanarWalkerParams

    # -- design space -------------------------------------------------------

    def sample_design(self, rng: np.random.Generator) -> Design:
        legs = int(rng.integers(1, MAX_LEGS + 1))
        return {"torso": _uniform(rng, TORSO_RANGE), "legs": [_sample_leg(rng) for _ in range(legs)]}

    def mutate(self, design: Design, rng: np.random.Generator) -> Design:
        self.validate(design)
        sigma = self.params.mutation_sigma
        legs = [
            {
                "at": _clip(leg["at"] + rng.normal(0, sigma), AT_RANGE),
                "thigh": _clip(leg["thigh"] + rng.normal(0, sigma), SEGMENT_RANGE),
                "shin": _clip(leg["shin"] + rng.normal(0, sigma), SEGMENT_RANGE),
            }
            for leg in design["legs"]
        ]
        if rng.random() < self.params.leg_change_prob:
            if len(legs) < MAX_LEGS and (len(legs) == 1 or rng.random() < 0.5):
                legs.append(_sample_leg(rng))
            else:
                legs.pop(int(rng.integers(len(legs))))
        return {"torso": _clip(design["torso"] + rng.normal(0, sigma), TORSO_RANGE), "legs": legs}

    def validate(self, design: Design) -> None:
        if not isinstance(design, dict) or set(design) != {"torso", "legs"}:
            raise InvalidDesign('design: must be {"torso": length, "legs": [...]}')
        _check_number("torso", design["torso"], TORSO_RANGE)
        legs = design["legs"]
        if not isinstance(legs, list) or not 1 <= len(legs) <= MAX_LEGS:
            raise InvalidDesign(f"legs: must be a list of 1 to {MAX_LEGS} legs")
        for i, leg in enumerate(legs):
            if not isinstance(leg, dict) or set(leg) != {"at", "thigh", "shin"}:
                raise InvalidDesign(f'legs.{i}: must be {{"at", "thigh", "shin"}}')
            _check_number(f"legs.{i}.at", leg["at"], AT_RANGE)
            _check_number(f"legs.{i}.thigh", leg["thigh"], SEGMENT_RANGE)
            _check_number(f"legs.{i}.shin", leg["shin"], SEGMENT_RANGE)

    def complexity(self, design: Design) -> Complexity:
        self.validate(design)
        legs = len(design["legs"])
        return Complexity(value=2 * legs, detail={"legs": legs})

    # -- parametric controller view -----------------------------------------

    def n_params(self, design: Design) -> int:
        self.validate(design)
        return 1 + 3 * 2 * len(design["legs"])

    def episode(self, design: Design, params: np.ndarray, length: int, seed: int) -> EpisodeResult:
        """Simulate ``length`` steps of ``design`` under the sinusoids ``params``; ``seed`` is unused."""
        params = np.asarray(params, dtype=float)
        if params.shape != (self.n_params(design),) or not np.all((params >= 0) & (params <= 1)):
            raise ValueError(f"params must be {self.n_params(design)} numbers in [0, 1]")
        space, torso, motors = _build(design)
        frequency = FREQUENCY_RANGE[0] + params[0] * (FREQUENCY_RANGE[1] - FREQUENCY_RANGE[0])
        amplitude, phase, offset = params[1:].reshape(-1, 3).T * [[AMPLITUDE], [2 * math.pi], [2 * OFFSET]]
        offset = offset - OFFSET
        start = torso.position.x
        for k in range(length):
            targets = amplitude * np.sin(2 * math.pi * frequency * k * DT + phase) + offset
            for (motor, parent, child), target in zip(motors, targets.tolist()):
                # pymunk's motor rate is parent minus child angular velocity: turn towards the target
                motor.rate = GAIN * ((child.angle - parent.angle) - target)
            space.step(DT)
            x = torso.position.x
            if not abs(x - start) < RUNAWAY:  # also catches NaN
                return EpisodeResult(self.failure_fitness, k + 1, k + 1, failed=True, reason=f"torso x {x} ran away")
        return EpisodeResult(float(torso.position.x - start), length, length)


def _build(
    design: Design,
) -> tuple[pymunk.Space, pymunk.Body, list[tuple[pymunk.SimpleMotor, pymunk.Body, pymunk.Body]]]:
    """A fresh space: the ground and the robot standing on its legs, every motor with its two bodies."""
    space = pymunk.Space()
    space.gravity = (0.0, GRAVITY)
    ground = pymunk.Segment(space.static_body, (-100.0, 0.0), (100.0, 0.0), 0.0)
    ground.friction = FRICTION
    space.add(ground)
    height = max(leg["thigh"] + leg["shin"] for leg in design["legs"]) + LEG_RADIUS + TORSO_HEIGHT / 2
    torso = pymunk.Body()
    torso.position = (0.0, height)
    box = pymunk.Poly.create_box(torso, (design["torso"], TORSO_HEIGHT))
    space.add(torso, _robot_shape(box))
    motors = []
    for leg in design["legs"]:
        hip = (leg["at"] * design["torso"], height)
        thigh = _segment(space, hip, leg["thigh"])
        knee = (hip[0], hip[1] - leg["thigh"])
        shin = _segment(space, knee, leg["shin"])
        for parent, child, anchor in ((torso, thigh, hip), (thigh, shin, knee)):
            motor = pymunk.SimpleMotor(parent, child, 0.0)
            motor.max_force = MAX_TORQUE
            space.add(
                pymunk.PivotJoint(parent, child, anchor),
                pymunk.RotaryLimitJoint(parent, child, -JOINT_LIMIT, JOINT_LIMIT),
                motor,
            )
            motors.append((motor, parent, child))
    return space, torso, motors


def _segment(space: pymunk.Space, top: tuple[float, float], length: float) -> pymunk.Body:
    """A capsule hanging straight down from ``top``."""
    body = pymunk.Body()
    body.position = (top[0], top[1] - length / 2)
    capsule = pymunk.Segment(body, (0.0, length / 2), (0.0, -length / 2), LEG_RADIUS)
    capsule.friction = FRICTION
    space.add(body, _robot_shape(capsule))
    return body


def _robot_shape(shape: pymunk.Shape) -> pymunk.Shape:
    shape.density = DENSITY
    shape.filter = ROBOT
    return shape


def _sample_leg(rng: np.random.Generator) -> dict[str, float]:
    return {"at": _uniform(rng, AT_RANGE), "thigh": _uniform(rng, SEGMENT_RANGE), "shin": _uniform(rng, SEGMENT_RANGE)}


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(*bounds))  # a Python float: designs travel as JSON


def _clip(value: float, bounds: tuple[float, float]) -> float:
    return float(min(max(value, bounds[0]), bounds[1]))


def _check_number(field: str, value: Any, bounds: tuple[float, float]) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not bounds[0] <= value <= bounds[1]:
        raise InvalidDesign(f"{field}: must be a number in [{bounds[0]}, {bounds[1]}], got {value!r}")
