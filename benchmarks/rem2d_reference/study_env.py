"""Run coopt rem2d designs through the study's own gym_rem2D (Box2D): the reference side.

Runs under the reference venv (Box2D 2.3.10 and gym 0.21, see
benchmarks/rem2d_reference.py), never under coopt's. It imports the study's
MIT-licensed code from the study checkout at run time; nothing of it is copied
here. Two modules the environment imports only for drawing are stubbed:
``cv2`` (``from cv2 import log``, unused) and ``matplotlib`` (colour maps).

stdin: JSON ``{"study": path, "cases": [{"design", "params", "length"}, ...]}``;
stdout: JSON ``{"terrain": [...], "results": [{"fitness", "steps", "joints"}, ...], "seconds": s}``,
``seconds`` being the time spent in the episodes (set-up, reset and steps; no start-up).
A design is translated node for node into the study's ``DirectTree``
(children in coopt's visit order, which is the Connection enum order) and each
episode follows ``REM2D_main.evaluate`` (REM2D_main.py:471-533).
"""

from __future__ import annotations

import json
import math
import sys
import time
import types


def _stub_drawing_modules() -> None:
    cv2 = types.ModuleType("cv2")
    cv2.log = None
    pyplot = types.ModuleType("matplotlib.pyplot")
    pyplot.get_cmap = lambda name: lambda value: (0.0, 0.0, 0.0, 1.0)
    matplotlib = types.ModuleType("matplotlib")
    matplotlib.pyplot = pyplot
    sys.modules.update({"cv2": cv2, "matplotlib": matplotlib, "matplotlib.pyplot": pyplot})


def main() -> None:
    request = json.load(sys.stdin)
    sys.path.insert(0, request["study"])
    _stub_drawing_modules()
    from Controller.m_controller import Controller
    from Encodings.direct_encoding import DirectEncoding, DirectTree
    from gym_rem2D.envs.Modular2DEnv import Modular2D
    from gym_rem2D.morph.circular_module import Circular2D
    from gym_rem2D.morph.circular_module import Connection as CircleSite
    from gym_rem2D.morph.simple_module import Connection as RectSite
    from gym_rem2D.morph.simple_module import Standard2D

    module_list = [Standard2D() for _ in range(4)] + [Circular2D() for _ in range(4)]  # REM2D_main.py:72-80

    def body(gene: dict):
        module = Standard2D() if gene["shape"] == "rectangle" else Circular2D()
        for name in ("width", "height", "radius", "angle"):
            if name in gene:
                setattr(module, name, gene[name])
        return module

    def wave(gene: dict) -> Controller:
        controller = Controller()
        for name in ("amplitude", "phase", "frequency", "offset"):
            setattr(controller, name, gene[name])
        return controller

    def tree_of(design: dict) -> DirectTree:
        tree = DirectTree(module_list)
        root = tree.tree_nodes[0]
        root.module_, root.controller = body(design), wave(design)
        root.availableConnections = root.module_.available

        def grow(node, gene: dict) -> None:
            sites = RectSite if gene["shape"] == "rectangle" else CircleSite
            for site in ("left", "right", "top"):
                if site in gene["children"]:
                    child = gene["children"][site]
                    kind = 0 if child["shape"] == "rectangle" else 4
                    tree.index = node.addChild(body(child), tree.index, node.index, kind, wave(child), sites[site])
                    grow(node.children[-1], child)

        grow(root, design)
        encoding = DirectEncoding.__new__(DirectEncoding)
        encoding.tree = tree
        encoding.reassignIndices()
        return tree

    env = Modular2D()
    env.seed(4)
    env.reset()  # no robot: the terrain alone
    terrain = list(env.terrain_y)
    results = []
    start = time.perf_counter()
    for case in request["cases"]:
        tree, params, length = tree_of(case["design"]), case["params"], case["length"]
        env.seed(4)
        env.reset(tree=tree, module_list=module_list)
        # _write_params_to_ind then evaluate's zip(moduleList, nodes) (REM2D_main.py:104-110, 485-489).
        for k, node in zip(range(len(module_list)), env.tree_morphology.nodes):
            node.controller.amplitude = params[4 * k] * 1.0
            node.controller.offset = params[4 * k + 1] * 3.14159265358979
            node.controller.frequency = params[4 * k + 2] * 0.1
            node.controller.phase = params[4 * k + 3] * 1.0
        env.unwrapped.TestMode = False
        env.unwrapped.wod.max_steps = length
        fitness, steps = 0.0, 0
        for i in range(length + 1):
            _, reward, done, _ = env.step(None)
            steps += 1
            stop = False
            if reward < -10:
                stop = True
            elif reward > 100:
                reward += (length - i) / length
                fitness = reward
                stop = True
            if reward > 0:
                fitness = reward
            if stop or done:
                break
        results.append(
            {"fitness": fitness if math.isfinite(fitness) else None, "steps": steps, "joints": len(env.robot.joints)}
        )
    seconds = time.perf_counter() - start
    json.dump({"terrain": terrain, "results": results, "seconds": seconds}, sys.stdout)


if __name__ == "__main__":
    main()
