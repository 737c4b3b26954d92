"""What rendering a design costs: one core's seconds to render each problem's default episode at the default size.

For each problem, one sampled design driven by a controller of the shape its
learner trains (gym-rem 2D and 3D: random sinusoid parameters through the
problem's ``controller_targets``; RoboGrammar: smooth random joint targets;
Evogym: sinusoid actuator targets), the problem's default episode (rem2d 424
steps, rem3d 4,800, Evogym's Walker-v0 500, RoboGrammar 128 control steps)
is played three ways, in CPU seconds of this process (``time.process_time``),
the fastest of ``--repeats`` (the machine is shared; load only slows a run):

- plain: the view without a render mode (what training's simulation costs);
- render: the view with ``render_mode="rgb_array"`` at 480 x 320, a frame at
  25 fps of simulated time (``services.render.play``, as ``coopt render``);
- gif: writing those frames as the GIF ``coopt render`` writes.

Targets (issue 21): gym-rem 2D and RoboGrammar under 10 s, gym-rem 3D and
Evogym under 30 s, for render + gif.

    .venv/bin/python benchmarks/render.py [--repeats 2] [--problems rem2d,rem3d,evogym,robogrammar]
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one core, before numpy
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from coopt.envs.registry import make_problem  # noqa: E402
from coopt.services.render import DEFAULT_FPS, play, write  # noqa: E402
from coopt.workers.learners.base import Policy  # noqa: E402

PROBLEMS = ("rem2d", "rem3d", "evogym", "robogrammar")
TARGETS = {"rem2d": 10.0, "robogrammar": 10.0, "rem3d": 30.0, "evogym": 30.0}


def case(name: str, seed: int = 0):
    """The problem, a design and a policy of its learner's shape, for its default episode."""
    problem = make_problem(name, {})
    rng = np.random.default_rng(seed)
    while True:
        design = problem.sample_design(rng)
        if name == "rem3d" and problem.n_params(design) == 0:
            continue
        if name == "robogrammar" and problem.rollout_model(design).model.nu == 0:
            continue
        break
    length = problem.episode_cap if name == "evogym" else problem.default_length
    if name in ("rem2d", "rem3d"):
        targets = problem.controller_targets(design, rng.random(problem.n_params(design)), length)
        return problem, design, Policy(lambda observation, step: targets[step], length)
    env = problem.make_env(design, length)
    low, high = env.action_space.low, env.action_space.high
    env.close()
    phase = rng.uniform(0, 2 * np.pi, low.size)
    every = 0.1 if name == "evogym" else 0.3  # radians per step: about a 1.3 s period either way
    steps = np.arange(length)[:, None] * every + phase
    actions = (low + high) / 2 + (high - low) / 2 * 0.8 * np.sin(steps)
    return problem, design, Policy(lambda observation, step: actions[step], length)


def measure(name: str, repeats: int) -> dict[str, float]:
    problem, design, policy = case(name)
    best: dict[str, float] = {}
    for _ in range(repeats):
        env = problem.make_env(design, policy.length)
        start = time.process_time()
        observation, _ = env.reset(seed=0)
        for step in range(policy.length):
            observation, _, terminated, truncated, _ = env.step(policy.act(observation, step))
            if terminated or truncated:
                break
        plain = time.process_time() - start
        env.close()
        env = problem.make_env(design, policy.length, render_mode="rgb_array")
        start = time.process_time()
        played = play(env, policy, DEFAULT_FPS)
        rendered = time.process_time() - start
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "episode.gif"
            start = time.process_time()
            write(played, path)
            gif = time.process_time() - start
            size = path.stat().st_size
        for key, value in (("plain", plain), ("render", rendered), ("gif", gif)):
            best[key] = min(best.get(key, np.inf), value)
        best.update(steps=played.steps, frames=len(played.frames), fps=played.fps, megabytes=size / 1e6)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--problems", default=",".join(PROBLEMS))
    args = parser.parse_args()
    print("| problem | steps | frames (fps) | plain s | render s | gif s | render + gif s | target s | GIF MB |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in args.problems.split(","):
        m = measure(name, args.repeats)
        total = m["render"] + m["gif"]
        print(
            f"| {name} | {m['steps']:,.0f} | {m['frames']:.0f} ({m['fps']:.3g}) | {m['plain']:.2f} | {m['render']:.2f}"
            f" | {m['gif']:.2f} | {total:.1f} | {TARGETS[name]:g} | {m['megabytes']:.1f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
