"""Throughput of rem3d episodes against raw pybullet stepping, and of a run through Ray.

Part 1, one core, the same designs side by side (physics steps per second):

- raw: the assembled multibody, built outside the timer, driven by the very
  same per-step commands as an episode (one ``setJointMotorControlArray``
  with precomputed targets, one ``stepSimulation``) from a bare loop. The
  motion, and so the contact load, is the episode's; without the control
  call the robot would hold still and step at a different cost.
- episode: whole ``Rem3DProblem.episode`` calls - validation, assembly,
  ``resetSimulation`` and building, targets, instability checks included.
- for scale: ``stepSimulation`` alone with the servos holding 0 (a different,
  resting motion), and an upstream-gym-rem-style loop on the same motion
  (``setJointMotorControl2`` per servo, joint states and root position read
  every step, as its ``env.step`` does).

The headline is episode / raw (target >= 0.9). Times are this process's CPU
time (pybullet DIRECT runs in it), the fastest of ``--repeats`` rounds in
which the four measurements take turns: on a machine shared with other jobs,
wall time mostly measures the neighbours.

Part 2, a small experiment through Ray on ``--workers`` actors: physics
steps per second of the whole run (engine, dispatcher, Ray, learners; Ray
start-up timed apart) against ``--workers`` x the one-core episode rate of the
same designs, replayed in-process with the controllers the run found, one
episode per trained design weighted by the steps it used (target >= 0.9).
The run is timed in wall time (that is what a run costs), the replay in CPU
time, so load from other jobs on the machine counts against the run only.

Run: ``python benchmarks/rem3d.py [--length 4800] [--designs 6] [--ray-steps 120000] [--workers 2]``
(``--ray-steps 0`` skips part 2).
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one core, before numpy
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pybullet as pb  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from coopt.envs.base import Design  # noqa: E402
from coopt.envs.rem3d.assembly import SERVO_FORCE, SERVO_LIMIT, SERVO_MAX_VELOCITY  # noqa: E402
from coopt.envs.rem3d.controller import joint_targets  # noqa: E402
from coopt.envs.rem3d.design import random_design  # noqa: E402
from coopt.envs.rem3d.problem import Rem3DProblem  # noqa: E402
from coopt.envs.rem3d.world import DT  # noqa: E402
from coopt.services.experiment.engine import ExperimentEngine  # noqa: E402
from coopt.services.experiment.runner import drive, open_store  # noqa: E402
from coopt.services.experiment.spec import validate  # noqa: E402


def _module(kind: str, rotation: int = 0, **children) -> Design:
    return {"module": kind, "rotation": rotation, "children": children}


def _servo_leg(servos: int) -> Design:
    leg = _module("servo", servos % 2)
    for i in range(servos - 1):
        leg = _module("servo", i % 2, front=leg)
    return leg


def benchmark_designs(n_random: int, seed: int) -> list[tuple[str, Design]]:
    """Named designs: a 5-servo chain, a 16-servo spider, and random designs with servos."""
    problem = Rem3DProblem()
    designs = [
        ("chain of 5 servos", _servo_leg(5)),
        ("spider, 16 servos", _module("rect", **{site: _servo_leg(4) for site in ("front", "left", "right", "top")})),
    ]
    rng = np.random.default_rng(seed)
    while len(designs) < 2 + n_random:
        design = random_design(rng, int(rng.integers(4, 21)))
        if problem.assemble(design).joints:
            designs.append((f"random #{len(designs) - 1}", design))
    return designs


def _best_times(runs: dict[str, Callable[[], float]], repeats: int) -> dict[str, float]:
    """Each measurement's fastest of ``repeats`` rounds, the measurements taking turns in a round."""
    times = {name: float("inf") for name in runs}
    for _ in range(repeats):
        for name, run in runs.items():
            times[name] = min(times[name], run())
    return times


def raw_same_commands(problem: Rem3DProblem, design: Design, rows: list[list[float]]) -> float:
    robot = problem.build_robot(design)
    control, step, mode = pb.setJointMotorControlArray, pb.stepSimulation, pb.POSITION_CONTROL
    body, joints, client, forces = robot.body, robot.joints, robot.client, [SERVO_FORCE] * len(robot.joints)
    start = time.process_time()
    for row in rows:
        control(body, joints, mode, targetPositions=row, forces=forces, physicsClientId=client)
        step(physicsClientId=client)
    return time.process_time() - start


def raw_resting(problem: Rem3DProblem, design: Design, length: int) -> float:
    robot = problem.build_robot(design)
    start = time.process_time()
    for _ in range(length):
        pb.stepSimulation(physicsClientId=robot.client)
    return time.process_time() - start


def upstream_style(problem: Rem3DProblem, design: Design, rows: list[list[float]]) -> float:
    robot = problem.build_robot(design)
    body, client = robot.body, robot.client
    start = time.process_time()
    for row in rows:
        for joint, target in zip(robot.joints, row):
            pb.setJointMotorControl2(
                body,
                joint,
                pb.POSITION_CONTROL,
                targetPosition=target,
                force=SERVO_FORCE,
                maxVelocity=SERVO_MAX_VELOCITY,
                physicsClientId=client,
            )
        pb.stepSimulation(physicsClientId=client)
        pb.getJointStates(body, robot.joints, physicsClientId=client)
        pb.getBasePositionAndOrientation(body, physicsClientId=client)
    return time.process_time() - start


def episode_time(problem: Rem3DProblem, design: Design, params: np.ndarray, length: int) -> float:
    start = time.process_time()
    result = problem.episode(design, params, length, seed=0)
    elapsed = time.process_time() - start
    if result.failed:
        raise RuntimeError(f"benchmark episode failed: {result.reason}")
    return elapsed


