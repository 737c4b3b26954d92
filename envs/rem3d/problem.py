"""gym-rem 3D (Nordmoen) as a coopt problem: modular cube-and-servo robots in pybullet.

Design: a direct tree encoding of ``rect`` and ``servo`` modules
(:mod:`.design`), varied by the study's add / remove / rotate mutation and
subtree crossover (:mod:`.variation`). Assembly (:mod:`.assembly`) leaves
out modules that overlap another module or the plane, and builds the rest
as one pybullet multibody (:mod:`.world`), on the flat plane or, with
``task``, on one of gym-rem's arenas (:mod:`.arena`).
Control: a sinusoid per servo, 4 parameters each, trained from scratch
(:mod:`.controller`).
Episode: ``length`` steps of 1/240 s; fitness is the study's, the root's XY
distance from the world origin after the last step minus after the first
(:mod:`.episode`). Episodes are deterministic: ``seed`` is accepted for the
contract but nothing in an episode is random.

The genome, not the assembled body, decides the controller's size and the
complexity, as in the study: one row of 4 parameters per genome servo
(:func:`~coopt.envs.rem3d.design.genome_servos`, modular_er/eval.py:196-226), a
pruned servo's row doing nothing. A genome without servos is not simulated,
costs 0 steps and scores 0 (eval.py:276-280); a genome with servos whose
body has none is simulated with no motors, every step charged
(eval.py:383-386 only skip an empty controller). Complexity is the genome's
servo count (the study's logged ``controller_size``), with the genome's
module count (its ``morphology_size``, eval.py:437-439) and the body's in
the detail.

Failure fitness is -1.0, below any progress a stable episode reaches in
practice (a root that starts at the origin cannot move more than a few cm
towards it), while the row's ``failed`` flag still tells the two apart.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Any

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from coopt.envs.base import Complexity, Design, EpisodeResult, ParametricProblem, redraw
from coopt.envs.module_tree import count_modules
from coopt.envs.params import Params
from coopt.envs.rem3d import design as encoding
from coopt.envs.rem3d.arena import STUDY_TASK, Task, missing_heightmap
from coopt.envs.rem3d.assembly import SERVO_LIMIT, Assembly, assemble
from coopt.envs.rem3d.controller import PARAMS_PER_JOINT, joint_targets, n_controller_params
from coopt.envs.rem3d.episode import run_episode
from coopt.envs.rem3d.gym_env import Rem3DEnv
from coopt.envs.rem3d.variation import crossover_designs, mutate_design
from coopt.envs.rem3d.world import DT, BulletWorld, Robot


class Rem3DParams(Params):
    """The task, and gym-rem 3D's mutation."""

    task: Task = Field(
        STUDY_TASK,
        description=(
            "gym-rem's 3D env (its registered id): the flat ModularLocomotion3D-v0, the study's, or an arena on a"
            " heightmap (docs/tasks.md); the robot, its spawn, motors and fitness are the same on every one"
        ),
    )

    @field_validator("task")
    @classmethod
    def _the_heightmap_is_here(cls, task: str) -> str:
        if reason := missing_heightmap(task):
            raise ValueError(reason)
        return task

    morph_mutation_prob: float = Field(
        0.1,
        ge=0,
        le=1,
        description="the study's probability that a mutation applies one structural operator; otherwise the child is a copy",
    )
    force_change: bool = Field(
        True,
        validate_default=True,  # checked against the rate above even when left out
        description=(
            "mutate() redraws until the child's assembled body differs from its parent's. With the study's rate 9"
            " children in 10 are copies, and operators that touch pruned modules, or turn a leaf cube, leave the"
            " body as it was; since every design is trained from scratch, such a child only re-trains its parent's"
            " body with another seed, and its new fitness replaces the old one in the next tournament. false gives"
            " the study's behaviour"
        ),
    )

    @field_validator("force_change")
    @classmethod
    def _a_child_can_change(cls, force_change: bool, info: ValidationInfo) -> bool:
        if force_change and info.data.get("morph_mutation_prob") == 0:
            raise ValueError("needs morph_mutation_prob above 0, otherwise no child ever changes")
        return force_change


