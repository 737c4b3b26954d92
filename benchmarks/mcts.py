"""The coordinator's CPU per design for RoboGrammar's MCTS ask/tell, with the study's settings.

The search runs on the coordinator (one ask and one tell per design, since
MCTS asks one design at a time), so its cost is coordinator time that no
cluster can hide. Measured as ``benchmarks/grid_plan.py`` measures it: the
study's problem and search parameters (``examples/paper/robogrammar-exp1.yaml``),
search seed 0, each design told a fitness drawn from N(0, 1) (seed 1); CPU
seconds of the process over the designs asked, printed per stretch of the
run, because a later design takes more rollouts (more of them self-collide
or stop unfinished at the depth limit) and the cost per design grows.
Target: under 2 ms per design. ``benchmarks/grid_plan.py --mcts-ms`` takes
the figures printed here, one per stretch.

``--against DIR`` measures another checkout too (its ``DIR/.venv/bin/python``,
e.g. a ``git worktree`` of main before a change), alternating the two
``--repeats`` times so both see the same load on a shared machine.

    .venv/bin/python benchmarks/mcts.py [--designs 200] [--repeats 2] [--against DIR]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve()
STRETCHES = (20, 200, 1000, 5000)  # the stretches' ends: designs 1-20, 21-200, ...


def measure(designs: int) -> list[tuple[int, int, float]]:
    """(first, last, CPU ms per design) per stretch, with the coopt of this interpreter's environment."""
    import numpy as np

    from coopt.envs.registry import make_problem
    from coopt.strategies.search import make_search

    problem = make_problem("robogrammar", {"above_bound": "keep"})  # the paper presets' problem_params
    search = make_search("mcts", problem, np.random.default_rng(0), {})
    rng = np.random.default_rng(1)
    ends = [end for end in STRETCHES if end < designs] + [designs]
    out, asked, first = [], 0, 1
    start = time.process_time()
    for end in ends:
        while asked < end:
            batch = search.ask(0.0)
            asked += len(batch)
            search.tell(list(rng.normal(size=len(batch))))
        now = time.process_time()
        out.append((first, asked, (now - start) / (asked - first + 1) * 1000))
        first, start = asked + 1, now
    return out


def run(python: str, designs: int) -> list[tuple[int, int, float]]:
    """``measure`` in a fresh process of ``python`` (its own environment's coopt, nothing cached)."""
    done = subprocess.run(
        [python, str(HERE), "--measure", "--designs", str(designs)], capture_output=True, text=True, check=True
    )
    return json.loads(done.stdout.splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--designs", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--against", type=Path, help="another checkout with its own .venv, measured alternately")
    parser.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        print(json.dumps(measure(args.designs)))
        return
    sides = {"this checkout": sys.executable}
    if args.against:
        sides[f"{args.against}"] = str(args.against / ".venv" / "bin" / "python")
    results: dict[str, list] = {side: [] for side in sides}
    for _ in range(args.repeats):
        for side, python in sides.items():
            results[side].append(run(python, args.designs))
    for side, repeats in results.items():
        for i, stretch in enumerate(repeats[0]):
            first, last = stretch[0], stretch[1]
            ms = ", ".join(f"{r[i][2]:.2f}" for r in repeats)
            print(f"mcts ask/tell, designs {first}-{last}: {ms} ms per design ({side})")


if __name__ == "__main__":
    main()
