"""Throughput of rem2d episodes against raw pymunk stepping of the same robots.

For a few designs sampled with a fixed seed (8-module robots by default) it
measures, in simulation steps per second on one core:

- raw ``space.step``: the assembled world (terrain + robot, motors idle)
  stepped with pymunk's public ``Space.step`` at the same dt and iterations;
  building the world is not timed;
- raw ``cpSpaceStep``: the same, calling Chipmunk's step directly (the floor
  without pymunk's per-step Python bookkeeping, which episodes skip too);
- episode physics: the time those episodes spend in ``World.drive``, i.e.
  Chipmunk's steps along each episode's own trajectory (the compiled loop
  around them adds about 15 function calls a step);
- episode: whole ``Rem2DProblem.episode`` calls - world building, controller,
  instability checks and ground bookkeeping included.

Second section (``--run``): a whole run of the quick spec through real Ray
(engine, ledger, dispatcher, trainer actors) against single-process
training of the same designs x the number of workers - the service's
efficiency (target >= 0.9) - with each worker's busy share, and the peak
RSS of every worker and of the coordinator (target < 500 MB each).

The ratio episode / raw ``space.step`` is the headline (target >= 0.9); it
does not get there. Measured 2026-12-19 on 2 cores shared with other work
(load average 2.3-2.7, so absolute rates are about half a quiet machine's):

    iterations  raw space.step  raw cpSpaceStep  episode physics    episode  ratio
            30          61,127           70,574           49,289     31,136   0.51
           180          15,159           15,940           11,289     10,011   0.66

(main before the compiled loop, same runs: 0.39 at 30 iterations, 23,861
episode steps/s; 0.60-0.64 at 180). The episode physics column caps it: a
walking robot's step costs 1.25-1.45 times a resting one's (contacts made and
broken, more of them), so an episode with no overhead at all would stand at
0.75-0.8. The stepping loop itself costs nothing
measurable (``drive.c``). What is left, per 8-module episode of 424 steps at
30 iterations (about 8.7 ms of physics in that run): building the world
1.15 ms (pymunk's Python objects: 8 bodies and shapes, 21 constraints, about
12 ground segments), the checks every 25 steps 1.1 ms (``body_states``,
``instability``, ``extend_ground``: about 65 us each), the joint targets
0.5 ms, the ground segments added as the robot walks 0.25 ms, freeing the
world 0.17 ms. Getting closer needs those objects built (and the states
read) in C as well.

Run: ``python benchmarks/throughput.py [--iterations 30 180] [--modules 8] [--run]``.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pymunk._chipmunk_cffi import lib  # noqa: E402

from coopt.envs.base import Design  # noqa: E402
from coopt.envs.rem2d import Rem2DProblem  # noqa: E402
from coopt.envs.rem2d.design import random_design  # noqa: E402
from coopt.envs.rem2d.world import DT, World  # noqa: E402


def benchmark_designs(n_designs: int, n_modules: int, seed: int) -> list[Design]:
    """The designs every measurement uses: random trees of exactly ``n_modules`` modules."""
    rng = np.random.default_rng(seed)
    return [random_design(rng, n_modules) for _ in range(n_designs)]


def _best_rate(total_steps: int, run: Callable[[], float], repeats: int) -> float:
    """Steps per second of the fastest of ``repeats`` runs (the least disturbed by other load)."""
    return total_steps / min(run() for _ in range(repeats))


def measure_raw_throughput(
    problem: Rem2DProblem, designs: list[Design], length: int, repeats: int, direct: bool = False
) -> float:
    """Steps/s of stepping each design's world ``length`` times, building excluded."""

    def run() -> float:
        worlds = [problem.build_world(design) for design in designs]
        start = time.perf_counter()
        for world in worlds:
            if direct:
                step, space = lib.cpSpaceStep, world.space._space
                for _ in range(length):
                    step(space, DT)
            else:
                for _ in range(length):
                    world.space.step(DT)
        return time.perf_counter() - start

    return _best_rate(len(designs) * length, run, repeats)


def benchmark_params(problem: Rem2DProblem, designs: list[Design], seed: int) -> list[np.ndarray]:
    """Random controller parameters, one set per design, fixed by ``seed``."""
    rng = np.random.default_rng(seed)
    return [rng.uniform(0.0, 1.0, problem.n_params(design)) for design in designs]


def measure_episode_throughput(
    problem: Rem2DProblem, designs: list[Design], length: int, repeats: int, seed: int
) -> float:
    """Steps/s of full episodes with random controller parameters (fixed by ``seed``)."""
    params = benchmark_params(problem, designs, seed)

    def run() -> float:
        start = time.perf_counter()
        steps = sum(problem.episode(design, x, length, seed).physics_steps for design, x in zip(designs, params))
        elapsed = time.perf_counter() - start
        if steps != len(designs) * length:
            raise RuntimeError("an episode stopped early; the benchmark designs must be stable")
        return elapsed

    return _best_rate(len(designs) * length, run, repeats)


class _TimedDrive:
    """A pymunk world whose ``drive`` calls add their time to ``problem.drive_seconds``."""

    def __init__(self, world: World, problem: _TimedRem2D) -> None:
        self.world, self.problem, self.joint_modules = world, problem, world.joint_modules

    def drive(self, targets: np.ndarray, gain: float) -> list[float]:
        start = time.perf_counter()
        xs = self.world.drive(targets, gain)
        self.problem.drive_seconds += time.perf_counter() - start
        return xs

    def body_states(self) -> np.ndarray:
        return self.world.body_states()

    def extend_ground(self, states: np.ndarray, steps: int) -> None:
        self.world.extend_ground(states, steps)


