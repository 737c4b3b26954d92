"""Evogym voxel bodies: the design encoding, sampling, mutation and validation.

A design is ``{"body": [[t, ...], ...]}``: a grid of voxel types, 5x5 by default
(0 empty, 1 rigid, 2 soft, 3 horizontal actuator, 4 vertical actuator), row 0
at the top, as evogym lays out ``body`` arrays. Every voxel touches its
neighbours (evogym's full connectivity), so the grid is the whole design.

Sampling and mutation follow evogym's GA (``sample_robot`` and
``examples/utils/algo_utils.mutate``) but draw from a numpy Generator instead
of Python's global ``random``, so a run is reproducible from its seed.
The connectivity, actuator and hash rules are evogym's own functions.
"""

from __future__ import annotations

import numpy as np
from evogym import get_full_connectivity, has_actuator, hashable, is_connected

from coopt.envs.base import Design, InvalidDesign

SHAPE = (5, 5)  # the study's, and evogym's examples' ``structure_shape`` on every task
VOXEL_NAMES = {0: "empty", 1: "rigid", 2: "soft", 3: "horizontal actuator", 4: "vertical actuator"}
ACTUATORS = (3, 4)
# evogym's voxel distribution for sampling and mutation: ``pd = get_uniform(5); pd[0] = 0.6``, which
# ``draw`` normalises: [0.6, 0.2, 0.2, 0.2, 0.2] / 1.4, so empty 0.43 and each other type 0.14
# (other_repos/evogym/evogym/utils.py:106-108 and 80; examples/utils/algo_utils.py:37-38).
VOXEL_PROBABILITIES = np.array([0.6, 0.2, 0.2, 0.2, 0.2]) / 1.4


def body_of(design: Design, shape: tuple[int, int] = SHAPE) -> np.ndarray:
    """The design's body (``shape``, rows x columns) as an int array; raises :class:`InvalidDesign`
    naming the broken rule."""
    if not isinstance(design, dict) or set(design) != {"body"}:
        keys = sorted(design) if isinstance(design, dict) else type(design).__name__
        raise InvalidDesign(f"design must be a mapping with the single key 'body', got {keys}")
    rows = design["body"]
    if not isinstance(rows, (list, tuple)) or not all(isinstance(r, (list, tuple)) for r in rows):
        raise InvalidDesign("body must be a list of rows of voxel types")
    if (len(rows), *{len(r) for r in rows}) != tuple(shape):
        raise InvalidDesign(f"body must be {shape[0]}x{shape[1]} voxels, got rows of lengths {[len(r) for r in rows]}")
    for i, row in enumerate(rows):
        for j, voxel in enumerate(row):
            if isinstance(voxel, bool) or not isinstance(voxel, (int, np.integer)) or voxel not in VOXEL_NAMES:
                names = ", ".join(f"{k} {v}" for k, v in VOXEL_NAMES.items())
                raise InvalidDesign(f"body[{i}][{j}] is {voxel!r}; voxel types are {names}")
    body = np.array(rows, dtype=int)
    if not body.any():
        raise InvalidDesign("body has no voxels")
    if not is_connected(body):
        raise InvalidDesign("body is not connected: every non-empty voxel must touch another side by side")
    if not has_actuator(body):
        raise InvalidDesign("body has no actuator (voxel type 3 or 4)")
    return body


def design_of(body: np.ndarray) -> Design:
    return {"body": np.asarray(body, dtype=int).tolist()}


def is_valid_body(body: np.ndarray) -> bool:
    """evogym's rule for a body it can simulate and control: connected, with an actuator."""
    return bool(is_connected(body) and has_actuator(body))


def sample_body(rng: np.random.Generator, shape: tuple[int, int] = SHAPE) -> np.ndarray:
    """evogym's ``sample_robot(shape)``: redraw every voxel until the body is valid."""
    while True:
        body = rng.choice(len(VOXEL_PROBABILITIES), size=shape, p=VOXEL_PROBABILITIES)
        if is_valid_body(body):
            return body


def mutate_body(body: np.ndarray, rng: np.random.Generator, rate: float, attempts: int) -> np.ndarray | None:
    """evogym's GA mutation: each voxel redrawn with probability ``rate``, until valid.

    As upstream, the attempts accumulate (each one mutates the previous
    attempt's grid, not the parent), and None means no valid body was found.
    """
    child = np.array(body, dtype=int)
    for _ in range(attempts):
        redraw = rng.random(child.shape) < rate
        child[redraw] = rng.choice(len(VOXEL_PROBABILITIES), size=int(redraw.sum()), p=VOXEL_PROBABILITIES)
        if is_valid_body(child):
            return child
    return None


def body_key(body: np.ndarray) -> str:
    """evogym's ``hashable``: the voxel types as a string, row by row."""
    return hashable(body)


def connections(body: np.ndarray) -> np.ndarray:
    """evogym's full connectivity: a (2, k) array of adjacent voxel index pairs."""
    return get_full_connectivity(body)
