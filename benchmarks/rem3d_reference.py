"""gym-rem 3D in coopt against the study's own gym-rem 3D env: the same bodies, the same fitness?

Bodies: random designs (the study's random individual, ``sample_design``),
half at rotation 0 as the study draws them and half with every module's
rotation drawn uniformly; each is assembled by coopt (envs/rem3d, built in
pybullet) and by the study's ``ModularEnv.reset``
(benchmarks/rem3d_reference/study_env.py). It prints how many bodies have
the same links with every link's world position within 1 cm and the same
joint axes, and the largest position difference.

Fitness: design/controller pairs (random designs whose genome has servos,
uniform random controller parameters) run for ``--length`` steps, plus
``--full`` pairs of ``--full-length`` steps, through ``Rem3DProblem.episode``
and the study's ``modular_er.eval._evaluate_individual``; it prints
Spearman's rank correlation, how many fitnesses are bit-identical and the
largest |difference|.

Not run in CI. The study's code (EtorArza/co-optimization-two-phase; the
comparison is against its commit 0c4a823fa59f0f0eef09649863119088573c09fb,
whose other_repos/jorgenrem last changed in 0bb4088) is imported from
``--study`` at run time, under coopt's venv (no licence: nothing of it is
copied into coopt). Set-up once, pasted into a shell at the repository root
(instead of the clone, the GitHub tarball of that commit unpacked into
"$STUDY" does as well; the checkout benchmarks/rem2d_reference.py uses
serves here too):

    STUDY="$PWD/.cache/study"
    git clone https://github.com/EtorArza/co-optimization-two-phase "$STUDY"
    git -C "$STUDY" checkout 0c4a823fa59f0f0eef09649863119088573c09fb
    .venv/bin/python benchmarks/rem3d_reference.py --study "$STUDY" --bodies 4 --pairs 4 --full 0

The full comparison:

    .venv/bin/python benchmarks/rem3d_reference.py --study "$STUDY" [--bodies 120] [--pairs 50] [--length 480] [--full 4]

``--task`` compares on one of gym-rem's arenas instead of the flat env (envs/rem3d/arena.py;
its heightmap fetched first with scripts/fetch_gym_rem_heightmaps.py --study "$STUDY"): coopt's
``Rem3DProblem(task=...)`` against the study's episode on that arena's env
(benchmarks/rem3d_reference/study_env.py says how, since the study's eval only ever makes the flat one).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pybullet as pb
from scipy.stats import spearmanr

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from coopt.envs.base import Design  # noqa: E402
from coopt.envs.rem3d.arena import STUDY_TASK, TASKS  # noqa: E402
from coopt.envs.rem3d.design import ROTATIONS, sample_design  # noqa: E402
from coopt.envs.rem3d.problem import Rem3DProblem  # noqa: E402

HERE = Path(__file__).resolve().parent
STUDY_COMMIT = "0c4a823fa59f0f0eef09649863119088573c09fb"
FRAMEWORK = Path("other_repos/jorgenrem")  # gym_rem and modular_er, in the study's repository
TOLERANCE = 0.01  # m


def rotated(design: Design, rng: np.random.Generator) -> Design:
    """A copy with every module's rotation drawn uniformly."""
    return {
        "module": design["module"],
        "rotation": int(rng.integers(ROTATIONS)),
        "children": {site: rotated(child, rng) for site, child in design["children"].items()},
    }


def coopt_body(problem: Rem3DProblem, design: Design) -> dict:
    """Links and joint axes of coopt's pybullet body, measured as the reference side measures the study's."""
    robot = problem.build_robot(design)
    client, uid = robot.client, robot.body
    links = [list(pb.getBasePositionAndOrientation(uid, physicsClientId=client)[0])]
    axes: list[list[float] | None] = [None]
    for joint in range(pb.getNumJoints(uid, physicsClientId=client)):
        state = pb.getLinkState(uid, joint, physicsClientId=client)
        links.append(list(state[0]))
        info = pb.getJointInfo(uid, joint, physicsClientId=client)
        if info[2] == pb.JOINT_REVOLUTE:
            rotation = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
            axes.append((rotation @ np.array(info[13])).tolist())
        else:
            axes.append(None)
    return {"links": links, "axes": axes}


def same_body(a: dict, b: dict) -> tuple[bool, float]:
    """Whether two measured bodies match (links within TOLERANCE, same joint axes), and the worst link gap."""
    if len(a["links"]) != len(b["links"]) or [x is None for x in a["axes"]] != [x is None for x in b["axes"]]:
        return False, float("inf")
    gap = float(np.max(np.linalg.norm(np.array(a["links"]) - np.array(b["links"]), axis=1)))
    axes = all(x is None or abs(abs(float(np.dot(x, y))) - 1.0) < 1e-6 for x, y in zip(a["axes"], b["axes"]))
    return gap <= TOLERANCE and axes, gap


