"""The study's open-loop sinusoid controller, precomputed for a whole episode.

Upstream's per-module controller (``m_controller.Controller.update``) advances
an internal state ``s`` by the frequency and outputs
``amplitude * sin(s + phase) + offset``; the joint motor then turns at
``1.9 * (output - joint angle)``. The study optimises 4 numbers in [0, 1] per
controlled joint with CMA-ES, scaled by amplitude x 1, offset x pi,
frequency x 0.1 and phase x 1, for the first 8 joints in visit order.

Parameter layout: ``params.reshape(n_controlled, 4)``, one row per joint in
visit order, columns (amplitude, offset, frequency, phase). Targets are clipped
to the joint limits. Joints past the eighth are not driven by the optimiser:
they hold their spawn angle with the same motor.

With upstream's joint angles (child minus parent, see :mod:`.geometry`) and
offsets in [0, pi], targets lie in [-1, pi/2] after clipping: a ``top`` child
(spawned at 0) or a ``left`` child (at +pi/2) can hold its spawn pose, a
``right`` child (at -pi/2) is always pulled up by at least 0.57 rad.
"""

from __future__ import annotations

import math

import numpy as np

MAX_CONTROLLED_JOINTS = 8
PARAMS_PER_JOINT = 4
PARAM_SCALES = np.array([1.0, math.pi, 0.1, 1.0])  # amplitude, offset, frequency, phase


def n_controller_params(n_joints: int) -> int:
    """Controller size for a robot with ``n_joints`` joints."""
    return PARAMS_PER_JOINT * min(MAX_CONTROLLED_JOINTS, n_joints)


def joint_targets(params: np.ndarray, rest_angles: np.ndarray, length: int, limit: float) -> np.ndarray:
    """Target angle of every joint at every step, shape ``(length, n_joints)``.

    Step ``k`` (0-based) uses ``s = (k + 1) * frequency``: upstream advances
    the state before computing the output.
    """
    n_joints = len(rest_angles)
    n_controlled = min(MAX_CONTROLLED_JOINTS, n_joints)
    amplitude, offset, frequency, phase = (params.reshape(n_controlled, PARAMS_PER_JOINT) * PARAM_SCALES).T
    steps = np.arange(1, length + 1, dtype=float)[:, None]
    targets = np.empty((length, n_joints))
    targets[:, :n_controlled] = amplitude * np.sin(steps * frequency + phase) + offset
    targets[:, n_controlled:] = rest_angles[n_controlled:]
    return np.clip(targets, -limit, limit)