class _TimedRem2D(Rem2DProblem):
    """The problem, its episodes unchanged, with the time of every world's ``drive`` summed."""

    drive_seconds = 0.0

    def build_world(self, design: Design) -> _TimedDrive:  # type: ignore[override]
        return _TimedDrive(super().build_world(design), self)


def measure_episode_physics(
    problem: Rem2DProblem, designs: list[Design], length: int, repeats: int, seed: int
) -> float:
    """Steps/s of the same episodes' stepping alone: the time in ``World.drive``.

    That is Chipmunk's steps along the episode's own trajectory (the compiled
    loop around them adds about 15 function calls a step), so it prices the
    physics of a moving robot, against which the raw rates price a robot at rest.
    """
    params = benchmark_params(problem, designs, seed)
    timed = _TimedRem2D(engine="pymunk", solver_iterations=problem.params.solver_iterations)

    def run() -> float:
        timed.drive_seconds = 0.0
        for design, x in zip(designs, params):
            timed.episode(design, x, length, seed)
        return timed.drive_seconds

    return _best_rate(len(designs) * length, run, repeats)


def print_episode_section(iterations: list[int], designs: list[Design], length: int, repeats: int, seed: int) -> None:
    print(f"rem2d episodes vs raw pymunk: {len(designs)} designs, {length} steps each, best of {repeats}")
    print(
        f"{'iterations':>10} {'raw space.step':>15} {'raw cpSpaceStep':>16} {'episode physics':>16} {'episode':>10} {'ratio':>6}"
    )
    for n in iterations:
        problem = Rem2DProblem(engine="pymunk", solver_iterations=n)
        raw = direct = physics = episode = 0.0
        # Interleaved rounds, so that load from other processes hits all four alike.
        for _ in range(repeats):
            raw = max(raw, measure_raw_throughput(problem, designs, length, 1))
            direct = max(direct, measure_raw_throughput(problem, designs, length, 1, direct=True))
            physics = max(physics, measure_episode_physics(problem, designs, length, 1, seed))
            episode = max(episode, measure_episode_throughput(problem, designs, length, 1, seed))
        print(f"{n:>10} {raw:>15,.0f} {direct:>16,.0f} {physics:>16,.0f} {episode:>10,.0f} {episode / raw:>6.2f}")
    print("(steps/s on one core; ratio = episode / raw space.step)")


def peak_rss_mb() -> float:
    """Peak resident set of this process (the coordinator), in MB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def print_run_section(spec_path: Path, workers: int, total_steps: int | None) -> None:
    """A whole run through Ray vs single-process training of the same designs x workers."""
    import json
    import tempfile

    import yaml

    from coopt.services.experiment.engine import ExperimentEngine
    from coopt.services.experiment.runner import drive
    from coopt.services.experiment.spec import validate
    from coopt.services.storage.store import ExperimentStore
    from coopt.workers.actor import Trainer
    from coopt.workers.protocol import Task

    data = yaml.safe_load(spec_path.read_text())
    if total_steps:
        data["total_steps"] = total_steps
    experiment = validate(data)
    with tempfile.TemporaryDirectory() as tmp:
        store = ExperimentStore(Path(tmp) / "state.sqlite")
        done = drive(ExperimentEngine(experiment, store), workers=workers)
        coordinator_rss = peak_rss_mb()
        rows = store.evaluations_table().to_pylist()
    elapsed, n_workers = done.seconds, len(done.workers)
    steps = sum(r["steps"] for r in rows)
    service = steps / elapsed

    # The same trainings, one after the other in this process: what `workers`
    # cores would do with no coordinator, no Ray and no idle time.
    sample = rows[:: max(1, len(rows) // 40)]
    trainer = Trainer("baseline")
    start, sampled = time.process_time(), 0
    for r in sample:
        task = Task(
            r["task_id"],
            r["run_id"],
            experiment.spec.problem,
            experiment.problem_params,
            experiment.learner,
            experiment.learner_params,
            r["phase"],
            r["design_id"],
            json.loads(r["design"]),
            r["quantity"],
            r["length"],
            r["steps"],
            0,
        )
        sampled += list(trainer.train(task))[-1].steps
    single = sampled / (time.process_time() - start)

    print(f"\nwhole run of {spec_path.name} ({len(experiment.runs)} runs, {steps:,} steps) on {n_workers} workers")
    print(f"{'through Ray (steps/s)':<40}{service:>12,.0f}")
    print(f"{'single process x workers (steps/s)':<40}{single * n_workers:>12,.0f}")
    print(f"{'efficiency (target >= 0.9)':<40}{service / (single * n_workers):>12.2f}")
    for w in done.workers:
        print(f"{w.worker + ' busy share / peak RSS (MB)':<40}{w.busy_fraction:>12.2f}{w.peak_rss_mb:>10.0f}")
    print(f"{'coordinator peak RSS (MB)':<40}{coordinator_rss:>12.0f}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, nargs="+", default=[Rem2DProblem().params.solver_iterations])
    parser.add_argument("--designs", type=int, default=5, help="number of sampled designs")
    parser.add_argument("--modules", type=int, default=8, help="modules per sampled design")
    parser.add_argument("--length", type=int, default=Rem2DProblem.default_length, help="steps per episode")
    parser.add_argument("--repeats", type=int, default=5, help="runs per measurement; the best counts")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--run", action="store_true", help="also time a whole run through Ray")
    parser.add_argument("--spec", type=Path, default=Path(__file__).parents[1] / "examples" / "quick-rem2d.yaml")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--total-steps", type=int, default=None, help="override the spec's total_steps")
    args = parser.parse_args(argv)
    designs = benchmark_designs(args.designs, args.modules, args.seed)
    print_episode_section(args.iterations, designs, args.length, args.repeats, args.seed)
    if args.run:
        print_run_section(args.spec, args.workers, args.total_steps)


if __name__ == "__main__":
    main()
