"""RoboGrammar (Zhao et al., 2020) as a coopt problem: graph-grammar robots, controlled by MPPI.

Design: a rule sequence of the shipped grammar (``grammar_apr30.dot``), each
rule applied at its first match from the one-node start graph. Its JSON form
is ``{"rules": [...], "graph": {...}}``: the sequence is what defines the
robot; the derived graph is carried along for whoever reads the design and
is checked against a fresh derivation. ``{"rules": [...]}`` alone is a valid
design too. A design must derive a complete robot in at most ``max_rules``
rules and must not self-collide at rest.

Control: model-predictive (``workers/learners/mppi.py``); a design offers
that learner the view :meth:`RoboGrammarProblem.rollout_model`.

Units. quantity = MPPI samples per control step (64), length = control steps
(128); a control step holds one joint target for ``substeps`` (16) physics
steps of 1/240 s. One step of the ledger is one sample for one control step,
the study's unit (8,192 per design at full budget); the 16-step planning
horizon and the substeps are not counted there but are in ``physics_steps``.

Failure fitness is -10.0: the objective is about 4 for a robot standing still
(2 for facing forward + 2 for being upright + 2 x forward speed), can go down
to about -4 for a robot flipped backwards, and results above +10 are taken as
simulation instability, so -10 is below anything a real trajectory scores.
By default a result above the bound scores it too; the study kept such a
result as the design's fitness (``above_bound="keep"``).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from functools import lru_cache
from typing import Any, Literal

import mujoco
import numpy as np
from mujoco import rollout
from pydantic import Field

from coopt.envs.base import Complexity, Design, EpisodeResult, InvalidDesign, Problem
from coopt.envs.params import Params
from coopt.envs.robogrammar.grammar import Derivation, DerivationError, shipped_grammar
from coopt.envs.robogrammar.graph import GrammarError, Signature
from coopt.envs.robogrammar.gym_env import RoboGrammarEnv
from coopt.envs.robogrammar.robot import Robot, build_robot, describe_collisions
from coopt.envs.robogrammar.simulation import RolloutModel, build_model, initial_state
from coopt.envs.robogrammar.tasks import BUILDERS, DEFAULT_TASK, task

DESIGN_KEYS = {"rules", "graph"}
# The shortest rule sequence of grammar_apr30.dot that derives a complete, valid robot (make_robot,
# make_body_without_legs, end_tail, end_head; found breadth-first in tests/test_robogrammar.py):
# with fewer, no design exists and a search could only fail.
MIN_RULES = 4


TaskName = Literal[tuple(BUILDERS)]  # upstream's task class names (examples/design_search/tasks.py)


class RoboGrammarParams(Params):
    """RoboGrammar's task, derivations, simulation and instability bound."""

    task: TaskName = Field(
        DEFAULT_TASK,
        description=(
            "the terrain and objective, by RoboGrammar's task class name (examples/design_search/tasks.py);"
            " the study's is FlatTerrainTask"
        ),
    )
    max_rules: int = Field(
        40,
        ge=MIN_RULES,
        description=(
            "longest rule sequence, the study's MCTS depth; the shipped grammar's shortest complete robot takes"
            f" {MIN_RULES} rules"
        ),
    )
    substeps: int = Field(16, ge=1, description="physics steps per control step")
    result_bound: float = Field(
        10.0,
        description=(
            "results above it are taken as simulation instability: flagged, and a design search retries the design"
            " (the study: design_search.py get_result, result > task.result_bound)"
        ),
    )
    above_bound: Literal["penalty", "keep"] = Field(
        "penalty",
        description=(
            'what such a result scores. "penalty": failure_fitness, so it never becomes the best design. "keep":'
            " its own value, as in the study, where simulate logs the result (it may become the best and be"
            " retrained) before get_result rejects it for the search"
        ),
    )
    sample_tries: int = Field(
        1000, ge=1, description="random derivations tried by sample_design and mutate before giving up"
    )


