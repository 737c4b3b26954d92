"""gym-rem 2D (Veenstra et al.) as a coopt problem: modular 2D robots on rough terrain.

Design: the study's direct tree encoding of rectangles and circles, with each
module's own sinusoid genes (:mod:`.design`). Control: 32 CMA-ES numbers for
the first 8 modules in visit order, the design's genes for the rest
(:mod:`.controller`). Episode: ``length`` steps of 1/50 s on the fixed rough
terrain (terrain seed 4 by default, upstream's own); fitness is upstream's,
the root module's x position at the end (it spawns at x = 5), with upstream's
early ends (:func:`.episode.run_episode`). Episodes are deterministic:
``seed`` is accepted for the contract but nothing in an episode is random, so
the same design, parameters, length and problem parameters give bit-identical
results in any process.

Steps: an episode of ``length`` is charged ``length + 1`` steps, as the
study's accounting did: upstream's ``evaluate`` takes ``length + 1`` env steps
and charges them all (``REM2D_main.py:503-513``), but the last one only ends
the episode (the wall of death fires when ``current_steps`` reaches
``length``; its reward is discarded), so the fitness is that of ``length``
simulated steps, which are its physics steps. An episode that ends early at
step k is charged the k steps it took, as upstream's loop breaks after
charging them.

Failure fitness is -100.0 for a simulation that blows up (NaN, runaway
bodies), below anything upstream's reward gives (>= 0), so an exploding design
never looks good to a learner or the design search, while the row's
``failed`` flag still tells it apart from a bad walker. (Box2D's NaN would
leave upstream's fitness at the last finite x.)
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Any, Literal, get_args

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from coopt.envs.base import Complexity, Design, EpisodeResult, ParametricProblem, redraw
from coopt.envs.params import Params
from coopt.envs.rem2d import design as encoding
from coopt.envs.rem2d.box2d_world import Box2DWorld, build_box2d_world
from coopt.envs.rem2d.controller import CMAES_MODULES, N_PARAMS, joint_targets, waves
from coopt.envs.rem2d.episode import run_episode
from coopt.envs.rem2d.geometry import layout
from coopt.envs.rem2d.gym_env import Rem2DEnv
from coopt.envs.rem2d.terrain import make_terrain
from coopt.envs.rem2d.world import MAX_MOTOR_TORQUE, World, build_world

Engine = Literal["box2d", "pymunk"]
ENGINES: tuple[str, ...] = get_args(Engine)
MOTOR_GAIN = 1.9
# REM2D_main.evaluate calls env.seed(4) before every episode.
STUDY_TERRAIN_SEED = 4


class Rem2DParams(Params):
    """gym-rem 2D's physics engine, terrain, mutation and motors."""

    engine: Engine = Field(
        "box2d",
        description=(
            '"box2d" builds and steps the world as the study\'s gym_rem2D does, with the same pybox2d 2.3.10, so an'
            ' episode reproduces the study\'s fitness; "pymunk" is an approximation of it, about 4 times faster. Over'
            " 120 designs (random and CMA-ES-trained controllers, 424 steps; benchmarks/rem2d_reference.py) box2d"
            " gives the study's env's fitness bit for bit, pymunk a Spearman of 0.83 at 30 iterations"
        ),
    )
    solver_iterations: int = Field(
        30,
        ge=1,
        description=(
            "pymunk only: solver iterations per step. Upstream runs Box2D with 180 velocity and 60 position"
            " iterations; pymunk has one count for both. Spearman against the study's env: 0.77 at 10, 0.83 at 30,"
            " 0.88 at 180, which costs 3 times as much as 30"
        ),
    )
    terrain_seed: int = Field(
        STUDY_TERRAIN_SEED,
        ge=0,
        description="seed of the fixed rough terrain; 4 is upstream's (env.seed(4)), through gym's seeding",
    )
    hardcore: bool = Field(
        False,
        description=(
            "upstream's Modular2DEnv.hardcore, its generator's other option (BipedalWalkerHardcore's obstacles):"
            " stumps, pits and stairs along the rough ground, drawn from the same seed; the study's is false"
        ),
    )
    param_mutation_prob: float = Field(
        0.01, ge=0, le=1, description="upstream's mutation_prob: the chance of mutating each sinusoid gene"
    )
    morph_mutation_prob: float = Field(
        0.01, ge=0, le=1, description="upstream's morphmutation_prob: the chance for structure and body genes"
    )
    mutation_sigma: float = Field(0.1, gt=0, description="upstream's mutation_sigma (absolute)")
    motor_gain: float = Field(MOTOR_GAIN, gt=0, description="upstream's proportional motor law's gain")
    max_motor_torque: float = Field(MAX_MOTOR_TORQUE, gt=0, description="upstream's torque cap")
    force_change: bool = Field(
        True,
        validate_default=True,  # checked against the rates above even when left out
        description=(
            "mutate() redraws the upstream mutation until the child differs from its parent. With upstream's rates"
            " most single draws return the parent unchanged, and since every design is trained from scratch, an"
            " unchanged child would only spend budget re-evaluating its parent. false gives upstream's behaviour"
        ),
    )

    @field_validator("force_change")
    @classmethod
    def _a_child_can_change(cls, force_change: bool, info: ValidationInfo) -> bool:
        if force_change and info.data.get("param_mutation_prob") == 0 and info.data.get("morph_mutation_prob") == 0:
            raise ValueError(
                "needs param_mutation_prob or morph_mutation_prob above 0, otherwise no child ever differs from its parent"
            )
        return force_change