def part_one(length: int, n_random: int, repeats: int, seed: int) -> None:
    problem = Rem3DProblem()
    rng = np.random.default_rng(seed)
    header = (
        f"{'design':<20} {'servos':>6} {'links':>5} | {'raw':>8} {'episode':>8} {'ratio':>6} "
        f"| {'resting':>8} {'upstream':>8}"
    )
    print(f"Part 1: physics steps/s on one core, {length}-step episodes, best of {repeats}")
    print(header)
    print("-" * len(header))
    totals = {"raw": 0.0, "episode": 0.0, "resting": 0.0, "upstream": 0.0}
    for name, design in benchmark_designs(n_random, seed):
        assembly = problem.assemble(design)
        n = len(assembly.joints)
        params = rng.uniform(0.0, 1.0, problem.n_params(design))
        driven = params.reshape(-1, 4)[list(assembly.rows)].ravel()  # the episode's row for each joint
        rows = joint_targets(driven, n, length, DT, SERVO_LIMIT).tolist()
        times = _best_times(
            {
                "raw": lambda: raw_same_commands(problem, design, rows),
                "episode": lambda: episode_time(problem, design, params, length),
                "resting": lambda: raw_resting(problem, design, length),
                "upstream": lambda: upstream_style(problem, design, rows),
            },
            repeats,
        )
        for key, value in times.items():
            totals[key] += value
        rate = {key: length / value for key, value in times.items()}
        print(
            f"{name:<20} {n:>6} {len(assembly.links):>5} | {rate['raw']:>8.0f} {rate['episode']:>8.0f} "
            f"{times['raw'] / times['episode']:>6.3f} | {rate['resting']:>8.0f} {rate['upstream']:>8.0f}"
        )
    count = 2 + n_random
    rate = {key: count * length / value for key, value in totals.items()}
    print("-" * len(header))
    print(
        f"{'all (total time)':<20} {'':>6} {'':>5} | {rate['raw']:>8.0f} {rate['episode']:>8.0f} "
        f"{totals['raw'] / totals['episode']:>6.3f} | {rate['resting']:>8.0f} {rate['upstream']:>8.0f}"
    )
    print(
        f"episode / raw = {totals['raw'] / totals['episode']:.3f} (target >= 0.9); "
        f"episode / upstream-style = {totals['upstream'] / totals['episode']:.2f}"
    )


def part_two(total_steps: int, workers: int, seed: int) -> None:
    spec = {
        "name": "bench-rem3d",
        "problem": "rem3d",
        "total_steps": total_steps,
        "seeds": [seed, seed + 1],
        "strategies": [{"name": "single_phase", "budget_per_design": 1.0}],
        "problem_params": {"quantity": 8, "length": 960},
        "search_params": {"population": 20},
    }
    experiment = validate(spec)
    print(
        f"\nPart 2: {len(experiment.runs)} runs x {total_steps} steps (quantity 8 x 960 steps, population 20) "
        f"through Ray on {workers} workers"
    )
    with tempfile.TemporaryDirectory() as scratch:
        store = open_store(experiment, Path(scratch))
        try:
            done = drive(ExperimentEngine(experiment, store), workers=workers)
            rows = store.evaluations_table().to_pandas()
        finally:
            store.close()
    run_wall, startup = done.seconds, done.startup_s
    trained = rows[rows["physics_steps"] > 0]
    steps = int(rows["physics_steps"].sum())
    problem = Rem3DProblem()
    replay_time = 0.0
    for row in trained.itertuples():
        design = json.loads(row.design)
        params = np.asarray(json.loads(row.controller)["params"])
        per_episode = episode_time(problem, design, params, int(row.length)) / row.length
        replay_time += per_episode * row.physics_steps
    one_core = trained["physics_steps"].sum() / replay_time
    through_ray = steps / run_wall
    busy = rows["wall_s"].sum() / (workers * run_wall)
    got_cpu = rows["cpu_s"].sum() / rows["wall_s"].sum()
    in_actor = (steps / rows["cpu_s"].sum()) / one_core
    print(f"designs trained: {len(trained)} (+{len(rows) - len(trained)} without servos, 0 steps)")
    print(f"Ray start-up (ray.init + {workers} actors): {startup:.1f} s, not in the run's time")
    print(f"run: {steps} physics steps in {run_wall:.1f} s = {through_ray:.0f} steps/s")
    print(
        f"episodes in-process (same designs and controllers): {one_core:.0f} steps/s on one core, "
        f"x {workers} = {workers * one_core:.0f}"
    )
    print(f"run / (episodes x workers) = {through_ray / (workers * one_core):.3f} (target >= 0.9), the product of:")
    print(f"  workers busy with a task:         {busy:.3f} (task wall time / (workers x run time))")
    print(f"  CPU the busy workers got:         {got_cpu:.3f} (task CPU time / task wall time; < 1 under other load)")
    print(f"  steps per CPU second, vs replay:  {in_actor:.3f} (learner, actor and messaging overhead)")
    with_startup = steps / (run_wall + startup)
    print(f"including start-up: {with_startup / (workers * one_core):.3f}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--length", type=int, default=4800, help="episode length for part 1 (default 4800)")
    parser.add_argument("--designs", type=int, default=6, help="random designs besides the chain and the spider")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--ray-steps", type=int, default=120_000, help="total steps per run in part 2 (0: skip)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    part_one(args.length, args.designs, args.repeats, args.seed)
    if args.ray_steps:
        part_two(args.ray_steps, args.workers, args.seed)


if __name__ == "__main__":
    main()
