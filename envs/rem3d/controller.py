"""The study's open-loop sinusoid controller, precomputed for a whole episode.

Each servo gets four numbers in [0, 1], scaled to amplitude in
[-1.57, 1.57] rad, offset in [-1.57, 1.57] rad, frequency in [0.2, 2.0] Hz
and phase in [-2 pi, 2 pi]. The target of a servo at time t is
``amplitude * sin(2 pi frequency t + phase) + offset``, clipped to the servo's
limits. Step k (0-based) is sent the target for t = k * dt, before it runs.

Parameter layout: ``params.reshape(n_servos, 4)``, one row per servo in
visit order, columns (amplitude, offset, frequency, phase). Every servo is
driven (at most 20 modules, so at most 80 parameters).
"""

from __future__ import annotations

import math

import numpy as np

PARAMS_PER_JOINT = 4
AMPLITUDE = 1.57
OFFSET = 1.57
FREQUENCY = (0.2, 2.0)  # Hz
PHASE = 2.0 * math.pi


def n_controller_params(n_joints: int) -> int:
    """Controller size for a robot with ``n_joints`` servos."""
    return PARAMS_PER_JOINT * n_joints


def joint_targets(params: np.ndarray, n_joints: int, length: int, dt: float, limit: float) -> np.ndarray:
    """Target angle of every servo at every step, shape ``(length, n_joints)``."""
    a, o, f, p = np.asarray(params, dtype=float).reshape(n_joints, PARAMS_PER_JOINT).T
    amplitude = AMPLITUDE * (2.0 * a - 1.0)
    offset = OFFSET * (2.0 * o - 1.0)
    frequency = FREQUENCY[0] + (FREQUENCY[1] - FREQUENCY[0]) * f
    phase = PHASE * (2.0 * p - 1.0)
    t = np.arange(length, dtype=float)[:, None] * dt
    return np.clip(amplitude * np.sin(2.0 * math.pi * frequency * t + phase) + offset, -limit, limit)
