"""The ``coopt`` command line: run an experiment to completion, redraw its report, render what it
found, serve the coordinator, and submit to it or ask it how things stand."""

from __future__ import annotations

import argparse
import ipaddress
import json
import logging
import os
import signal
import sys
import warnings
from pathlib import Path
from typing import Any

from coopt.services.analysis import FIGURES_FOLDER, LOG_NAME, SUMMARY_NAME
from coopt.services.client.client import DEFAULT_URL, ClientError, CooptClient
from coopt.services.experiment.spec import ALLOW_MODULE_PLUGINS, Experiment, SpecError, load_spec_file
from coopt.services.server.schemas import Limits
from coopt.services.storage.writer_lock import FolderLocked
from coopt.workers.errors import RayClusterError, RayClusterLost

EXIT_BAD_INPUT = 2
EXIT_CLUSTER_LOST = 3  # the Ray cluster went away mid-run; the same command resumes it


def main(argv: list[str] | None = None) -> int:
    _import_from_working_directory()
    parser = _parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.command(args)
    except RayClusterLost as err:
        print(f"coopt: error: {err}", file=sys.stderr)
        return EXIT_CLUSTER_LOST
    except (SpecError, ClientError, RayClusterError, FolderLocked) as err:
        print(f"coopt: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _import_from_working_directory() -> None:
    """Put the working directory first on the import path, as ``python -m`` does, so a spec's
    ``problem: my_module:MyProblem`` imports ``my_module.py`` from where ``coopt`` was started (a console
    script's path starts at its own bin/ instead). Local Ray workers get the driver's working
    directory on their path too; on a cluster see the README's "Add your own problem"."""
    cwd = os.getcwd()
    if cwd not in sys.path:
        sys.path.insert(0, cwd)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="coopt", description="Co-optimise robot design and control under a fixed budget of simulation steps."
    )
    sub = parser.add_subparsers(required=True, metavar="COMMAND")

    run = sub.add_parser("run", help="run an experiment spec to completion")
    run.add_argument("spec", type=Path, help="experiment spec, YAML or JSON")
    run.add_argument("--out", type=Path, default=Path("runs"), help="output folder (default: runs/)")
    run.add_argument("--workers", type=_positive, default=None, help="trainer actors (default: all CPUs)")
    run.add_argument("--ray-address", default=None, help="join this Ray cluster instead of starting one")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(command=_run)

    report = sub.add_parser("report", help="redraw an experiment's figures and summary from its Parquet log")
    report.add_argument("experiment_dir", type=Path)
    report.add_argument("--confidence", type=float, default=None, help="of the bootstrap bands (default 0.95)")
    report.add_argument("--resamples", type=_positive, default=2000)
    report.add_argument(
        "--coverage", type=float, default=None, help="share of seeds a curve point needs (default 0.75)"
    )
    report.add_argument("--format", default="png", help="comma-separated: png,svg,pdf")
    report.add_argument(
        "--reconstruct-retrain-end",
        action="store_true",
        help="also draw retrain_end rebuilt offline from retrain_every_new_best runs (the study's way)",
    )
    report.add_argument(
        "--as-study",
        action="store_true",
        help="draw the figures and summary as the study's plot_src.py computed them, into DIR/as_study/",
    )
    report.add_argument(
        "--designs",
        action="store_true",
        help="also draw figures/designs: stills of each configuration's best design and of one run's new bests,"
        " each replayed in its simulator (seconds per design)",
    )
    report.add_argument(
        "--designs-run", default=None, help="the run whose new bests --designs shows (default: the best design's)"
    )
    report.set_defaults(command=_report)

    render = sub.add_parser(
        "render",
        help="replay a logged design with its logged controller and write its episode as a GIF (or a PNG still)",
    )
    render.add_argument("experiment_dir", type=Path)
    render.add_argument("--run", default=None, help="the run (its run_id); default: the best of each configuration")
    which = render.add_mutually_exclusive_group()
    which.add_argument(
        "--design", type=int, default=None, help="the design_id to render (with --run if it is in several)"
    )
    which.add_argument("--best", action="store_true", help="the best quality design (the default)")
    render.add_argument(
        "--phase",
        default=None,
        help="search or retrain: the design's row of that phase (default: its quality row, else its last)",
    )
    render.add_argument(
        "--out",
        type=Path,
        default=None,
        help="FILE.gif or FILE.png (one design); default: DIR/renders/RUN-designID.gif",
    )
    render.add_argument("--fps", type=float, default=25.0, help="frames per second of simulated time (default 25)")
    render.add_argument("--size", type=_size, default=(480, 320), help="WIDTHxHEIGHT in pixels (default 480x320)")
    render.set_defaults(command=_render)

    limits = Limits()
    serve = sub.add_parser("serve", help="run the coordinator: REST API, dashboard, all experiments of --data")
    serve.add_argument(
        "--host", default="127.0.0.1", help="address to bind (default: 127.0.0.1; others need COOPT_TOKEN)"
    )
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument("--data", type=Path, default=Path("runs"), help="experiments folder (default: runs/)")
    serve.add_argument("--workers", type=_positive, default=None, help="trainer actors (default: all CPUs)")
    serve.add_argument("--ray-address", default=None, help="join this Ray cluster instead of starting one")
    serve.add_argument("--max-body-bytes", type=_positive, default=limits.max_body_bytes)
    serve.add_argument("--max-seeds", type=_positive, default=limits.max_seeds)
    serve.add_argument("--max-total-steps", type=_positive, default=limits.max_total_steps)
    serve.add_argument("--max-experiments", type=_positive, default=limits.max_experiments, help="running at once")
    serve.add_argument(
        ALLOW_MODULE_PLUGINS,
        action="store_true",
        help="accept specs naming package.module:Class, which makes the server import that module"
        " (default: built-in and installed plug-ins only)",
    )
    serve.set_defaults(command=_serve)

    submit = sub.add_parser("submit", help="submit a spec to a coordinator")
    submit.add_argument("spec", type=Path, help="experiment spec, YAML or JSON")
    submit.add_argument("--url", default=DEFAULT_URL, help=f"coordinator (default: {DEFAULT_URL})")
    submit.add_argument("--wait", action="store_true", help="follow it with a progress bar until it stops")
    submit.set_defaults(command=_submit)

    status = sub.add_parser("status", help="how a coordinator's experiments (or one of them) stand")
    status.add_argument("id", nargs="?", help="experiment id (its spec's name); all experiments if omitted")
    status.add_argument("--url", default=DEFAULT_URL, help=f"coordinator (default: {DEFAULT_URL})")
    status.add_argument("--json", action="store_true", help="print the API's JSON")
    status.set_defaults(command=_status)
    return parser


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError("must be WIDTHxHEIGHT in pixels, e.g. 480x320") from None
    return width, height


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError("must be a positive integer")
    return value


