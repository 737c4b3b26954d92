"""The study's open-loop sinusoid controller, precomputed for a whole episode.

Upstream's per-module controller (``Controller/m_controller.py``, ``update``)
advances an internal state ``s`` by the frequency and outputs
``amplitude * sin(s + phase) + offset``; the joint motor then turns at
``1.9 * (output - joint angle)`` (``Modular2DEnv.PID``). Outputs are not
clipped: a target beyond the +-pi/2 limit presses the joint against it.

The study's CMA-ES always optimises 32 numbers in [0, 1] (``REM2D_main.py``,
``ind_controller``: ``4 * len(moduleList)`` with the 8-module prototype list),
row ``k`` = (amplitude, offset, frequency, phase) scaled by 1, 3.14159265358979, 0.1 and 1
(``_write_params_to_ind``); ``evaluate`` copies row ``k`` onto the ``k``-th
node of the robot's tree in visit order (``zip(moduleList, nodes)``). So row 0
lands on the root, which drives no joint, rows 1-7 on modules 1-7, and every
module from the 9th on runs the sinusoid genes its design carries. A module
that is not built (see :mod:`.geometry`) still takes its row; its joint does
not exist.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

CMAES_MODULES = 8
PARAMS_PER_MODULE = 4
N_PARAMS = PARAMS_PER_MODULE * CMAES_MODULES
# amplitude, offset, frequency, phase: ind_controller's MAX_AMP, MAX_OFFSET (pi to 14 decimals, not
# math.pi), MAX_FREQUENCY, MAX_PHASE (REM2D_main.py:85-88).
PARAM_SCALES = np.array([1.0, 3.14159265358979, 0.1, 1.0])


def waves(params: np.ndarray, modules: Sequence[dict], visit_indices: Sequence[int]) -> np.ndarray:
    """(amplitude, offset, frequency, phase) of each joint, shape ``(n_joints, 4)``.

    ``visit_indices[j]`` is the visit index of joint ``j``'s child module and
    ``modules`` the design's modules in visit order.
    """
    rows = (params.reshape(CMAES_MODULES, PARAMS_PER_MODULE) * PARAM_SCALES).tolist()
    table = []
    for index in visit_indices:
        if index < CMAES_MODULES:
            table.append(rows[index])
        else:
            module = modules[index]
            table.append([module["amplitude"], module["offset"], module["frequency"], module["phase"]])
    return np.array(table, dtype=float).reshape(len(visit_indices), PARAMS_PER_MODULE)


def joint_targets(table: np.ndarray, length: int) -> np.ndarray:
    """Target angle of every joint at every step, shape ``(length, n_joints)``.

    As upstream's ``update`` computes it, to the last bit: the state starts at
    0 and gains ``frequency`` by one addition per step *before* the output,
    ``amplitude * math.sin(state + phase) + offset``. numpy's running sum adds
    one step after the other, and its elementwise ``+`` and ``*`` round each
    operation as Python does, so only the sine is left to ``math.sin`` (libm's;
    numpy's vectorised sine may differ in the last bit, which the Box2D
    engine would carry into the trajectory).
    """
    amplitude, offset, frequency, phase = np.asarray(table, dtype=float).reshape(-1, PARAMS_PER_MODULE).T
    increments = np.zeros((length + 1, len(frequency)))
    increments[1:] = frequency
    state = np.cumsum(increments, axis=0)[1:]  # 0.0 + frequency + frequency ...
    angles = (state + phase).ravel().tolist()
    sines = np.fromiter(map(math.sin, angles), dtype=float, count=len(angles)).reshape(state.shape)
    return amplitude * sines + offset