class Rem2DProblem(ParametricProblem):
    """The gym-rem 2D problem, on the study's Box2D (:mod:`.box2d_world`) or on pymunk (:mod:`.world`);
    its keyword parameters are :class:`Rem2DParams`."""

    name = "rem2d"
    default_quantity = 64
    default_length = 424
    quantity_unit = "episodes"
    step_unit = "simulation step (1/50 s)"
    failure_fitness = -100.0
    default_learner = "cmaes"
    default_search = "tournament_ga"
    default_search_params = MappingProxyType({"population": 100, "tournament_size": 4})

    Params = Rem2DParams
    params: Rem2DParams

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        self.rates = encoding.MutationRates(
            self.params.param_mutation_prob, self.params.morph_mutation_prob, self.params.mutation_sigma
        )
        self.terrain = make_terrain(self.params.terrain_seed, self.params.hardcore)

    # -- design space -------------------------------------------------------

    def sample_design(self, rng: np.random.Generator) -> Design:
        return encoding.sample_design(rng)

    def mutate(self, design: Design, rng: np.random.Generator) -> Design:
        self.validate(design)
        return redraw(
            lambda: encoding.mutate_design(design, rng, self.rates),
            lambda child: not self.params.force_change or child != design,
            "child that differs from its parent",
        )

    def validate(self, design: Design) -> None:
        encoding.validate_design(design)

    def complexity(self, design: Design) -> Complexity:
        """Module count (upstream's ``morphology_size``, ``genome.n_modules``), plus built modules and joints.

        Upstream's ``controller_size`` is ``len(moduleList)``, 8 for every design.
        """
        self.validate(design)
        modules = encoding.count_modules(design)
        built = sum(placement.expressed for placement in layout(design))
        return Complexity(
            value=modules,
            detail={"modules": modules, "built_modules": built, "joints": built - 1, "controller_size": CMAES_MODULES},
        )

    # -- parametric controller view -----------------------------------------

    def n_params(self, design: Design) -> int:
        """Always 32, as upstream's CMA-ES (4 numbers x the 8 prototype modules)."""
        self.validate(design)
        return N_PARAMS

    def build_world(self, design: Design) -> Box2DWorld | World:
        """The episode's world (of the problem's engine) with the robot assembled and motors at rest."""
        self.validate(design)
        if self.params.engine == "box2d":
            return build_box2d_world(design, self.terrain, self.params.max_motor_torque)
        return build_world(design, self.terrain, self.params.solver_iterations, self.params.max_motor_torque)

    def episode(self, design: Design, params: np.ndarray, length: int, seed: int) -> EpisodeResult:
        """Simulate ``length`` steps; ``seed`` is unused (the episode is deterministic)."""
        _require_int("length", length, minimum=1)
        world = self.build_world(design)
        rollout = run_episode(world, self._targets(design, params, world.joint_modules, length), self.params.motor_gain)
        if rollout.unstable is not None:
            return EpisodeResult(
                self.failure_fitness, rollout.steps, rollout.steps, failed=True, reason=rollout.unstable
            )
        charged = rollout.steps + 1 if rollout.steps == length else rollout.steps
        return EpisodeResult(rollout.fitness, charged, rollout.steps)

    def controller_targets(self, design: Design, params: np.ndarray, length: int) -> np.ndarray:
        """Every built joint's target at every step, ``(length, joints)``: what :meth:`episode` drives
        and the Gymnasium view's actions, joint for joint."""
        _require_int("length", length, minimum=1)
        return self._targets(design, params, self.build_world(design).joint_modules, length)

    def _targets(self, design: Design, params: np.ndarray, joint_modules: list[int], length: int) -> np.ndarray:
        params = np.asarray(params, dtype=float)
        if params.shape != (N_PARAMS,):
            raise ValueError(f"params must have shape ({N_PARAMS},), got {params.shape}")
        if not np.all((params >= 0.0) & (params <= 1.0)):
            raise ValueError("params must lie in [0, 1]")
        modules = [visit.module for visit in encoding.iter_modules(design)]
        return joint_targets(waves(params, modules, joint_modules), length)

    # -- Gymnasium view ------------------------------------------------------

    def make_env(self, design: Design, length: int | None = None, **rendering: Any) -> Rem2DEnv:
        """A Gymnasium Env simulating ``design`` for ``length`` steps (default 424): :mod:`.gym_env`;
        ``rendering`` (``render_mode``, ``render_size``) as :class:`~coopt.envs.gym_view.DesignEnv` takes them."""
        return Rem2DEnv(self, design, self.default_length if length is None else length, **rendering)

    def episode_charge(self, length: int) -> int:
        """The study's ``length + 1`` env steps per whole episode (see the module docstring)."""
        return length + 1


def _require_int(name: str, value: object, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
