"""gym-rem 2D in coopt (Box2D and pymunk engines) against the study's own gym_rem2D: agreement of fitness.

Runs the same designs with the same 32 controller parameters through the
study's environment (benchmarks/rem2d_reference/study_env.py, in a separate
venv) and through envs/rem2d with ``engine: box2d`` and with ``engine:
pymunk`` at a few solver_iterations values. Per engine it prints Spearman's
rank correlation of the fitnesses (all pairs, random controllers, controllers
trained on Box2D, trained on pymunk), how many fitnesses are bit-identical,
the median |fitness difference|, how many designs build the same number of
joints, and the engine's throughput in simulated steps per second (episodes
only, one process); the study's env's throughput is printed alongside.

Pairs: random designs from upstream's random individual (sample_design) with
uniform random controllers; of them the last ``2 * trained`` get controllers
trained by coopt's CMA-ES (28 episodes), half on each engine, so a trained
gait carries any engine-specific exploit into the comparison.

Not run in CI. The study's code (EtorArza/co-optimization-two-phase; the
comparison is against its commit 0c4a823fa59f0f0eef09649863119088573c09fb,
whose other_repos/gymrem2d/ModularER_2D last changed in 2af9736) is imported
from ``--study`` at run time, under a reference venv with the study's
pybox2d and gym (git-ignored, .cache/rem2d-ref-venv); nothing of the study is
copied into coopt. Set-up once, pasted into a shell at the repository root
(GNU sed; instead of the clone, the GitHub tarball of that commit unpacked
into "$STUDY" does as well):

    STUDY="$PWD/.cache/study"
    git clone https://github.com/EtorArza/co-optimization-two-phase "$STUDY"
    git -C "$STUDY" checkout 0c4a823fa59f0f0eef09649863119088573c09fb
    REF="$PWD/.cache/rem2d-ref-venv"
    python3.11 -m venv "$REF"
    "$REF/bin/pip" install box2d==2.3.10 numpy cloudpickle "setuptools<60" wheel
    "$REF/bin/pip" download --no-deps --no-binary :all: gym==0.21.0 -d "$REF/src"
    tar -xzf "$REF/src/gym-0.21.0.tar.gz" -C "$REF/src"
    sed -i 's/opencv-python>=3[.]/opencv-python>=3/' "$REF/src/gym-0.21.0/setup.py"
    "$REF/bin/pip" install --no-build-isolation --no-deps "$REF/src/gym-0.21.0"
    .venv/bin/python benchmarks/rem2d_reference.py --study "$STUDY" --pairs 4 --trained 1

(the sed: gym 0.21's setup.py asks for "opencv-python>=3.", which today's
packaging rejects). The full comparison:

    .venv/bin/python benchmarks/rem2d_reference.py --study "$STUDY" [--pairs 120] [--trained 20] [--length 424]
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

from coopt.envs.rem2d import Rem2DProblem  # noqa: E402
from coopt.envs.rem2d.controller import N_PARAMS  # noqa: E402
from coopt.envs.rem2d.problem import ENGINES  # noqa: E402
from coopt.workers.learners.cmaes import CMAES  # noqa: E402

REFERENCE_PYTHON = ROOT / ".cache" / "rem2d-ref-venv" / "bin" / "python"
STUDY_COMMIT = "0c4a823fa59f0f0eef09649863119088573c09fb"
FRAMEWORK = Path("other_repos/gymrem2d/ModularER_2D")  # gym_rem2D, in the study's repository
HARNESS = ROOT / "benchmarks" / "rem2d_reference" / "study_env.py"


def make_pairs(n_pairs: int, n_trained: int, length: int, seed: int) -> list[dict]:
    """Designs with random controllers; the last ``2 * n_trained`` trained by CMA-ES, half on each engine."""
    rng = np.random.default_rng(seed)
    trainers = {engine: Rem2DProblem(engine=engine) for engine in ENGINES}
    pairs = []
    for i in range(n_pairs):
        design = trainers["box2d"].sample_design(rng)
        left = n_pairs - i
        if left <= 2 * n_trained:
            engine = "box2d" if left <= n_trained else "pymunk"
            *_, outcome = CMAES().train(trainers[engine], design, 28, length, seed=int(rng.integers(1, 2**31)))
            params, kind = outcome.controller["params"], f"trained {engine}"
        else:
            params, kind = rng.uniform(0.0, 1.0, N_PARAMS).tolist(), "random"
        pairs.append({"design": design, "params": params, "length": length, "kind": kind})
    return pairs


def study_folder(parser: argparse.ArgumentParser, study: Path) -> Path:
    """gym_rem2D's folder in the study's repository unpacked at ``study``; else a usage error naming --study."""
    if not study.is_dir():
        parser.error(
            f"--study {study}: no such folder (the study's repository, unpacked as this module's docstring says)"
        )
    if not (study / FRAMEWORK / "gym_rem2D").is_dir():
        parser.error(
            f"--study {study}: no {FRAMEWORK}/gym_rem2D in it (--study is the root of the study's "
            f"repository, EtorArza/co-optimization-two-phase at {STUDY_COMMIT[:7]})"
        )
    if not REFERENCE_PYTHON.is_file():
        parser.error(f"no reference venv at {REFERENCE_PYTHON.parent.parent} (set up as this module's docstring says)")
    return (study / FRAMEWORK).resolve()


def reference(framework: Path, pairs: list[dict]) -> tuple[list[dict], float]:
    """The study's env's results and the seconds its episodes took."""
    request = {"study": str(framework), "cases": [{k: p[k] for k in ("design", "params", "length")} for p in pairs]}
    out = subprocess.run(  # the harness's stderr is the terminal's: a failure shows its traceback
        [str(REFERENCE_PYTHON), str(HARNESS)], input=json.dumps(request), stdout=subprocess.PIPE, text=True, check=True
    )
    answer = json.loads(out.stdout)
    return answer["results"], answer["seconds"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=120)
    parser.add_argument("--trained", type=int, default=20, help="pairs trained on each engine")
    parser.add_argument("--length", type=int, default=424)
    parser.add_argument("--iterations", type=int, nargs="+", default=[10, 30, 180], help="pymunk solver_iterations")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--study",
        type=Path,
        required=True,
        help=f"the folder where the study's repository is unpacked (commit {STUDY_COMMIT[:7]})",
    )
    args = parser.parse_args()
    framework = study_folder(parser, args.study)

    pairs = make_pairs(args.pairs, args.trained, args.length, args.seed)
    ref, ref_seconds = reference(framework, pairs)
    ref_fitness = np.array([np.nan if r["fitness"] is None else r["fitness"] for r in ref], dtype=float)
    ref_steps = sum(r["steps"] for r in ref)
    kinds = np.array([p["kind"] for p in pairs])
    groups = {"all": kinds == kinds, **{kind: kinds == kind for kind in ("random", "trained box2d", "trained pymunk")}}
    print(f"{len(pairs)} pairs ({(kinds != 'random').sum()} CMA-ES-trained), {args.length} steps")
    print(f"study's env: {ref_steps} steps in {ref_seconds:.1f} s = {ref_steps / ref_seconds:.0f} steps/s")
    print(
        f"{'engine':>14} "
        + " ".join(f"{'rho ' + g:>18}" for g in groups)
        + f" {'identical':>10} {'median |d|':>11} {'same joints':>12} {'steps/s':>8}"
    )
    settings = [("box2d", {"engine": "box2d"})] + [
        (f"pymunk it={n}", {"engine": "pymunk", "solver_iterations": n}) for n in args.iterations
    ]
    for label, params in settings:
        problem = Rem2DProblem(**params)
        start = time.perf_counter()
        ours = [problem.episode(p["design"], np.array(p["params"]), p["length"], 0) for p in pairs]
        elapsed = time.perf_counter() - start
        steps = sum(r.physics_steps for r in ours)
        fitness = np.array([r.fitness for r in ours])
        joints = [len(problem.build_world(p["design"]).joint_modules) for p in pairs]
        same = sum(j == r["joints"] for j, r in zip(joints, ref))
        rho = [spearmanr(fitness[m], ref_fitness[m]).statistic for m in groups.values()]
        identical = int((fitness == ref_fitness).sum())
        dx = np.median(np.abs(fitness - ref_fitness))
        print(
            f"{label:>14} "
            + " ".join(f"{r:>18.3f}" for r in rho)
            + f" {identical:>6}/{len(pairs)} {dx:>11.4f} {same:>8}/{len(pairs)} {steps / elapsed:>8.0f}"
        )


if __name__ == "__main__":
    main()
