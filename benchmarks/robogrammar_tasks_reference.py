"""RoboGrammar's tasks in coopt against the study's own ``tasks.py``: the same terrain, bit for bit?

For every task class of ``other_repos/RoboGrammar/examples/design_search/tasks.py``
(the study's repository, EtorArza/co-optimization-two-phase, commit
0c4a823fa59f0f0eef09649863119088573c09fb; the file last changed in e653a86),
it builds the task as ``design_search.py`` does (``task_class()``, seed 0),
records every prop its ``add_terrain`` adds, and compares them with
``coopt.envs.robogrammar.tasks``: each box's half extents, centre, friction
and density, the heightfield's heights, and the task's horizon and objective
weights, all with ``==`` on floats. It prints one line per task and the count
of differences.

``tasks.py`` imports ``pyrobotdesign``, RoboGrammar's compiled C++ module,
which is not built here; it uses only its prop constructors, quaternions, the
objective's weight fields and ``sim.add_prop``, so this script stands in a
small recorder module for it (``_Recorder`` below): the geometry is computed
by upstream's own Python, drawn from the same ``RandomState``. Not run in CI.
Set-up as for benchmarks/rem3d_reference.py (the same checkout):

    .venv/bin/python benchmarks/robogrammar_tasks_reference.py --study "$PWD/.cache/study"
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import types
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from coopt.envs.robogrammar.tasks import BUILDERS, task  # noqa: E402

TASKS_PY = "other_repos/RoboGrammar/examples/design_search/tasks.py"


def _recorder() -> types.ModuleType:
    """What tasks.py uses of pyrobotdesign, recording the props a task adds."""
    rd = types.ModuleType("pyrobotdesign")

    class PropShape:
        BOX, HEIGHTFIELD = "box", "heightfield"

    class Prop:
        def __init__(self, shape, density, friction, half_extents):
            self.shape, self.density, self.friction = shape, density, friction
            self.half_extents = tuple(float(v) for v in half_extents)

    class HeightfieldProp(Prop):
        def __init__(self, friction, half_extents, heightfield):
            super().__init__(PropShape.HEIGHTFIELD, 0.0, friction, half_extents)
            self.heightfield = np.asarray(heightfield)

    class DotProductObjective:
        pass

    class Simulation:
        def __init__(self):
            self.props = []

        def add_prop(self, prop, pos, rot):
            self.props.append((prop, tuple(float(v) for v in pos)))

    rd.PropShape, rd.Prop, rd.HeightfieldProp = PropShape, Prop, HeightfieldProp
    rd.DotProductObjective, rd.Quaterniond, rd.Simulation = DotProductObjective, lambda *q: q, Simulation
    return rd


def compare(study: Path) -> int:
    rd = _recorder()
    sys.modules["pyrobotdesign"] = rd
    spec = importlib.util.spec_from_file_location("study_tasks", study / TASKS_PY)
    upstream = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(upstream)
    differences = 0
    for name in BUILDERS:
        theirs, ours = getattr(upstream, name)(), task(name)
        sim = rd.Simulation()
        theirs.add_terrain(sim)
        boxes = [(p, pos) for p, pos in sim.props if p.shape == rd.PropShape.BOX]
        fields = [(p, pos) for p, pos in sim.props if p.shape == rd.PropShape.HEIGHTFIELD]
        found = []
        if len(boxes) != len(ours.boxes):
            found.append(f"{len(boxes)} boxes upstream, {len(ours.boxes)} here")
        for i, ((prop, pos), box) in enumerate(zip(boxes, ours.boxes)):
            mine = (tuple(map(float, box.half_extents)), tuple(map(float, box.centre)), box.friction, 0.0)
            if (prop.half_extents, pos, prop.friction, prop.density) != mine:
                found.append(f"box {i}: upstream {prop.half_extents} at {pos}, here {box}")
        if bool(fields) != (ours.heightfield is not None):
            found.append("a heightfield on one side only")
        for prop, pos in fields:
            field = ours.heightfield
            same = np.array_equal(prop.heightfield, field.heights) and pos == tuple(map(float, field.centre))
            if not same or prop.half_extents != field.half_extents or prop.friction != field.friction:
                found.append("heightfield differs")
        o = theirs.objective_fn
        weights = (list(o.base_dir_weight), list(o.base_up_weight), list(o.base_vel_weight))
        objective = ours.objective
        if weights != ([objective.direction, 0, 0], [0, objective.up, 0], [objective.velocity, 0, 0]):
            found.append(f"objective: upstream {weights}, here {objective}")
        if theirs.horizon != ours.horizon:
            found.append(f"horizon: upstream {theirs.horizon}, here {ours.horizon}")
        shape = f"{len(boxes)} boxes" + (", a heightfield" if fields else "")
        print(f"{name}: {shape}, horizon {theirs.horizon}: " + ("identical" if not found else "; ".join(found)))
        differences += len(found)
    print(f"differences: {differences} over {len(BUILDERS)} tasks")
    return differences


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", type=Path, required=True, help="a checkout of the study's repository")
    args = parser.parse_args()
    sys.exit(1 if compare(args.study) else 0)


if __name__ == "__main__":
    main()