class SignalStop:
    """SIGINT (Ctrl-C) and SIGTERM (``kill``, a scheduler's time limit, systemd, Docker) stop
    ``coopt run`` and ``coopt serve`` alike, the way Ctrl-C does: a KeyboardInterrupt in the main
    thread, which unwinds a run (workers killed, the local Ray shut down, the store closed) and
    ends uvicorn's graceful shutdown without a traceback.

    KeyboardInterrupt is the one exception Ray's blocking calls pass on (any other raised in a
    handler they answer with a SystemError, and they raise a KeyboardInterrupt of their own), so
    the signal that came is kept here. A second signal while the process unwinds is ignored, so
    the clean-up is not cut short."""

    def __init__(self) -> None:
        self.signum: int | None = None
        for each in (signal.SIGINT, signal.SIGTERM):
            signal.signal(each, self._received)

    def _received(self, signum: int, frame: object) -> None:
        self.signum = signum
        for each in (signal.SIGINT, signal.SIGTERM):
            signal.signal(each, signal.SIG_IGN)
        raise KeyboardInterrupt


def _run(args: argparse.Namespace) -> int:
    """Run a spec to its end. Stopped by a signal, it says in one line what is stored and exits
    with 128 + the signal's number, as a shell reports it (130 for SIGINT, 143 for SIGTERM)."""
    from coopt.services.experiment.runner import run_experiment

    stop = SignalStop()
    experiment: Experiment | None = None
    try:
        experiment = load_spec_file(args.spec)
        out = run_experiment(
            experiment, args.out, workers=args.workers, ray_address=args.ray_address, progress=not args.quiet
        )
    except KeyboardInterrupt:
        if stop.signum is None:  # raised by something else than a signal
            raise
        stored = _stored(args.out / experiment.name) if experiment is not None else None
        name = signal.Signals(stop.signum).name
        told = f": {stored}; the same command resumes it" if stored else " before anything was stored"
        print(f"coopt: stopped by {name}{told}", file=sys.stderr)
        return 128 + stop.signum
    print(f"wrote {out / LOG_NAME}, {out / SUMMARY_NAME} and {out / FIGURES_FOLDER}/")
    return 0


