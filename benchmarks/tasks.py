"""Simulation throughput of every task, one core, side by side with the study's task of the same problem.

For each problem and each of its tasks (``problem_params.task``; gym-rem 2D's
``hardcore``), the same designs (``--designs`` sampled with seeds 0, 1, ...)
play one episode each in the problem's Gymnasium view (``coopt.make_env``),
with actions drawn uniformly from the action space by a seeded generator, and
the view's steps per CPU second are printed next to the study's task's and as
their ratio (after one unmeasured episode of the study's task, which pays
for the imports and first builds). One process, one torch thread; a task whose arena file is
missing (gym-rem 3D's heightmaps, scripts/fetch_gym_rem_heightmaps.py) is
listed as skipped. The views' steps are each problem's own (rem2d and rem3d:
physics steps; RoboGrammar: control steps of 16 physics steps; Evogym: env
steps), so compare ratios within a problem, not numbers across problems.

    .venv/bin/python benchmarks/tasks.py [--problem rem2d,rem3d,robogrammar,evogym] [--designs 3] [--length N]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import coopt  # noqa: E402
from coopt.envs.evogym.tasks import TASKS as EVOGYM_TASKS  # noqa: E402
from coopt.envs.registry import PROBLEMS  # noqa: E402
from coopt.envs.rem3d.arena import TASKS as REM3D_TASKS  # noqa: E402
from coopt.envs.rem3d.arena import missing_heightmap  # noqa: E402
from coopt.envs.robogrammar.tasks import BUILDERS as ROBOGRAMMAR_TASKS  # noqa: E402

# problem -> [(label, problem_params)], the study's task first
TASKS = {
    "rem2d": [("terrain (the study's)", {}), ("hardcore: true", {"hardcore": True})],
    "rem3d": [(task, {"task": task}) for task in REM3D_TASKS],
    "robogrammar": [(task, {"task": task}) for task in ROBOGRAMMAR_TASKS],
    "evogym": [(task, {"task": task}) for task in EVOGYM_TASKS],
}
SHORT = {"rem3d": 1200}  # a quarter of the 4,800-step episode keeps the sweep to minutes


def steps_per_second(problem: str, params: dict, designs: int, length: int | None) -> float:
    instance = PROBLEMS.build(problem, **params)
    steps, seconds = 0, 0.0
    for seed in range(designs):
        design = instance.sample_design(np.random.default_rng(seed))
        extra = {"length": length} if length else {}
        env = coopt.make_env(problem, design, **params, **extra)
        env.action_space.seed(seed)
        env.reset(seed=seed)
        start = time.process_time()
        done = False
        while not done:
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            steps += 1
            done = terminated or truncated
        seconds += time.process_time() - start
        env.close()
    return steps / seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problem", default=",".join(TASKS))
    parser.add_argument("--designs", type=int, default=3)
    parser.add_argument("--length", type=int, default=None, help="episode length (default: the problem's)")
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)
    print("| problem | task | steps/s (one core) | / the study's task |")
    print("|---|---|---|---|")
    for problem in args.problem.split(","):
        steps_per_second(problem, {}, 1, args.length or SHORT.get(problem))  # warm-up: imports, first builds
        study = None
        for label, params in TASKS[problem]:
            why = missing_heightmap(params["task"]) if problem == "rem3d" else None
            if why:
                print(f"| {problem} | {label} | skipped: heightmap not fetched | |")
                continue
            rate = steps_per_second(problem, params, args.designs, args.length or SHORT.get(problem))
            study = study or rate
            print(f"| {problem} | {label} | {rate:,.0f} | {rate / study:.2f} |", flush=True)


if __name__ == "__main__":
    main()
