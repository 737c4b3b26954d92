"""The study's open-loop sinusoid controller, precomputed for a whole episode.

Each servo gets four numbers in [0, 1], scaled linearly (the study's
``modular_er/eval.py`` ``from_array_to_individual``) to amplitude in
[-1.57, 1.57] rad, offset in [-1.57, 1.57] rad, frequency in [0.2, 2.0]
rad/s and a phase value in [-2 pi, 2 pi]. The target of a servo at time t is
the study's wave (``modular_er/control/wave.py`` ``WaveGenerator.__call__``)::

    amplitude * sin(frequency * t + 2 pi * phase) + offset

clipped to the servo's limits. The frequency is in rad/s (no 2 pi on it: a
gait at most 2 / (2 pi) = 0.32 Hz), and the phase value, already in
[-2 pi, 2 pi], is multiplied by 2 pi once more, so the phase angle turns
4 pi (about 12.6) times as the parameter goes from 0 to 1. Both are the
study's code, kept as written. Step k (0-based) is sent the target for
t = k * dt, before it runs.

Parameter layout: ``params.reshape(n_servos, 4)``, one row per servo,
columns (amplitude, offset, frequency, phase), as the study's array.
"""

from __future__ import annotations

import math

import numpy as np

PARAMS_PER_JOINT = 4
AMPLITUDE = 1.57
OFFSET = 1.57
FREQUENCY = (0.2, 2.0)  # rad/s
PHASE = 2.0 * math.pi  # the phase value's range is [-PHASE, PHASE]; the sine gets 2 pi times it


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
    return np.clip(amplitude * np.sin(frequency * t + 2.0 * math.pi * phase) + offset, -limit, limit)
