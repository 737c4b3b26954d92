"""PPO learner overhead on Evogym Walker-v0: raw env steps/s vs training steps/s, one core.

Three measurements on the same design, each in a fresh process with one
torch/BLAS thread (as a worker runs), timed in CPU seconds of that process
and repeated in turns, keeping the fastest of each: the machine is shared,
and other load only ever slows a run down:

- raw:   upstream ``gymnasium.make("Walker-v0")`` stepped with random actions;
- sb3:   plain stable-baselines3 PPO ``learn()`` with the study's settings
         (VecNormalize, 128-step rollouts, batch 32, 4 epochs), no evaluations;
- coopt: the ``ppo`` learner's ``train()``: the same PPO, its rollout and
         update computed directly (bit for bit SB3's), plus its chunked
         training, deterministic evaluations and controller snapshots; its
         steps/s counts every charged step (training and evaluation).

Target: coopt / raw >= 0.8 (issue 15; plain SB3 measures 0.5-0.8 here, as
load varies). Also prints the share of coopt's time spent inside the env's
steps, the learner's overhead without the ratio's other term (the policy's
actions need not cost the simulator what uniform random ones do), and each
process's peak RSS (a worker's is about the coopt one).

    .venv/bin/python benchmarks/evogym_learner.py [--updates 25] [--raw-steps 2000] [--repeats 2] [--design-seed 0]
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one core, before numpy
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
LENGTH = 128


def design(seed: int) -> dict:
    import numpy as np

    from coopt.envs.evogym.problem import EvogymProblem

    return EvogymProblem().sample_design(np.random.default_rng(seed))


def measure_raw(body: list, steps: int) -> dict:
    import evogym.envs  # noqa: F401
    import gymnasium as gym
    import numpy as np
    from evogym import get_full_connectivity

    array = np.array(body, dtype=float)
    env = gym.make("Walker-v0", body=array, connections=get_full_connectivity(array))
    rng = np.random.default_rng(0)
    actions = rng.uniform(env.action_space.low, env.action_space.high, (steps, *env.action_space.shape))
    env.reset(seed=0)
    start = time.process_time()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return {"steps": steps, "seconds": time.process_time() - start}


def measure_sb3(body: list, updates: int) -> dict:
    import evogym.envs  # noqa: F401
    import gymnasium as gym
    import numpy as np
    import torch
    from evogym import get_full_connectivity
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(1)
    array = np.array(body, dtype=float)
    connections = get_full_connectivity(array)
    venv = VecNormalize(DummyVecEnv([lambda: gym.make("Walker-v0", body=array, connections=connections)]))
    model = PPO(
        "MlpPolicy",
        venv,
        learning_rate=lambda p: 2.5e-4 * p,
        n_steps=LENGTH,
        batch_size=LENGTH // 4,
        n_epochs=4,
        gamma=0.99,
        gae_lambda=0.95,
        clip_range=0.1,
        ent_coef=0.01,
        vf_coef=0.25,
        seed=0,
        device="cpu",
    )
    start = time.process_time()
    model.learn(updates * LENGTH)
    return {"steps": model.num_timesteps, "seconds": time.process_time() - start}


def measure_coopt(body: list, updates: int) -> dict:
    import gymnasium as gym
    import torch

    from coopt.envs.evogym.problem import EvogymProblem
    from coopt.workers.learners.ppo import PPO

    env_seconds = [0.0]

    class TimedSteps(gym.Wrapper):
        def step(self, action):
            start = time.process_time()
            result = self.env.step(action)
            env_seconds[0] += time.process_time() - start
            return result

    class TimedWalker(EvogymProblem):
        """Walker-v0 with its steps timed: their share of coopt's time is the simulation's, the rest the learner's."""

        def make_env(self, design, length=None):
            return TimedSteps(super().make_env(design))

    # The first Adam in a process imports torch._dynamo (about 2 s): a worker pays
    # it once, not per design, and the sb3 measurement builds its model untimed.
    torch.optim.Adam([torch.zeros(1, requires_grad=True)])
    start = time.process_time()
    *_, outcome = PPO().train(TimedWalker(), {"body": body}, updates, LENGTH, seed=0)
    seconds = time.process_time() - start
    share = env_seconds[0] / seconds
    return {"steps": outcome.steps, "seconds": seconds, "fitness": outcome.fitness, "env_share": share}


MEASURES = {"raw": measure_raw, "sb3": measure_sb3, "coopt": measure_coopt}


def child(kind: str, body: list, amount: int) -> None:
    """Run one measurement in this (fresh) process and print it as JSON on the last line."""
    result = MEASURES[kind](body, amount)
    result["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(result))


def run_child(kind: str, body: list, amount: int) -> dict:
    done = subprocess.run(
        [sys.executable, __file__, "--child", kind, "--body", json.dumps(body), "--amount", str(amount)],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--updates", type=int, default=25, help="PPO updates of 128 steps (sb3 and coopt)")
    parser.add_argument("--raw-steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--design-seed", type=int, default=0)
    parser.add_argument("--child", choices=sorted(MEASURES), help=argparse.SUPPRESS)
    parser.add_argument("--body", help=argparse.SUPPRESS)
    parser.add_argument("--amount", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child, json.loads(args.body), args.amount)
        return
    body = design(args.design_seed)["body"]
    print("design (Walker-v0):", body)
    amounts = {"raw": args.raw_steps, "sb3": args.updates, "coopt": args.updates}
    results: dict[str, dict] = {}
    for _ in range(args.repeats):
        for kind, amount in amounts.items():
            result = run_child(kind, body, amount)
            if kind not in results or result["seconds"] < results[kind]["seconds"]:
                results[kind] = result
    raw_rate = results["raw"]["steps"] / results["raw"]["seconds"]
    print(f"{'':<28}{'steps':>8}{'CPU s':>9}{'steps/s':>9}{'vs raw':>8}{'peak RSS MB':>13}")
    labels = {"raw": "raw Walker-v0", "sb3": "plain SB3 PPO learn()", "coopt": "coopt ppo learner train()"}
    for kind, result in results.items():
        rate = result["steps"] / result["seconds"]
        print(
            f"{labels[kind]:<28}{result['steps']:>8}{result['seconds']:>9.2f}{rate:>9.0f}"
            f"{rate / raw_rate:>8.2f}{result['peak_rss_mb']:>13.0f}"
        )
    ratio = results["coopt"]["steps"] / results["coopt"]["seconds"] / raw_rate
    print(f"learner overhead ratio (coopt / raw): {ratio:.2f}  (target >= 0.8)")
    # The ratio also counts what the actions cost the simulator: the policy's (clipped Gaussian, often at the
    # bounds) are not the raw run's uniform ones. The share of coopt's time inside env.step does not.
    print(f"share of coopt's CPU time in env.step: {results['coopt']['env_share']:.2f}  (the rest is the learner's)")


if __name__ == "__main__":
    main()
