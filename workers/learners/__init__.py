"""Controller learners, by the name a spec uses for them."""

from __future__ import annotations

from typing import Any

from workers.learners.base import Learner


def learner_names() -> list[str]:
    return sorted(_LEARNERS)


def make_learner(name: str, params: dict[str, Any]) -> Learner:
    """Build the learner ``name``; unknown names and bad params raise ValueError."""
    if name not in _LEARNERS:
        raise ValueError(f"unknown learner {name!r}; known: {', '.join(learner_names())}")
    try:
        return _LEARNERS[name](**params)
    except TypeError as err:
        raise ValueError(f"learner_params: {err}") from None


def _cmaes(**params: Any) -> Learner:
    from workers.learners.cmaes import CMAES

    return CMAES(**params)


def _de(**params: Any) -> Learner:
    from workers.learners.de import DifferentialEvolution

    return DifferentialEvolution(**params)


def _ppo(**params: Any) -> Learner:
    from workers.learners.ppo import PPO

    return PPO(**params)


def _mppi(**params: Any) -> Learner:
    from workers.learners.mppi import MPPI

    return MPPI(**params)


_LEARNERS = {"cmaes": _cmaes, "de": _de, "ppo": _ppo, "mppi": _mppi}
