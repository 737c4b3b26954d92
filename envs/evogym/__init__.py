"""Evogym Walker-v0: 5x5 voxel soft robots, designed by evogym's GA, controlled by PPO.

Modules, one job each: ``design`` (the voxel grid: sampling, mutation,
validation, hash), ``walker`` (the Gymnasium env and its instability flag),
``problem`` (the coopt Problem). evogym itself is built for this venv by
``scripts/build_evogym.py``.
"""
