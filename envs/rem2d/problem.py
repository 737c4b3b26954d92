"""gym-rem 2D (Veenstra et al.) as a coopt problem: modular 2D robots on rough terrain.

Design: a direct tree encoding of rectangles and circles (:mod:`.design`).
Control: per-joint open-loop sinusoids optimised from scratch (:mod:`.controller`).
Episode: ``length`` steps of 1/50 s on the fixed rough terrain; fitness is the
x distance the root module travels. Episodes are deterministic: ``seed`` is
accepted for the contract but nothing in an episode is random, so the same
design, parameters, length and problem parameters give bit-identical results
in any process.

The terrain spans x in [0, 92.9] without walls. A robot can tumble off its
left end (5 m behind the spawn point) and fall; upstream ends such an episode
with its game-over reward, here the fall simply counts as distance (about
-5 to -20 m). Upstream's "wall of death" is not reproduced either.

Failure fitness is -100.0, upstream's game-over reward: below anything a real
episode gives (random gaits move a few metres), so an exploding design never
looks good to a learner or the design search, while the row's ``failed`` flag
still tells it apart from a bad walker.
"""

from __future__ import annotations

import numpy as np

from envs.base import Complexity, Design, EpisodeResult, ParametricProblem
from envs.rem2d import design as encoding
from envs.rem2d.controller import MAX_CONTROLLED_JOINTS, joint_targets, n_controller_params
from envs.rem2d.episode import run_episode
from envs.rem2d.terrain import make_terrain
from envs.rem2d.world import JOINT_LIMIT, MAX_MOTOR_TORQUE, World, build_world

DEFAULT_SOLVER_ITERATIONS = 30
MOTOR_GAIN = 1.9


class Rem2DProblem(ParametricProblem):
    """The gym-rem 2D problem on pymunk.

    Keyword parameters (all optional):

    - ``solver_iterations`` (30): pymunk solver iterations per step. Upstream
      runs Box2D with 180 velocity and 60 position iterations; pymunk has one
      count for both. Measured on random 3-40 module robots under random
      sinusoids, joints overshoot their +-pi/2 limits by up to 0.42 rad at 10
      iterations, 0.24 at 20 and 0.11 at 30, where it stops improving (0.12 at
      60, 0.16 at 180); pivots drift about 2 mm on average at any setting and
      no episode blew up. Gaits optimised by CMA-ES (200 episodes, 16 random
      designs) at 30 iterations keep 60% of their distance when replayed at
      180, and gaits optimised at 180 keep 58% at 30: the loss is symmetric -
      contact-rich gaits are chaotic and any solver change moves them - not a
      low-iteration exploit. 30 iterations cost about twice 10 and are about
      4.5 times cheaper than 180.
    - ``terrain_seed`` (0): seed of the fixed rough terrain.
    - ``force_change`` (True): mutate() redraws the upstream mutation until
      the child differs from its parent. With upstream's rates most single
      draws return the parent unchanged, and since every design is trained
      from scratch, an unchanged child would only spend budget re-evaluating
      its parent. False gives upstream's behaviour.
    - ``param_mutation_prob`` (0.01), ``morph_mutation_prob`` (0.01),
      ``mutation_sigma`` (0.1, as a fraction of each size's range): the
      upstream mutation rates.
    - ``motor_gain`` (1.9) and ``max_motor_torque`` (50): upstream's
      proportional motor law and torque cap.
    """

    name = "rem2d"
    default_quantity = 64
    default_length = 424
    quantity_unit = "episodes"
    step_unit = "simulation step (1/50 s)"
    failure_fitness = -100.0

    def __init__(
        self,
        *,
        solver_iterations: int = DEFAULT_SOLVER_ITERATIONS,
        terrain_seed: int = 0,
        force_change: bool = True,
        param_mutation_prob: float = 0.01,
        morph_mutation_prob: float = 0.01,
        mutation_sigma: float = 0.1,
        motor_gain: float = MOTOR_GAIN,
        max_motor_torque: float = MAX_MOTOR_TORQUE,
    ) -> None:
        _require_int("solver_iterations", solver_iterations, minimum=1)
        _require_int("terrain_seed", terrain_seed, minimum=0)
        if not isinstance(force_change, bool):
            raise TypeError(f"force_change must be a bool, got {force_change!r}")
        for name, value in (("param_mutation_prob", param_mutation_prob), ("morph_mutation_prob", morph_mutation_prob)):
            if not _is_number(value) or not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")
        for name, value in (
            ("mutation_sigma", mutation_sigma),
            ("motor_gain", motor_gain),
            ("max_motor_torque", max_motor_torque),
        ):
            if not _is_number(value) or not value > 0.0:
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if force_change and param_mutation_prob == 0.0 and morph_mutation_prob == 0.0:
            raise ValueError(
                "force_change needs param_mutation_prob or morph_mutation_prob above 0, "
                "otherwise no child ever differs from its parent"
            )
        self.solver_iterations = solver_iterations
        self.terrain_seed = terrain_seed
        self.force_change = force_change
        self.rates = encoding.MutationRates(param_mutation_prob, morph_mutation_prob, mutation_sigma)
        self.motor_gain = float(motor_gain)
        self.max_motor_torque = float(max_motor_torque)
        self.terrain = make_terrain(terrain_seed)

    # -- design space -------------------------------------------------------

    def sample_design(self, rng: np.random.Generator) -> Design:
        return encoding.sample_design(rng)

    def mutate(self, design: Design, rng: np.random.Generator) -> Design:
        self.validate(design)
        child = encoding.mutate_design(design, rng, self.rates)
        while self.force_change and child == design:
            child = encoding.mutate_design(design, rng, self.rates)
        return child

    def validate(self, design: Design) -> None:
        encoding.validate_design(design)

    def complexity(self, design: Design) -> Complexity:
        """Controlled joints (the study's controller size), plus module and joint counts."""
        self.validate(design)
        modules = encoding.count_modules(design)
        joints = modules - 1
        return Complexity(value=min(MAX_CONTROLLED_JOINTS, joints), detail={"modules": modules, "joints": joints})

    # -- parametric controller view -----------------------------------------

    def n_params(self, design: Design) -> int:
        self.validate(design)
        return n_controller_params(encoding.count_modules(design) - 1)

    def build_world(self, design: Design) -> World:
        """The episode's world with the robot assembled and motors at rest (no controller)."""
        self.validate(design)
        return build_world(design, self.terrain, self.solver_iterations, self.max_motor_torque)

    def episode(self, design: Design, params: np.ndarray, length: int, seed: int) -> EpisodeResult:
        """Simulate ``length`` steps; ``seed`` is unused (the episode is deterministic)."""
        _require_int("length", length, minimum=1)
        world = self.build_world(design)
        params = np.asarray(params, dtype=float)
        expected = n_controller_params(len(world.motors))
        if params.shape != (expected,):
            raise ValueError(f"params must have shape ({expected},) for this design, got {params.shape}")
        if not np.all((params >= 0.0) & (params <= 1.0)):
            raise ValueError("params must lie in [0, 1]")
        targets = joint_targets(params, world.rest_angles, length, JOINT_LIMIT)
        rollout = run_episode(world, targets, self.motor_gain)
        if rollout.unstable is not None:
            return EpisodeResult(
                self.failure_fitness, rollout.steps, rollout.steps, failed=True, reason=rollout.unstable
            )
        return EpisodeResult(rollout.distance, rollout.steps, rollout.steps)


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _require_int(name: str, value: object, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