def study_folder(parser: argparse.ArgumentParser, study: Path) -> Path:
    """gym-rem 3D's folder in the study's repository unpacked at ``study``; else a usage error naming --study."""
    if not study.is_dir():
        parser.error(
            f"--study {study}: no such folder (the study's repository, unpacked as this module's docstring says)"
        )
    if not all((study / FRAMEWORK / name).is_dir() for name in ("gym_rem", "modular_er")):
        parser.error(
            f"--study {study}: no {FRAMEWORK}/gym_rem and modular_er in it (--study is the root of the "
            f"study's repository, EtorArza/co-optimization-two-phase at {STUDY_COMMIT[:7]})"
        )
    return (study / FRAMEWORK).resolve()


def reference(framework: Path, task: str, bodies: list[Design], episodes: list[dict]) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "reference.json"
        request = {"study": str(framework), "out": str(out), "task": task, "bodies": bodies, "episodes": episodes}
        subprocess.run(
            [sys.executable, str(HERE / "rem3d_reference" / "study_env.py")],
            input=json.dumps(request),
            text=True,
            check=True,
            stdout=subprocess.DEVNULL,  # its stderr: the terminal's
        )
        return json.loads(out.read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bodies", type=int, default=120)
    parser.add_argument("--pairs", type=int, default=50)
    parser.add_argument("--length", type=int, default=480)
    parser.add_argument("--full", type=int, default=4)
    parser.add_argument("--full-length", type=int, default=Rem3DProblem.default_length)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--study",
        type=Path,
        required=True,
        help=f"the folder where the study's repository is unpacked (commit {STUDY_COMMIT[:7]})",
    )
    parser.add_argument("--task", choices=TASKS, default=STUDY_TASK, help="the gym-rem 3D env (default: the flat one)")
    args = parser.parse_args()
    framework = study_folder(parser, args.study)
    problem = Rem3DProblem(task=args.task)
    print("task:", args.task)
    rng = np.random.default_rng(args.seed)
    bodies = [sample_design(rng) for _ in range(args.bodies)]
    bodies = [design if i < args.bodies // 2 else rotated(design, rng) for i, design in enumerate(bodies)]
    episodes = []
    while len(episodes) < args.pairs + args.full:
        design = sample_design(rng)
        if len(episodes) % 2:
            design = rotated(design, rng)
        n = problem.n_params(design)
        if n:
            length = args.length if len(episodes) < args.pairs else args.full_length
            episodes.append({"design": design, "params": rng.uniform(0.0, 1.0, n).tolist(), "length": length})
    ref = reference(framework, args.task, bodies, episodes)

    half = args.bodies // 2
    for label, chunk in (("rotation 0", slice(0, half)), ("random rotations", slice(half, None))):
        results = [same_body(coopt_body(problem, d), r) for d, r in zip(bodies[chunk], ref["bodies"][chunk])]
        matched = sum(ok for ok, _ in results)
        gaps = [gap for _, gap in results if np.isfinite(gap)]
        print(
            f"bodies, {label}: {matched}/{len(results)} match to {TOLERANCE * 100:g} cm "
            f"(largest link gap among same-shaped bodies {max(gaps, default=0.0):.2e} m; "
            f"{len(results) - len(gaps)} differ in links or joints)"
        )

    start = time.process_time()
    ours = [problem.episode(e["design"], np.array(e["params"]), e["length"], seed=0).fitness for e in episodes]
    seconds = time.process_time() - start
    theirs = [r["fitness"] for r in ref["episodes"]]
    for label, chunk in (
        (f"{args.length} steps", slice(0, args.pairs)),
        (f"{args.full_length} steps", slice(args.pairs, None)),
    ):
        a, b = np.array(ours[chunk]), np.array(theirs[chunk])
        if len(a) == 0:
            continue
        rho = spearmanr(a, b).statistic if len(a) > 2 else float("nan")
        print(
            f"fitness, {label}: {len(a)} pairs, Spearman {rho:.4f}, bit-identical {int(np.sum(a == b))}, "
            f"largest |difference| {np.max(np.abs(a - b)):.3g}"
        )
    steps = sum(e["length"] for e in episodes)
    print(f"episode CPU time: coopt {seconds:.1f} s, study {ref['seconds']:.1f} s ({steps} steps each)")


if __name__ == "__main__":
    main()
