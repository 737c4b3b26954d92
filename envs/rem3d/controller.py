"""The study's open-loop sinusoid controller, precomputed for a whole episode.

Each servo gets four numbers in [0, 1], scaled linearly (the study's
``modular_er/eval.py`` ``from_array_to_individual``) to amplitude in
[-1.57, 1.57] rad, offset in [-1.57, 1.57] rad, frequency in [0.2, 2.0]
rad/s and a phase value in [-2 pi, 2 pi], each as ``low + x * (high - low)``. The target of a servo at time t is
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
# The study's ranges (eval.py:237-242) and its arithmetic, in its order: episodes are chaotic enough
# (contacts) that targets one ulp apart end a few per cent apart, so the floats must be the study's.
AMPLITUDE_RANGE = (-1.57, 1.57)
OFFSET_RANGE = (-1.57, 1.57)
FREQUENCY_RANGE = (0.2, 2.0)  # rad/s
_PI = 3.141592653589793238462643383279502884197169399375  # eval.py:236
PHASE_RANGE = (-2 * _PI, 2 * _PI)  # the sine gets 2 pi times the phase value
TWO_PI = np.pi * 2.0  # wave.py:10


def n_controller_params(n_joints: int) -> int:
    """Controller size for a robot with ``n_joints`` servos."""
    return PARAMS_PER_JOINT * n_joints


def _scaled(x: np.ndarray, bounds: tuple[float, float]) -> np.ndarray:
    return bounds[0] + x * (bounds[1] - bounds[0])  # eval.py:232 from_01_to_range


def joint_targets(params: np.ndarray, n_joints: int, length: int, dt: float, limit: float) -> np.ndarray:
    """Target angle of every servo at every step, shape ``(length, n_joints)``, bit for bit the study's."""
    a, o, f, p = np.asarray(params, dtype=float).reshape(n_joints, PARAMS_PER_JOINT).T
    amplitude, offset = _scaled(a, AMPLITUDE_RANGE), _scaled(o, OFFSET_RANGE)
    frequency, phase = _scaled(f, FREQUENCY_RANGE), _scaled(p, PHASE_RANGE)
    t = np.arange(length, dtype=float)[:, None] * dt  # eval.py:394 i * env.dt
    angle = t * frequency + phase * TWO_PI
    # np.sin element by element: numpy's vectorised sine may differ from the scalar one in the last bit
    sine = np.array([math.sin(v) for v in angle.ravel()]).reshape(angle.shape)
    return np.minimum(np.maximum(amplitude * sine + offset, -limit), limit)
