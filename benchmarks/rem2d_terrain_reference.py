"""gym-rem 2D's terrain in coopt against the study's own generator: the same ground and obstacles, bit for bit?

Runs upstream's ``Modular2DEnv._generate_terrain`` (the study's repository,
EtorArza/co-optimization-two-phase, commit
0c4a823fa59f0f0eef09649863119088573c09fb,
``other_repos/gymrem2d/ModularER_2D/gym_rem2D/envs/Modular2DEnv.py``) for
terrain seeds 0 to ``--seeds`` - 1, plain and hardcore, and compares its
points and its static polygons with ``coopt.envs.rem2d.terrain.make_terrain``
using ``==`` on floats. It prints one line per mode and the count of
differences.

The method is taken from the file with ``ast`` together with the module's
constants, and run on a small stand-in for the env: its ``np_random`` is
gym's ``seeding.np_random(seed)`` (what ``env.seed`` sets, rebuilt by
:func:`coopt.envs.rem2d.terrain.study_random_state`), and its Box2D world
only records the fixtures' vertices, so the study's pybox2d and gym are not
needed. Not run in CI. Set-up as for benchmarks/rem2d_reference.py (the same
checkout):

    .venv/bin/python benchmarks/rem2d_terrain_reference.py --study "$PWD/.cache/study" [--seeds 20]
"""

from __future__ import annotations

import argparse
import ast
import sys
import types
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from coopt.envs.rem2d.terrain import make_terrain, study_random_state  # noqa: E402

ENV_PY = "other_repos/gymrem2d/ModularER_2D/gym_rem2D/envs/Modular2DEnv.py"


def _generator(study: Path):
    """Upstream's ``_generate_terrain`` as a function, with the module constants it reads."""
    tree = ast.parse((study / ENV_PY).read_text())
    namespace: dict = {"np": np, "math": __import__("math")}
    for node in tree.body:
        if isinstance(node, ast.Assign):
            try:
                exec(compile(ast.Module([node], []), ENV_PY, "exec"), namespace)
            except Exception:  # an assignment that needs Box2D or gym: not one the terrain reads
                pass
    env_class = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "Modular2D")
    method = next(n for n in env_class.body if isinstance(n, ast.FunctionDef) and n.name == "_generate_terrain")
    exec(compile(ast.Module([method], []), ENV_PY, "exec"), namespace)
    return namespace["_generate_terrain"]


class _Shape:
    vertices: list = []


class _World:
    """Records each static body's fixture vertices, in creation order."""

    def __init__(self) -> None:
        self.created: list[tuple[str, tuple]] = []

    def CreateStaticBody(self, fixtures):  # noqa: N802 - Box2D's name
        body = types.SimpleNamespace(color1=None, color2=None)
        self.created.append((fixtures.kind, tuple(tuple(map(float, v)) for v in fixtures.shape.vertices)))
        return body


def _upstream(generate, seed: int, hardcore: bool) -> tuple[list, list]:
    env = types.SimpleNamespace(
        np_random=study_random_state(seed),
        world=_World(),
        fd_polygon=types.SimpleNamespace(kind="polygon", shape=_Shape()),
        fd_edge=types.SimpleNamespace(kind="edge", shape=_Shape()),
    )
    generate(env, hardcore)
    polygons = [v for kind, v in env.world.created if kind == "polygon"]
    points = [tuple(map(float, p)) for p in zip(env.terrain_x, env.terrain_y)]
    return points, polygons


def compare(study: Path, seeds: int) -> int:
    generate = _generator(study)
    differences = 0
    for hardcore in (False, True):
        found = obstacles = 0
        for seed in range(seeds):
            points, polygons = _upstream(generate, seed, hardcore)
            ours = make_terrain(seed, hardcore)
            obstacles += len(polygons)
            found += points != [tuple(map(float, p)) for p in ours.points]
            found += polygons != [tuple(tuple(map(float, v)) for v in polygon) for polygon in ours.obstacles]
        mode = "hardcore" if hardcore else "the study's (not hardcore)"
        print(f"{mode}: {seeds} seeds, {obstacles} obstacles upstream: {found} differences")
        differences += found
    print(f"differences: {differences}")
    return differences


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", type=Path, required=True, help="a checkout of the study's repository")
    parser.add_argument("--seeds", type=int, default=20)
    args = parser.parse_args()
    sys.exit(1 if compare(args.study, args.seeds) else 0)


if __name__ == "__main__":
    main()
