"""Problems by the name a spec uses: the four shipped ones, ``module:Class``, or a ``coopt.problems`` entry point.

Each problem class states its own default learner and search
(``Problem.default_learner`` and friends), so a plug-in problem brings its
defaults the same way the shipped ones do. Problems are imported lazily so
that naming one never pays for the others' simulators.
"""

from __future__ import annotations

from typing import Any

from coopt.envs.base import Problem
from coopt.envs.plugins import Registry

PROBLEMS: Registry[Problem] = Registry(
    kind="problem",
    group="coopt.problems",
    base=Problem,
    builtins={
        "rem2d": "coopt.envs.rem2d.problem:Rem2DProblem",
        "evogym": "coopt.envs.evogym.problem:EvogymProblem",
        "rem3d": "coopt.envs.rem3d.problem:Rem3DProblem",
        "robogrammar": "coopt.envs.robogrammar.problem:RoboGrammarProblem",
    },
)


def problem_class(name: str) -> type[Problem]:
    """The class ``name`` resolves to; PluginError (a ValueError) says why it does not."""
    return PROBLEMS.load(name)


def make_problem(name: str, params: dict[str, Any]) -> Problem:
    """Build problem ``name`` with its constructor params; bad params raise ValueError."""
    return PROBLEMS.build(name, **params)
