"""Controller learners by the name a spec uses: shipped, ``module:Class``, or a ``coopt.learners`` entry point.

Learners are imported lazily (PPO pulls in torch)."""

from __future__ import annotations

from typing import Any

from coopt.envs.plugins import Registry
from coopt.workers.learners.base import Learner

LEARNERS: Registry[Learner] = Registry(
    kind="learner",
    group="coopt.learners",
    base=Learner,
    builtins={
        "cmaes": "coopt.workers.learners.cmaes:CMAES",
        "de": "coopt.workers.learners.de:DifferentialEvolution",
        "ppo": "coopt.workers.learners.ppo:PPO",
        "mppi": "coopt.workers.learners.mppi:MPPI",
    },
)


def make_learner(name: str, params: dict[str, Any]) -> Learner:
    """Build the learner ``name``; unknown names and bad params raise ValueError."""
    return LEARNERS.build(name, **params)
