"""Physics steps/s of the MPPI learner against raw ``mujoco.rollout`` of the same model and batch.

Sampling, filtering, weighting and bookkeeping must not dominate: target
ratio MPPI / raw >= 0.8, with 1 and with 2 rollout threads. The raw figure
is the time spent inside ``mujoco.rollout`` during a training (so: the same
model, states and batches); the MPPI figure is the whole training (first
update, then ``length`` control steps) over its wall time.

    .venv/bin/python benchmarks/mppi.py [--design quadruped] [--samples 64] [--length 32] [--repeats 3]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from mujoco import rollout

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from coopt.envs.robogrammar import designs  # noqa: E402
from coopt.envs.robogrammar.problem import RoboGrammarProblem  # noqa: E402
from coopt.workers.learners.mppi import MPPI  # noqa: E402

DESIGNS = {"snake": designs.SNAKE, "quadruped": designs.QUADRUPED, "insect": designs.INSECT}


class RolloutClock:
    """Adds up the wall time spent inside ``mujoco.rollout.Rollout.rollout`` while active.

    The MPPI learner rolls out through a ``Rollout`` pool, so this measures
    raw ``mujoco.rollout`` on exactly the model, states and batches of a
    training, with no copy of the learner's logic here.
    """

    def __init__(self) -> None:
        self.seconds = 0.0
        self._original = rollout.Rollout.rollout

    def __enter__(self) -> RolloutClock:
        original = self._original

        def timed(pool, *args, **kwargs):
            start = time.perf_counter()
            try:
                return original(pool, *args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - start

        rollout.Rollout.rollout = timed
        return self

    def __exit__(self, *exc) -> None:
        rollout.Rollout.rollout = self._original


def measure(problem: RoboGrammarProblem, design: dict, threads: int, samples: int, length: int, seed: int):
    """(raw rollout steps/s, MPPI steps/s, outcome) of one training."""
    with RolloutClock() as clock:
        start = time.perf_counter()
        *_, outcome = MPPI(threads=threads, first_samples=samples).train(problem, design, samples, length, seed)
        wall = time.perf_counter() - start
    return outcome.physics_steps / clock.seconds, outcome.physics_steps / wall, outcome


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design", choices=sorted(DESIGNS), default="quadruped")
    parser.add_argument("--samples", type=int, default=64)
    parser.add_argument("--length", type=int, default=32, help="control steps per MPPI training")
    parser.add_argument("--repeats", type=int, default=3, help="best of this many runs (seeds 0, 1, ...)")
    args = parser.parse_args()

    problem = RoboGrammarProblem()
    design = {"rules": DESIGNS[args.design]}
    complexity = problem.complexity(design)
    print(
        f"design {args.design}: {complexity.detail['links']} links, {complexity.value} dof; "
        f"{args.samples} samples x 16 control steps x {problem.params.substeps} substeps per update"
    )
    print(f"{'threads':>7} {'raw rollout':>14} {'MPPI':>14} {'MPPI/raw':>9}")
    rates = {}
    for threads in (1, 2):
        runs = [measure(problem, design, threads, args.samples, args.length, seed) for seed in range(args.repeats)]
        raw, mppi, outcome = max(runs, key=lambda run: run[1])  # best of: the machine may be shared
        rates[threads] = (raw, mppi)
        print(f"{threads:>7} {raw:>12,.0f}/s {mppi:>12,.0f}/s {mppi / raw:>9.2f}")
    print(f"2 threads vs 1: raw x{rates[2][0] / rates[1][0]:.2f}, MPPI x{rates[2][1] / rates[1][1]:.2f}")
    full = 512 * 16 * problem.params.substeps + 128 * (64 * 16 + 1) * problem.params.substeps
    print(
        f"a full-budget design ({full:,} physics steps) at the 2-thread MPPI rate: {full / rates[2][1]:.0f} s "
        f"(last fitness {outcome.fitness:.3f})"
    )


if __name__ == "__main__":
    main()
