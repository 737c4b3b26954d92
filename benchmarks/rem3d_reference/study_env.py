"""Run coopt rem3d designs through the study's own gym-rem 3D (pybullet): the reference side.

Runs in a separate process under coopt's venv (pybullet), importing the
study's gym_rem and modular_er from the study checkout at run time; nothing
of that code is copied here (it has no licence). Modules it imports but the
measured path never uses are stubbed: ``gym`` (``gym.Env``, ``gym.spaces.Box``,
``register``; ``gym.make`` returns the env class the request's ``task``
registers, gym_rem/__init__.py:9-18: the plain ``ModularEnv`` for
``ModularLocomotion3D-v0``, ``ColosseumEnv`` etc. for the arenas), ``nevergrad``
(only the controller search uses it) and ``matplotlib`` (animations);
``time.sleep`` is made a no-op (eval.py:375 sleeps 1 s per episode).

stdin: JSON ``{"study": path, "out": path, "task": id, "bodies": [design, ...],
"episodes": [{"design", "params", "length"}, ...]}`` (``task`` optional, the flat
env by default). The study's ``_evaluate_individual`` ignores its ``env``
argument and always makes ``ModularLocomotion3D-v0`` (eval.py:359, 370), so
the study never ran an arena through it; here the stubbed ``gym.make``
makes the requested task's env whatever the name, which is that episode on
the arena. Writes to ``out``:
``{"bodies": [{"links": [[x, y, z], ...], "axes": [[x, y, z] or null, ...]}],
"episodes": [{"fitness", "joints"}], "seconds": s}``, link 0 the base, every
link's world centre of mass and each link's joint axis in the world (null for
fixed joints); ``seconds`` is the time spent in episodes.
A design is translated node for node into the study's ``Rect``/``Servo``
tree (coopt's site names are the study's connections, envs/rem3d/design.py),
each servo with a ``WaveGenerator``, and each episode is
``modular_er.eval._evaluate_individual`` itself (eval.py:356-426).
"""

from __future__ import annotations

import json
import sys
import time
import types

# gym_rem/__init__.py:9-18: each 3D id and the class it registers (gym_rem.envs)
TASK_CLASSES = {
    "ModularLocomotion3D-v0": "Env3D",
    "ModularColosseum3D-v0": "ColosseumEnv",
    "ModularRipple3D-v0": "RippleEnv",
    "ModularDitch3D-v0": "DitchEnv",
    "ModularSquareDitch3D-v0": "SquareDitchEnv",
}


def _task_env(task: str):
    import gym_rem.envs

    return getattr(gym_rem.envs, TASK_CLASSES[task])()


def _stub_modules(task: str) -> None:
    gym = types.ModuleType("gym")
    gym.Env = object
    spaces = types.ModuleType("gym.spaces")
    spaces.Box = lambda *args, **kwargs: None
    gym.spaces = spaces
    registration = types.ModuleType("gym.envs.registration")
    registration.register = lambda **kwargs: None
    envs = types.ModuleType("gym.envs")
    envs.registration = registration
    gym.envs = envs

    def make(name):
        assert name == "ModularLocomotion3D-v0", name  # the only env the study's eval makes
        return _task_env(task)

    gym.make = make
    nevergrad = types.ModuleType("nevergrad")
    matplotlib = types.ModuleType("matplotlib")
    matplotlib.animation = types.ModuleType("matplotlib.animation")
    matplotlib.pyplot = types.ModuleType("matplotlib.pyplot")
    sys.modules.update(
        {
            "gym": gym,
            "gym.spaces": spaces,
            "gym.envs": envs,
            "gym.envs.registration": registration,
            "nevergrad": nevergrad,
            "matplotlib": matplotlib,
            "matplotlib.animation": matplotlib.animation,
            "matplotlib.pyplot": matplotlib.pyplot,
        }
    )
    time.sleep = lambda seconds: None


SITE_NAMES = {  # coopt site -> the study's Connection member name
    "rect": {"front": "x_plus", "left": "y_plus", "back": "x_minus", "right": "y_minus", "top": "z_plus"},
    "servo": {"top": "z_plus", "bottom": "z_minus", "front": "x_plus"},
}


class _Individual:
    def __init__(self, morphology):
        self.morphology = morphology


class _Budget:
    """The few calls ``_evaluate_individual`` makes on the study's NestedOptimization object."""

    def __init__(self, length: int):
        self.length = length

    def get_inner_length(self) -> int:
        return self.length

    def next_step(self) -> None:
        pass

    def next_inner(self, f_partial=None) -> None:
        pass


def main() -> None:
    request = json.load(sys.stdin)
    sys.path.insert(0, request["study"])
    task = request.get("task", "ModularLocomotion3D-v0")
    _stub_modules(task)
    import numpy as np
    import pybullet as pb
    from gym_rem.morph.three import Rect, Servo
    from gym_rem.morph.three.rect import Connection as RectSite
    from gym_rem.morph.three.servo import Connection as ServoSite
    from modular_er import eval as study_eval
    from modular_er.control.wave import WaveGenerator

    def tree(gene: dict):
        if gene["module"] == "rect":
            module, sites = Rect(theta=gene["rotation"]), RectSite
        else:
            module, sites = Servo(theta=gene["rotation"]), ServoSite
            module.ctrl = WaveGenerator()
        for site, child in gene["children"].items():
            module[sites[SITE_NAMES[gene["module"]][site]]] = tree(child)
        return module

    def body(gene: dict) -> dict:
        env = _task_env(task)
        env.reset(morphology=_Individual(tree(gene)).morphology, max_size=20)  # configs/shared.cfg:14
        client, uid = env.client, env.multi_id
        links = [list(client.getBasePositionAndOrientation(uid)[0])]
        axes = [None]
        for joint in range(client.getNumJoints(uid)):
            state = client.getLinkState(uid, joint)
            links.append(list(state[0]))
            info = client.getJointInfo(uid, joint)
            if info[2] == pb.JOINT_REVOLUTE:
                rotation = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
                axes.append((rotation @ np.array(info[13])).tolist())
            else:
                axes.append(None)
        env.close()
        return {"links": links, "axes": axes}

    bodies = [body(gene) for gene in request["bodies"]]
    episodes = []
    seconds = 0.0
    for case in request["episodes"]:
        individual = _Individual(tree(case["design"]))
        _, controllers = study_eval.get_indiv_dim(individual, max_depth=4)
        start = time.process_time()
        if controllers == 0:  # train_individual returns 0 without simulating (eval.py:277-280)
            fitness = 0.0
        else:
            fitness, _, _ = study_eval._evaluate_individual(
                individual, np.asarray(case["params"], dtype=float), _Budget(case["length"]), max_size=20
            )
        seconds += time.process_time() - start
        episodes.append({"fitness": float(fitness), "joints": controllers})
    with open(request["out"], "w") as out:
        json.dump({"bodies": bodies, "episodes": episodes, "seconds": seconds}, out)


if __name__ == "__main__":
    main()
