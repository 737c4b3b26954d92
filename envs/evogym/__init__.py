"""Evogym: voxel soft robots on any of evogym's tasks (Walker-v0, the study's, by default),
designed by evogym's GA, controlled by PPO.

Modules, one job each: ``tasks`` (evogym's registered tasks and their caps),
``design`` (the voxel grid: sampling, mutation, validation, hash), ``env``
(a task's Gymnasium env: headless frames, its instability flag), ``render``
(a frame), ``problem`` (the coopt Problem). evogym itself is built for this
venv by ``scripts/build_evogym.py``.
"""