def _stored(folder: Path) -> str | None:
    """What ``folder``'s store holds, in words: its committed rows and finished runs; None without a store."""
    from coopt.services.storage.store import STORE_NAME, stored_summary

    held = stored_summary(folder / STORE_NAME)
    if held is None:
        return None
    rows = held.rows
    return f"{folder} holds {rows:,} row{'' if rows == 1 else 's'}, {held.finished_runs} of {held.runs} runs finished"


def _report(args: argparse.Namespace) -> int:
    from coopt.services.analysis.report import ReportError, write_report

    formats = tuple(f.strip() for f in args.format.split(",") if f.strip())
    given = {
        name: value
        for name, value in (("confidence", args.confidence), ("coverage", args.coverage))
        if value is not None
    }
    for name, value in given.items():
        if not 0.0 < value <= 1.0:
            raise SpecError(f"--{name}: must be in (0, 1]")
    refusals: tuple[type[Exception], ...] = (ReportError,)
    if args.designs:  # the designs figure draws with coopt render's replays; the simulators are imported only then
        from coopt.services.render import RenderError
        from coopt.services.render import stills as replayed

        refusals += (RenderError,)
    try:
        paths = write_report(
            args.experiment_dir,
            **given,
            resamples=args.resamples,
            formats=formats,
            reconstruct_retrain_end=args.reconstruct_retrain_end,
            as_study=args.as_study,
            stills=replayed(args.experiment_dir) if args.designs else None,
            designs_run=args.designs_run,
        )
    except refusals as err:
        raise SpecError(str(err)) from None
    for path in paths:
        print(path)
    return 0


def _render(args: argparse.Namespace) -> int:
    """Write each chosen design's episode and print, per design, its run, id and the replayed
    fitness beside the logged one; a replay that scores otherwise is bad input (exit 2, both numbers)."""
    from coopt.services.render import RenderError, render

    try:
        written = render(
            args.experiment_dir,
            run=args.run,
            design=args.design,
            phase=args.phase,
            out=args.out,
            fps=args.fps,
            size=args.size,
        )
    except RenderError as err:
        raise SpecError(str(err)) from None
    for rendering, path in written.designs:
        print(f"{rendering.describe()} -> {path}")
    if written.sheet is not None:
        print(f"stills of each configuration's best design -> {written.sheet}")
    return 0


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _serve(args: argparse.Namespace) -> int:
    _configure_coordinator_process()
    import uvicorn

    from coopt.services.server.app import create_app
    from coopt.services.server.coordinator import Coordinator

    token = os.environ.get("COOPT_TOKEN") or None
    if token is None and not is_loopback(args.host):
        raise SpecError(f"--host: {args.host} is not a loopback address; set COOPT_TOKEN to require it for changes")
    if args.ray_address:
        from coopt.workers.ray_session import check_cluster

        check_cluster(args.ray_address)  # a wrong token fails now, not at the first experiment
    limits = Limits(args.max_body_bytes, args.max_seeds, args.max_total_steps, args.max_experiments)
    coordinator = Coordinator(args.data, workers=args.workers, ray_address=args.ray_address, limits=limits)
    logging.getLogger("services").setLevel(logging.INFO)
    print(f"coopt: serving {args.data}/ on http://{args.host}:{args.port}/ (API docs at /docs)", flush=True)
    # uvicorn stops gracefully on SIGINT and SIGTERM alike, then raises the signal again under the
    # handler it found: under the default one SIGTERM would kill the process at the very end.
    stop = SignalStop()
    uvicorn.run(
        create_app(coordinator, token, allow_module_plugins=args.allow_module_plugins),
        host=args.host,
        port=args.port,
        log_level="warning",
        timeout_graceful_shutdown=3,
    )
    by = f" by {signal.Signals(stop.signum).name}" if stop.signum is not None else ""
    print(f"coopt: stopped{by}; running experiments resume on the next start", flush=True)
    return 0


