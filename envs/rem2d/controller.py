"""The study's open-loop sinusoid controller, precomputed for a whole episode.

Upstream's per-module controller (``Controller/m_controller.py``, ``update``)
advances an internal state ``s`` by the frequency and outputs
``amplitude * sin(s + phase) + offset``; the joint motor then turns at
``1.9 * (output - joint angle)`` (``Modular2DEnv.PID``). Outputs are not
clipped: a target beyond the +-pi/2 limit presses the joint against it.

The study's CMA-ES always optimises 32 numbers in [0, 1] (``REM2D_main.py``,
``ind_controller``: ``4 * len(moduleList)`` with the 8-module prototype list),
row ``k`` = (amplitude, offset, frequency, phase) scaled by 1, pi, 0.1 and 1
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
PARAM_SCALES = np.array([1.0, math.pi, 0.1, 1.0])  # amplitude, offset, frequency, phase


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

    Step ``k`` (0-based) uses ``s = (k + 1) * frequency``: upstream advances
    the state before computing the output.
    """
    amplitude, offset, frequency, phase = table.T
    steps = np.arange(1, length + 1, dtype=float)[:, None]
    return amplitude * np.sin(steps * frequency + phase) + offset
