"""Experiment specs: parsed and validated at the door.

A spec names a problem, a total step budget per run, seeds and strategies.
Everything that can be checked before the first step is checked here, and
each error names the field, so a bad spec writes nothing anywhere.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Discriminator, Field, Tag, ValidationError

from coopt.envs.base import Problem
from coopt.envs.contract import ContractError, check_problem, check_view
from coopt.envs.params import describe, whole
from coopt.envs.plugins import Registry, names_a_class
from coopt.envs.registry import PROBLEMS, make_problem, problem_class
from coopt.strategies.budget import STRATEGY_NAMES, Strategy, configuration_label
from coopt.strategies.budget.successive_halving import SuccessiveHalving
from coopt.strategies.early_stop import EARLY_STOPS, RULES
from coopt.strategies.run import RetrainSeed
from coopt.strategies.search import SEARCHES, make_search
from coopt.strategies.tasks import Allowance
from coopt.workers.learners import LEARNERS, make_learner
from coopt.workers.learners.base import Learner

KNOB_PARAMS = ("quantity", "length")
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$"  # a folder name: no path, no hidden file
# a plug-in name: a built-in or entry-point name, or package.module:Class (envs/plugins.py resolves it)
_REGISTERED, _CLASS = r"[A-Za-z_][A-Za-z0-9_.-]*", r"[A-Za-z_][A-Za-z0-9_.]*"
PLUGIN_PATTERN = rf"^{_REGISTERED}(:{_CLASS})?$"
CLASS_PATTERN = rf"^{_REGISTERED}:{_CLASS}$"  # package.module:Class alone
# the spec's fields that name a plug-in, each with the registry that resolves it
PLUGIN_FIELDS: Mapping[str, Registry[Any]] = {"problem": PROBLEMS, "learner": LEARNERS, "search": SEARCHES}
ALLOW_MODULE_PLUGINS = "--allow-module-plugins"  # coopt serve's flag; its refusals name it


class SpecError(ValueError):
    """A spec that cannot run; the message starts with the offending field."""


# Every constraint a field's type can carry is in its model, so the check and the JSON
# Schema (and the service's OpenAPI document) are one thing. Strict: a JSON Schema
# `integer` is not `true` or `"3"`, so neither is ours; it is `3.0`, so ours is (integer()).
# What no schema can say (a problem's own params, one design's budget against
# total_steps) is checked in validate().
STRICT = ConfigDict(extra="forbid", strict=True)


def integer(**bounds: int) -> Any:
    """An int field's type: strict, but a whole float is the int it is. The bounds go on the int itself, so
    the JSON Schema says them (``minimum``; on the validator they would be pydantic's own ``ge``)."""
    return Annotated[int, Field(**bounds), BeforeValidator(whole)]


# What Strategy checks across one strategy's own fields, said in its schema too: eta is
# successive_halving's alone, and its budget_per_design is below 1 (its last rung is the full training).
SUCCESSIVE_HALVING_ONLY = {
    "if": {"properties": {"name": {"const": SuccessiveHalving.name}}},
    # below 1 once rounded to 12 digits, as its rungs are (0.9999999999999999 would be a rung of 1)
    "then": {"properties": {"budget_per_design": {"exclusiveMaximum": 1 - 5e-13}}},
    "else": {"properties": {"eta": {"type": "null"}}},
}
# And early_stop_params are the options of the rule early_stop names (its Params model), so none without one.
EARLY_STOP_PARAMS = [
    {
        "if": {"properties": {"early_stop": {"type": "null"}}},
        "then": {"properties": {"early_stop_params": {"type": "null"}}},
    },
    *(
        {
            "if": {"properties": {"early_stop": {"const": name}}, "required": ["early_stop"]},
            "then": {
                "properties": {"early_stop_params": {"anyOf": [rule.Params.model_json_schema(), {"type": "null"}]}}
            },
        }
        for name, rule in RULES.items()
    ),
]


def _distinct(seeds: list[int]) -> list[int]:
    if len(set(seeds)) != len(seeds):
        raise ValueError("must not repeat a seed")
    return seeds


SeedCount = Annotated[integer(ge=1), Field(description="seeds 1..n"), Tag("count")]  # type: ignore[valid-type]
SeedList = Annotated[
    list[integer(ge=0)],  # type: ignore[valid-type]
    Field(min_length=1, json_schema_extra={"uniqueItems": True}, description="these seeds"),
    AfterValidator(_distinct),
    Tag("list"),
]
Seeds = Annotated[SeedCount | SeedList, Discriminator(lambda v: "list" if isinstance(v, list) else "count")]


class StrategySpec(BaseModel):
    model_config = ConfigDict(**STRICT, json_schema_extra={**SUCCESSIVE_HALVING_ONLY, "allOf": EARLY_STOP_PARAMS})
    name: Literal[STRATEGY_NAMES]  # type: ignore[valid-type]
    budget_per_design: float = Field(
        ge=1e-12, le=1.0, description="a fraction of a full training; rung budgets are rounded to 12 digits"
    )
    eta: integer(ge=2) | None = Field(  # type: ignore[valid-type]
        None, description="successive_halving only: rung k trains at budget_per_design x eta^k (default 3)"
    )
    early_stop: Literal[EARLY_STOPS] | None = Field(  # type: ignore[valid-type]
        None,
        description="median: stop a search training below the median of the run's earlier ones at the same steps;"
        " curve: stop one whose extrapolated final is below the median final of the earlier ones that ran in full;"
        " gesp, ctalatii, ctalatii_gesp: the study's own rules (docs/concepts.md#early-stopping)",
    )
    early_stop_params: dict[str, Any] | None = Field(
        None,
        description="the early_stop rule's options (its defaults when left out); only with early_stop",
        exclude_if=lambda params: params is None,  # a stored spec from before it existed is the same spec
    )


# A spec that runs in seconds (rem2d, tiny designs and episodes, one seed, a search and a retrain):
# the example /docs offers to submit, and the one schemathesis' examples phase does.
EXAMPLE = {
    "name": "example",
    "problem": "rem2d",
    "total_steps": 6000,
    "seeds": 1,
    "strategies": [
        {"name": "single_phase", "budget_per_design": 1.0},
        {"name": "retrain_every_new_best", "budget_per_design": 0.5},
    ],
    "problem_params": {"quantity": 6, "length": 100},
    "search_params": {"population": 4},
}


class ExperimentSpec(BaseModel):
    """The experiment spec, as written in YAML or JSON by a researcher."""

    model_config = ConfigDict(**STRICT, json_schema_extra={"examples": [EXAMPLE]})
    name: str = Field(pattern=NAME_PATTERN, description="the experiment's id and folder name")
    problem: str = Field(
        pattern=PLUGIN_PATTERN,
        description=f"built in ({', '.join(PROBLEMS.builtins)}), installed, or package.module:Class",
    )
    total_steps: integer(ge=1) = Field(description="steps per run, search and retrain together")  # type: ignore[valid-type]
    seeds: Seeds = Field(description="a count (seeds 1..n) or an explicit list of distinct seeds")
    knob: Literal["quantity", "length"] = "quantity"
    retrain_seed: RetrainSeed = Field(
        "search",
        description="search: a retrain reuses its design's search-training seed (the study's); fresh: an independent seed",
    )
    strategies: list[StrategySpec] = Field(min_length=1)
    problem_params: dict[str, Any] = Field(
        default_factory=dict,
        description="the problem's constructor params, and the budget knobs beside them",
        json_schema_extra={"properties": {k: {"type": "integer", "minimum": 1} for k in KNOB_PARAMS}},
    )
    search: str | None = Field(
        None,
        pattern=PLUGIN_PATTERN,
        description=f"default: the problem's; built in ({', '.join(SEARCHES.builtins)}), installed, or package.module:Class",
    )
    search_params: dict[str, Any] = Field(default_factory=dict)
    learner: str | None = Field(
        None,
        pattern=PLUGIN_PATTERN,
        description=f"default: the problem's; built in ({', '.join(LEARNERS.builtins)}), installed, or package.module:Class",
    )
    learner_params: dict[str, Any] = Field(default_factory=dict)

    @property
    def seed_list(self) -> list[int]:
        return list(range(1, self.seeds + 1)) if isinstance(self.seeds, int) else list(self.seeds)


@dataclass(frozen=True)
class PluginPolicy:
    """The plug-in names a service takes from its clients, fixed when it starts: each kind's built-in
    and installed names, and ``package.module:Class`` only when its operator allows it, because
    resolving such a name imports a module the client chose and runs its code in the coordinator.
    The service's OpenAPI document says exactly this (:meth:`schema`); ``coopt run`` has no policy."""

    known: Mapping[str, tuple[str, ...]]  # field -> the names a spec may use there
    classes: bool  # package.module:Class accepted

    @classmethod
    def installed(cls, classes: bool) -> PluginPolicy:
        """The names registered now. A registered name that the spec's pattern refuses, or that reads
        as package.module:Class, cannot be named in a spec, so the schema does not offer it."""
        known = {
            field: tuple(n for n in registry.names() if re.fullmatch(PLUGIN_PATTERN, n) and not names_a_class(n))
            for field, registry in PLUGIN_FIELDS.items()
        }
        return cls(known, classes)

    def check(self, spec: ExperimentSpec) -> None:
        """A SpecError naming the field for a name this service does not take, before anything is imported."""
        for field, known in self.known.items():
            name = getattr(spec, field)
            if name is None or name in known or (self.classes and names_a_class(name)):
                continue
            if names_a_class(name):
                raise SpecError(
                    f"{field}: {name} names a module to import, which this server accepts only when started with"
                    f" {ALLOW_MODULE_PLUGINS}; known: {', '.join(known)}"
                )
            raise SpecError(f"{field}: {PLUGIN_FIELDS[field].unknown(name, list(known), self.classes)}")

    def schema(self, field: str, model: dict[str, Any]) -> dict[str, Any]:
        """The JSON Schema of ``field`` as this service takes it: one of its names, or (when allowed)
        package.module:Class; null too where the model allows it (the problem's default)."""
        branches: list[dict[str, Any]] = [{"type": "string", "enum": list(self.known[field])}]
        if self.classes:
            branches.append({"type": "string", "pattern": CLASS_PATTERN})
        nullable = "default" in model
        if nullable:
            branches.append({"type": "null"})
        default = "default: the problem's; " if nullable else ""
        classes = (
            ", or package.module:Class" if self.classes else f" (package.module:Class only with {ALLOW_MODULE_PLUGINS})"
        )
        description = f"{default}a {field} name this server knows, built in or installed{classes}"
        kept = {key: model[key] for key in ("title", "default") if key in model}
        return {**kept, "description": description, **({"anyOf": branches} if len(branches) > 1 else branches[0])}


@dataclass(frozen=True)
class RunConfig:
    """One run: one strategy x one seed, with its allowances resolved."""

    run_id: str
    index: int
    strategy: Strategy
    seed: int
    search_allowance: Allowance
    retrain_allowance: Allowance
    rung_allowances: tuple[Allowance, ...] = ()  # successive_halving: each rung's, cumulative
    resumes: bool = False  # a promotion continues its previous rung's training


@dataclass(frozen=True)
class Experiment:
    """A validated spec with everything the engine needs resolved."""

    spec: ExperimentSpec
    problem_params: dict[str, Any]  # constructor params, knob overrides removed
    learner: str
    learner_params: dict[str, Any]
    search: str
    search_params: dict[str, Any]
    runs: list[RunConfig]

    @property
    def name(self) -> str:
        return self.spec.name

    def spec_json(self) -> str:
        return self.spec.model_dump_json()


def parse_spec_text(text: str) -> dict[str, Any]:
    """YAML (a superset of JSON) into a mapping; malformed text raises SpecError."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise SpecError(f"spec: not valid YAML or JSON ({err})") from None
    if not isinstance(data, dict):
        raise SpecError("spec: must be a mapping of fields")
    return data


def load_spec_file(path: Path) -> Experiment:
    try:
        text = Path(path).read_text()
    except OSError as err:
        raise SpecError(f"spec: cannot read {path} ({err.strerror})") from None
    return validate(parse_spec_text(text))


def validate(data: dict[str, Any] | ExperimentSpec) -> Experiment:
    """Check a spec completely and resolve it into an :class:`Experiment`."""
    try:
        spec = data if isinstance(data, ExperimentSpec) else ExperimentSpec.model_validate(data)
    except ValidationError as err:
        raise SpecError(describe(err.errors())) from None
    problem, params, knobs = build_problem(spec.problem, spec.problem_params)
    learner_name = spec.learner or problem.default_learner
    if learner_name is None:
        raise SpecError(f"learner: problem {spec.problem} has no default_learner; name the learner in the spec")
    try:
        LEARNERS.load(learner_name)
    except ValueError as err:
        raise SpecError(f"learner: {err}") from None
    try:
        learner = make_learner(learner_name, spec.learner_params)
    except ValueError as err:
        raise _params_error(err, "learner_params") from None
    except Exception as err:  # noqa: BLE001
        raise SpecError(f"learner: constructing {learner_name} raised {type(err).__name__}: {err}") from None
    try:
        _check_learner(learner, learner_name)
        check_view(problem, spec.problem, learner_name, learner.requires)
    except ContractError as err:
        raise SpecError(f"learner: {err}") from None
    search_name = spec.search or problem.default_search
    if search_name is None:
        raise SpecError(f"search: problem {spec.problem} has no default_search; name the search in the spec")
    try:
        SEARCHES.load(search_name)
    except ValueError as err:
        raise SpecError(f"search: {err}") from None
    search_params = (
        {**problem.default_search_params, **spec.search_params}
        if search_name == problem.default_search
        else dict(spec.search_params)
    )
    _check_search_params(search_name, problem, search_params)

    quantity = knobs.get("quantity", problem.default_quantity)
    length = knobs.get("length", problem.default_length)
    full = Allowance(quantity, length, _allowance(learner, learner_name, problem, quantity, length))
    seen: set[tuple[str, float]] = set()
    runs: list[RunConfig] = []
    for i, s in enumerate(spec.strategies):
        field = f"strategies.{i}"
        if (s.name, s.budget_per_design) in seen:
            raise SpecError(f"{field}: {configuration_label(s.name, s.budget_per_design)} is listed twice")
        seen.add((s.name, s.budget_per_design))
        try:
            strategy = Strategy(s.name, s.budget_per_design, spec.knob, s.eta, s.early_stop, s.early_stop_params)
            shapes = strategy.rungs(quantity, length)
        except ValueError as err:
            raise _strategy_error(err, field) from None
        rungs = [Allowance(q, n, _allowance(learner, learner_name, problem, q, n)) for q, n in shapes]
        if strategy.early_stop and not learner.stoppable:
            raise SpecError(f"{field}.early_stop: learner {learner_name} cannot stop a training early")
        reduced = rungs[0]
        resumes = strategy.promotes and learner.resumable and spec.knob == "quantity"
        one_design = strategy.for_run(reduced, full, rungs, resumes).one_design
        if spec.total_steps < one_design:
            raise SpecError(
                f"total_steps: {spec.total_steps} is smaller than one design's budget "
                f"({one_design} steps for {strategy.label})"
            )
        for seed in spec.seed_list:
            runs.append(
                RunConfig(
                    run_id=f"{s.name}-{s.budget_per_design:g}-s{seed}",
                    index=len(runs),
                    strategy=strategy,
                    seed=seed,
                    search_allowance=reduced,
                    retrain_allowance=full,
                    rung_allowances=tuple(rungs) if strategy.promotes else (),
                    resumes=resumes,
                )
            )
    _check_population(spec)
    return Experiment(
        spec=spec,
        problem_params=params,
        learner=learner_name,
        learner_params=dict(spec.learner_params),
        search=search_name,
        search_params=search_params,
        runs=runs,
    )


def build_problem(name: str, problem_params: dict[str, Any]) -> tuple[Problem, dict[str, Any], dict[str, int]]:
    """The problem a spec names, built from its ``problem_params`` and checked against the Problem
    contract, with its constructor params and the budget knobs; SpecError names the field at fault."""
    try:
        problem_class(name)
    except ValueError as err:
        raise SpecError(f"problem: {err}") from None
    params, knobs = split_knobs(problem_params)
    try:
        problem = make_problem(name, params)
    except ValueError as err:
        raise _params_error(err, "problem_params") from None
    except Exception as err:  # noqa: BLE001 - a plug-in's constructor may raise anything
        raise SpecError(f"problem: constructing {name} raised {type(err).__name__}: {err}") from None
    try:
        check_problem(problem, name)
    except ContractError as err:
        raise SpecError(f"problem: {err}") from None
    return problem, params, knobs


def split_knobs(problem_params: dict[str, Any]) -> tuple[dict[str, Any], dict[str, int]]:
    """The problem's constructor params and the budget knobs (``quantity``, ``length``) a spec sets beside them."""
    params = dict(problem_params)
    knobs = {k: whole(params.pop(k)) for k in KNOB_PARAMS if k in params}
    for k, v in knobs.items():
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise SpecError(f"problem_params.{k}: must be a positive integer")
    return params, knobs


def _params_error(err: ValueError, field: str) -> SpecError:
    """A constructor's refusal of its params as a SpecError under ``field`` (already there when the
    registry named it, or a constructor's own message does)."""
    message = str(err)
    return SpecError(message if message.startswith(field) else f"{field}: {message}")


def _strategy_error(err: ValueError, field: str) -> SpecError:
    """Strategy's refusal as a SpecError under the strategy's ``field``: its messages start with
    the field they are about (its early_stop_params' with ``early_stop_params...: ``)."""
    message = str(err)
    if message.startswith("early_stop_params"):
        return SpecError(f"{field}.{message}")
    name = message.split()[0]
    return SpecError(f"{field}.{name if name in ('eta', 'early_stop') else 'budget_per_design'}: {message}")


def _check_learner(learner: Learner, name: str) -> None:
    """A plug-in learner's flags have the types the engine relies on."""
    for attribute in ("resumable", "stoppable"):
        if not isinstance(getattr(learner, attribute), bool):
            raise ContractError(f"{name}.{attribute} must be a bool, got {getattr(learner, attribute)!r}")
    if not (isinstance(learner.requires, tuple) and all(isinstance(a, str) for a in learner.requires)):
        raise ContractError(f"{name}.requires must be a tuple of attribute names, got {learner.requires!r}")


def _allowance(learner: Learner, name: str, problem: Any, quantity: int, length: int) -> int:
    """The learner's step allowance for one training, which the ledger reserves: a positive int."""
    try:
        steps = learner.allowance(problem, quantity, length)
    except Exception as err:  # noqa: BLE001
        raise SpecError(f"learner: {name}.allowance raised {type(err).__name__}: {err}") from None
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise SpecError(f"learner: {name}.allowance must return a positive int of steps, got {steps!r}")
    return int(steps)


MAX_POPULATION = 100_000  # the study's largest is 100; a generation is sampled whole, in memory


def _check_population(spec: ExperimentSpec) -> None:
    """A population beyond any sensible size is a typo, and would exhaust memory at the first ask."""
    population = whole(spec.search_params.get("population"))  # 4.0 is the int 4, as the params models take it
    if isinstance(population, int) and population > MAX_POPULATION:
        raise SpecError(
            f"search_params.population: {population} is more than {MAX_POPULATION:,} designs per generation"
        )


def _check_search_params(name: str, problem: Any, params: dict[str, Any]) -> None:
    """Build the search once, so bad search params fail before anything runs."""
    try:
        make_search(name, problem, np.random.default_rng(0), params)
    except ValueError as err:
        raise _params_error(err, "search_params") from None
    except Exception as err:  # noqa: BLE001 - a plug-in's constructor may raise anything
        raise SpecError(f"search: constructing {name} raised {type(err).__name__}: {err}") from None