def _configure_coordinator_process() -> None:
    """Settings for the one long-lived coordinator process, made before anything imports
    the libraries they concern."""
    # Ray's C++ crash handler would otherwise take SIGTERM from uvicorn, whose handler
    # stops the coordinator gracefully.
    os.environ.setdefault("RAY_DISABLE_FAILURE_SIGNAL_HANDLER", "1")
    # The coordinator's Arrow tables are small and short-lived: the system allocator gives
    # their memory back, Arrow's default pools keep it.
    os.environ.setdefault("ARROW_DEFAULT_MEMORY_POOL", "system")
    # The coordinator never draws (reports are drawn by a child `coopt report`), but cma,
    # imported to validate learner params, imports pyplot if it can: 20 MB for nothing.
    sys.modules.setdefault("matplotlib.pyplot", None)  # type: ignore[arg-type]
    warnings.filterwarnings("ignore", message="Could not import matplotlib.pyplot")


def _submit(args: argparse.Namespace) -> int:
    try:
        text = args.spec.read_text()
    except OSError as err:
        raise SpecError(f"spec: cannot read {args.spec} ({err.strerror})") from None
    with CooptClient(args.url) as client:
        submitted = client.submit(text)
        print(f"submitted {submitted['id']}: {args.url.rstrip('/')}{submitted['links']['status']}", flush=True)
        if not args.wait:
            return 0
        final = client.wait(submitted["id"])
    print(_describe_experiment(final))
    return 0 if final["status"] == "finished" else 1


def _status(args: argparse.Namespace) -> int:
    with CooptClient(args.url) as client:
        answer: Any = client.status(args.id) if args.id else client.experiments()
    if args.json:
        print(json.dumps(answer, indent=2))
    elif args.id:
        print(_describe_experiment(answer))
        for run in answer["runs"]:
            ledger = run["ledger"]
            print(
                f"  {run['run_id']:<36} {run['status']:<10} {ledger['used']:>12,} used"
                f" {ledger['reserved']:>10,} reserved / {ledger['total']:,}  designs {run['designs']}"
                f"  best {_number(run['best_retrain_fitness'] if run['best_retrain_fitness'] is not None else run['best_search_fitness'])}"
            )
    else:
        for experiment in answer:
            print(_describe_experiment(experiment))
    return 0


def _describe_experiment(status: dict[str, Any]) -> str:
    done = status["steps_used"] / max(status["steps_total"], 1)
    best = ", ".join(f"{label}: {_number(value)}" for label, value in status["best"].items())
    error = f"  error: {status['error']}" if status.get("error") else ""
    return (
        f"{status['id']:<24} {status['status']:<10} {done:6.1%} of {status['steps_total']:,} steps"
        f"  designs {status['designs']}  best {best or '-'}{error}"
    )


def _number(value: float | None) -> str:
    return "-" if value is None else f"{value:.4g}"


if __name__ == "__main__":
    sys.exit(main())