class Rem3DProblem(ParametricProblem):
    """The gym-rem 3D problem on pybullet (DIRECT mode); its keyword parameters are :class:`Rem3DParams`."""

    name = "rem3d"
    default_quantity = 128
    default_length = 4800
    quantity_unit = "episodes"
    step_unit = "physics step (1/240 s)"
    failure_fitness = -1.0
    default_learner = "de"  # the study's code trained with nevergrad's TwoPointsDE (its text says CMA-ES)
    default_search = "tournament_ga"
    default_search_params = MappingProxyType(
        {"population": 100, "tournament_size": 2, "crossover_rate": 0.05, "select_initial": False}
    )

    Params = Rem3DParams
    params: Rem3DParams

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        self._world: BulletWorld | None = None  # connected on the first episode

    # -- design space -------------------------------------------------------

    def sample_design(self, rng: np.random.Generator) -> Design:
        return encoding.sample_design(rng)

    def mutate(self, design: Design, rng: np.random.Generator) -> Design:
        """A mutated copy; with ``force_change`` one whose body differs from the parent's.

        The redraws end: every body has a kept non-root module whose removal
        changes it, or is a lone root that gains a module at its front site.
        """
        self.validate(design)
        body = assemble(design).signature() if self.params.force_change else None
        return redraw(
            lambda: mutate_design(design, rng, self.params.morph_mutation_prob),
            lambda child: body is None or (child != design and assemble(child).signature() != body),
            "child whose body differs from its parent's",
        )

    def crossover(self, a: Design, b: Design, rng: np.random.Generator) -> Design:
        self.validate(a)
        self.validate(b)
        return crossover_designs(a, b, rng)

    def validate(self, design: Design) -> None:
        encoding.validate_design(design)

    def assemble(self, design: Design) -> Assembly:
        """The body the genome builds: kept modules and their links."""
        self.validate(design)
        return assemble(design)

    def complexity(self, design: Design) -> Complexity:
        """Servos in the genome (the study's controller_size), plus genome and body module counts."""
        assembly = self.assemble(design)
        return Complexity(
            value=assembly.controller_rows,
            detail={"nodes": count_modules(design), "modules": assembly.modules},
        )

    # -- parametric controller view -----------------------------------------

    def n_params(self, design: Design) -> int:
        self.validate(design)
        return n_controller_params(len(encoding.genome_servos(design)))

    def build_robot(self, design: Design) -> Robot:
        """Reset this problem's pybullet world and build the design's body in it (motors at 0)."""
        return self._build(self.assemble(design))

    def _build(self, assembly: Assembly) -> Robot:
        if self._world is None:
            self._world = BulletWorld()
        return self._world.build(assembly, self.params.task)

    def make_env(self, design: Design, length: int | None = None, **rendering: Any) -> Rem3DEnv:
        """A Gymnasium Env simulating ``design`` for ``length`` steps (default 4800), on its own pybullet client: :mod:`.gym_env`;
        ``rendering`` (``render_mode``, ``render_size``) as :class:`~coopt.envs.gym_view.DesignEnv` takes them."""
        return Rem3DEnv(self, design, self.default_length if length is None else length, **rendering)

    def controller_targets(self, design: Design, params: np.ndarray, length: int) -> np.ndarray:
        """Every assembled servo's target at every step, ``(length, servos)``: what :meth:`episode`
        drives and the Gymnasium view's actions, servo for servo."""
        return self._targets(self.assemble(design), params, length)

    def _targets(self, assembly: Assembly, params: np.ndarray, length: int) -> np.ndarray:
        if isinstance(length, bool) or not isinstance(length, (int, np.integer)):
            raise TypeError(f"length must be an int, got {length!r}")
        if length < 1:
            raise ValueError(f"length must be >= 1, got {length}")
        params = np.asarray(params, dtype=float)
        expected = n_controller_params(assembly.controller_rows)
        if params.shape != (expected,):
            raise ValueError(f"params must have shape ({expected},) for this design, got {params.shape}")
        if not np.all((params >= 0.0) & (params <= 1.0)):
            raise ValueError("params must lie in [0, 1]")
        rows = params.reshape(assembly.controller_rows, PARAMS_PER_JOINT)[list(assembly.rows)]
        return joint_targets(rows.ravel(), len(assembly.rows), length, DT, SERVO_LIMIT)

    def episode(self, design: Design, params: np.ndarray, length: int, seed: int) -> EpisodeResult:
        """Simulate ``length`` steps; ``seed`` is unused (the episode is deterministic)."""
        assembly = self.assemble(design)
        targets = self._targets(assembly, params, length)
        if assembly.controller_rows == 0:
            return EpisodeResult(0.0, 0, 0)
        rollout = run_episode(self._build(assembly), targets)
        if rollout.unstable is not None:
            return EpisodeResult(
                self.failure_fitness, rollout.steps, rollout.steps, failed=True, reason=rollout.unstable
            )
        return EpisodeResult(rollout.progress, rollout.steps, rollout.steps)
