"""gym-rem 2D in coopt (pymunk) against the study's own gym_rem2D (Box2D): rank agreement of fitness.

Runs the same designs with the same 32 controller parameters through
envs/rem2d and through the study's environment (benchmarks/rem2d_reference/
study_env.py, in a separate venv), and prints Spearman's rank correlation of
the fitnesses for a few pymunk solver_iterations values, plus how many
designs build the same number of joints in both.

Pairs: random designs from upstream's random individual (sample_design) with
uniform random controllers, and some of them with controllers trained by
coopt's CMA-ES (on pymunk at the default iterations, so a trained gait
carries any pymunk-specific exploit into the comparison).

Not run in CI. The reference venv (git-ignored), once:

    apt-get install -y swig
    python3.11 -m venv .cache/rem2d-ref-venv
    .cache/rem2d-ref-venv/bin/pip install box2d==2.3.10 numpy cloudpickle "setuptools<60" wheel
    pip download --no-deps --no-binary :all: gym==0.21.0   # then in the unpacked sdist:
    sed -i 's/opencv-python>=3\\./opencv-python>=3/' setup.py
    .cache/rem2d-ref-venv/bin/pip install --no-build-isolation --no-deps .

Usage: .venv/bin/python benchmarks/rem2d_reference.py [--pairs 100] [--trained 20] [--length 424]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from envs.rem2d import Rem2DProblem  # noqa: E402
from envs.rem2d.controller import N_PARAMS  # noqa: E402
from workers.learners.cmaes import CMAES  # noqa: E402

REFERENCE_PYTHON = ROOT / ".cache" / "rem2d-ref-venv" / "bin" / "python"
STUDY = Path("/work/study/other_repos/gymrem2d/ModularER_2D")
HARNESS = ROOT / "benchmarks" / "rem2d_reference" / "study_env.py"


def make_pairs(n_pairs: int, n_trained: int, length: int, seed: int) -> list[dict]:
    """Designs with random controllers; the last ``n_trained`` with CMA-ES-trained ones."""
    rng = np.random.default_rng(seed)
    problem = Rem2DProblem()
    pairs = []
    for i in range(n_pairs):
        design = problem.sample_design(rng)
        if i >= n_pairs - n_trained:
            *_, outcome = CMAES().train(problem, design, 28, length, seed=int(rng.integers(1, 2**31)))
            params, kind = outcome.controller["params"], "trained"
        else:
            params, kind = rng.uniform(0.0, 1.0, N_PARAMS).tolist(), "random"
        pairs.append({"design": design, "params": params, "length": length, "kind": kind})
    return pairs


def reference(pairs: list[dict]) -> list[dict]:
    request = {"study": str(STUDY), "cases": [{k: p[k] for k in ("design", "params", "length")} for p in pairs]}
    out = subprocess.run(
        [str(REFERENCE_PYTHON), str(HARNESS)], input=json.dumps(request), capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout)["results"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=100)
    parser.add_argument("--trained", type=int, default=20)
    parser.add_argument("--length", type=int, default=424)
    parser.add_argument("--iterations", type=int, nargs="+", default=[10, 20, 30, 60, 180])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    pairs = make_pairs(args.pairs, args.trained, args.length, args.seed)
    start = time.perf_counter()
    ref = reference(pairs)
    box2d_s = time.perf_counter() - start
    ref_fitness = np.array([r["fitness"] for r in ref], dtype=float)
    kinds = np.array([p["kind"] for p in pairs])
    print(f"{len(pairs)} pairs ({(kinds == 'trained').sum()} CMA-ES-trained), {args.length} steps; "
          f"Box2D reference {box2d_s:.1f} s")
    print(f"{'iterations':>10} {'spearman all':>13} {'random':>8} {'trained':>8} "
          f"{'same joints':>12} {'median |dx|':>12} {'pymunk s':>9}")
    for n in args.iterations:
        problem = Rem2DProblem(solver_iterations=n)
        start = time.perf_counter()
        ours = [problem.episode(p["design"], np.array(p["params"]), p["length"], 0) for p in pairs]
        elapsed = time.perf_counter() - start
        fitness = np.array([r.fitness for r in ours])
        joints = [len(problem.build_world(p["design"]).motors) for p in pairs]
        same = sum(j == r["joints"] for j, r in zip(joints, ref))
        rho = [spearmanr(fitness[m], ref_fitness[m]).statistic for m in (kinds == kinds, kinds == "random", kinds == "trained")]
        dx = np.median(np.abs(fitness - ref_fitness))
        print(f"{n:>10} {rho[0]:>13.3f} {rho[1]:>8.3f} {rho[2]:>8.3f} {same:>8}/{len(pairs)} {dx:>12.3f} {elapsed:>9.1f}")


if __name__ == "__main__":
    main()