class RoboGrammarProblem(Problem):
    """RoboGrammar on one of its tasks' terrains, simulated with MuJoCo; its keyword parameters are :class:`RoboGrammarParams`."""

    name = "robogrammar"
    default_quantity = 64
    default_length = 128
    quantity_unit = "MPPI samples per control step"
    step_unit = (
        "MPPI sample x control step (a control step is `substeps` physics steps of 1/240 s; horizon not counted)"
    )
    failure_fitness = -10.0
    default_learner = "mppi"
    default_search = "mcts"

    Params = RoboGrammarParams
    params: RoboGrammarParams

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        self.grammar = shipped_grammar()

    @property
    def result_bound(self) -> float:
        """Results above it are simulation instability (a grammar search retries the design)."""
        return self.params.result_bound

    # -- the grammar view, for design searches ---------------------------------------

    def start(self) -> Derivation:
        return self.grammar.start()

    def applicable_rules(self, derivation: Derivation) -> list[str]:
        """Rules that can extend ``derivation`` (none once it has ``max_rules`` rules)."""
        if len(derivation.rules) >= self.params.max_rules:
            return []
        return self.grammar.applicable(derivation.graph)

    def step(self, derivation: Derivation, rule: str) -> Derivation:
        return self.grammar.step(derivation, rule)

    def signature_after(self, derivation: Derivation, rule: str) -> Signature:
        return self.grammar.signature_after(derivation, rule)

    def design_of(self, derivation: Derivation) -> Design:
        _remember(derivation)  # a search checks the design next: its derivation need not be derived again
        return {"rules": list(derivation.rules), "graph": derivation.graph.to_json()}

    # -- design space ----------------------------------------------------------------

    def derive(self, design: Design) -> Derivation:
        """The derivation of ``design``'s rule sequence; InvalidDesign names the rule at fault."""
        if not isinstance(design, dict) or not isinstance(design.get("rules"), list):
            raise InvalidDesign('design: must be a mapping with a list of rule names under "rules"')
        unknown = set(design) - DESIGN_KEYS
        if unknown:
            raise InvalidDesign(f"design: unknown keys {sorted(unknown)}; a design has {sorted(DESIGN_KEYS)}")
        rules = design["rules"]
        if not all(isinstance(r, str) for r in rules):
            raise InvalidDesign("rules: every rule must be a rule name (a string)")
        if len(rules) > self.params.max_rules:
            raise InvalidDesign(f"rules: {len(rules)} rules, more than max_rules = {self.params.max_rules}")
        try:
            derivation = _derive(tuple(rules))
        except DerivationError as err:
            raise InvalidDesign(f"rules: {err}") from None
        if "graph" in design and design["graph"] != derivation.graph.to_json():
            raise InvalidDesign("graph: does not match the graph the rule sequence derives")
        return derivation

    def robot(self, design: Design) -> Robot:
        """The placed robot of a design that derives a complete graph (self-collision not checked)."""
        derivation = self.derive(design)
        if not derivation.complete:
            left = ", ".join(derivation.graph.nonterminals())
            raise InvalidDesign(f"rules: the sequence does not finish the robot; nonterminals left: {left}")
        try:
            return _robot(derivation.rules)
        except GrammarError as err:
            raise InvalidDesign(f"rules: {err}") from None

    def validate(self, design: Design) -> None:
        robot = self.robot(design)
        collisions = robot.self_collisions()
        if collisions:
            raise InvalidDesign(describe_collisions(robot, collisions))

    def complexity(self, design: Design) -> Complexity:
        """Degrees of freedom (the study's measure), plus the number of links."""
        robot = self.robot(design)
        return Complexity(value=robot.dof, detail={"links": len(robot.links)})

    def sample_design(self, rng: np.random.Generator) -> Design:
        """A valid design from uniformly random rule choices, as in a random MCTS rollout."""
        for _ in range(self.params.sample_tries):
            design = self._random_completion(self.start(), rng)
            if design is not None:
                return design
        raise RuntimeError(f"no valid design found in {self.params.sample_tries} random derivations")

    def mutate(self, design: Design, rng: np.random.Generator) -> Design:
        """Keep a random prefix of the rule sequence and complete it at random; never the parent itself."""
        rules = self.derive(design).rules
        for _ in range(self.params.sample_tries):
            prefix = self.grammar.derive(rules[: int(rng.integers(0, len(rules) + 1))])
            child = self._random_completion(prefix, rng)
            if child is not None and child["rules"] != list(rules):
                return child
        raise RuntimeError(f"no valid mutant of the design found in {self.params.sample_tries} tries")

    def _random_completion(self, start: Derivation, rng: np.random.Generator) -> Design | None:
        """Extend ``start`` by uniformly random applicable rules until none applies; None if that is not valid."""
        derivation = start
        while choices := self.applicable_rules(derivation):
            derivation = self.step(derivation, choices[int(rng.integers(len(choices)))])
        design = self.design_of(derivation)
        return design if derivation.complete and self.is_valid(design) else None

    # -- the model-predictive view (MPPI) ----------------------------------------------

    def rollout_model(self, design: Design) -> RolloutModel:
        """The design as a MuJoCo model at rest on the task's terrain, with the task's objective and horizon."""
        self.validate(design)
        terrain = task(self.params.task)
        model = build_model(self.robot(design), terrain)
        return RolloutModel(
            model,
            initial_state(model),
            self.params.substeps,
            self.result_bound,
            self.failure_fitness,
            keep_above_bound=self.params.above_bound == "keep",
            objective=terrain.objective,
            horizon=terrain.horizon,
        )

    def make_env(self, design: Design, length: int | None = None, **rendering: Any) -> RoboGrammarEnv:
        """A Gymnasium Env simulating ``design`` for ``length`` control steps (default 128): :mod:`.gym_env`;
        ``rendering`` (``render_mode``, ``render_size``) as :class:`~coopt.envs.gym_view.DesignEnv` takes them."""
        return RoboGrammarEnv(self, design, self.default_length if length is None else length, **rendering)

    def replay(self, design: Design, inputs: np.ndarray) -> EpisodeResult:
        """Play an open-loop sequence of joint targets (one row per control step), e.g. a trained controller's."""
        view = self.rollout_model(design)
        inputs = np.asarray(inputs, dtype=float)
        if inputs.ndim != 2 or inputs.shape[1] != view.model.nu:
            raise ValueError(f"inputs must have shape (control steps, {view.model.nu}), got {inputs.shape}")
        controls = np.repeat(inputs, self.params.substeps, axis=0)[None]
        states, _ = rollout.rollout(view.model, mujoco.MjData(view.model), view.initial_state[None], controls)
        fitness, reason = view.score(view.rewards(states[0]))
        return EpisodeResult(fitness, len(inputs), controls.shape[1], failed=reason is not None, reason=reason)


_DERIVATIONS: OrderedDict[tuple[str, ...], Derivation] = OrderedDict()  # the most recent, by rule sequence
_KEPT = 4096
_LOCK = threading.Lock()  # the service's threads may check designs while its dispatcher searches


def _derive(rules: tuple[str, ...]) -> Derivation:
    """The shipped grammar's derivation of ``rules``, kept among the most recent few thousand."""
    with _LOCK:
        derivation = _DERIVATIONS.get(rules)
    if derivation is None:
        derivation = shipped_grammar().derive(rules)
    _remember(derivation)
    return derivation


def _remember(derivation: Derivation) -> None:
    with _LOCK:
        _DERIVATIONS[derivation.rules] = derivation
        _DERIVATIONS.move_to_end(derivation.rules)
        if len(_DERIVATIONS) > _KEPT:
            _DERIVATIONS.popitem(last=False)


@lru_cache(maxsize=1024)
def _robot(rules: tuple[str, ...]) -> Robot:
    return build_robot(_derive(rules).graph)
