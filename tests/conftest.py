"""Shared fixtures: one real local Ray for the whole session (dashboard off)."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("RAY_AUTH_MODE", "disabled")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def ray_session():
    import ray

    from coopt.workers.ray_session import RaySession

    RaySession().start()
    yield ray
    ray.shutdown()
