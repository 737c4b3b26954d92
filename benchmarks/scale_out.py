"""Scale-out: the same spec on one node with 1 CPU, then on two nodes with 1 CPU each.

Both clusters are real (``ray start --head`` and ``ray start --address`` on
this machine, see workers/local_cluster.py); the coordinator joins each with
``--ray-address`` semantics in a child process and times only the dispatch
loop, so Ray's start-up is not counted. Target: throughput ratio >= 1.8.

Each task trains one design at full budget (32 episodes of 424 steps, about
0.2 s): on a 2-core machine the coordinator and Ray's own processes share the
cores with the two trainers, and much shorter tasks (0.05 s) make their
per-task work visible in the ratio (measured here: 1.5 at budget 0.25).

    .venv/bin/python benchmarks/scale_out.py [--total-steps 400000]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def spec(total_steps: int) -> dict:
    return {
        "name": "scale-out",
        "problem": "rem2d",
        "total_steps": total_steps,
        "seeds": [1, 2],
        "strategies": [{"name": "single_phase", "budget_per_design": 1.0}],
        "problem_params": {"quantity": 32, "length": 424},
        "search_params": {"population": 20},
    }


def measure(address: str, total_steps: int) -> dict:
    """Run the spec on the cluster at ``address``; steps per second of the dispatch loop."""
    from coopt.services.experiment.engine import ExperimentEngine
    from coopt.services.experiment.runner import drive
    from coopt.services.experiment.spec import validate
    from coopt.services.storage.store import ExperimentStore

    experiment = validate(spec(total_steps))
    with tempfile.TemporaryDirectory() as tmp:
        store = ExperimentStore(Path(tmp) / "state.sqlite")
        done = drive(ExperimentEngine(experiment, store), ray_address=address)
        steps = sum(store.balance(run.run_id).used_total for run in experiment.runs)
    nodes = len({w.node_id for w in done.workers})
    return {
        "steps": steps,
        "seconds": done.seconds,
        "steps_per_s": steps / done.seconds,
        "nodes": nodes,
        "workers": len(done.workers),
    }


def on_cluster(nodes: int, total_steps: int) -> dict:
    from coopt.workers.local_cluster import LocalCluster

    with LocalCluster(head_cpus=1) as cluster:
        for _ in range(nodes - 1):
            cluster.add_node(cpus=1)
        cluster.wait_for_cpus(nodes)
        out = subprocess.run(
            [sys.executable, __file__, "--measure", cluster.address, "--total-steps", str(total_steps)],
            capture_output=True,
            text=True,
            check=True,
            env=cluster.env,
        ).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--total-steps", type=int, default=400_000)
    parser.add_argument("--measure", metavar="ADDRESS", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        print(json.dumps(measure(args.measure, args.total_steps)))
        return
    one = on_cluster(1, args.total_steps)
    two = on_cluster(2, args.total_steps)
    print(f"{'cluster':<22}{'steps':>10}{'seconds':>10}{'steps/s':>10}")
    for name, r in (("1 node x 1 CPU", one), ("2 nodes x 1 CPU", two)):
        print(f"{name:<22}{r['steps']:>10}{r['seconds']:>10.1f}{r['steps_per_s']:>10.0f}")
    print(f"throughput ratio (2 nodes / 1 node): {two['steps_per_s'] / one['steps_per_s']:.2f}  (target >= 1.8)")


if __name__ == "__main__":
    main()
