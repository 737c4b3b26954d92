"""The ``coopt`` command line: run an experiment to completion, or redraw its report."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from services.spec import SpecError, load_spec_file

EXIT_BAD_INPUT = 2


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.command(args)
    except SpecError as err:
        print(f"coopt: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT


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
    report.add_argument("--confidence", type=float, default=0.95)
    report.add_argument("--resamples", type=_positive, default=2000)
    report.add_argument("--coverage", type=float, default=0.75)
    report.add_argument("--format", default="png", help="comma-separated: png,svg,pdf")
    report.add_argument(
        "--reconstruct-retrain-end",
        action="store_true",
        help="also draw retrain_end rebuilt offline from retrain_every_new_best runs (the study's way)",
    )
    report.set_defaults(command=_report)
    return parser


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError("must be a positive integer")
    return value


def _run(args: argparse.Namespace) -> int:
    from services.runner import run_experiment

    experiment = load_spec_file(args.spec)
    out = run_experiment(
        experiment, args.out, workers=args.workers, ray_address=args.ray_address, progress=not args.quiet
    )
    print(f"wrote {out / 'evaluations.parquet'}, {out / 'summary.md'} and {out / 'figures'}/")
    return 0


def _report(args: argparse.Namespace) -> int:
    from services.report import ReportError, write_report

    formats = tuple(f.strip() for f in args.format.split(",") if f.strip())
    for name, value in (("--confidence", args.confidence), ("--coverage", args.coverage)):
        if not 0.0 < value <= 1.0:
            raise SpecError(f"{name}: must be in (0, 1]")
    try:
        paths = write_report(
            args.experiment_dir,
            confidence=args.confidence,
            resamples=args.resamples,
            coverage=args.coverage,
            formats=formats,
            reconstruct_retrain_end=args.reconstruct_retrain_end,
        )
    except ReportError as err:
        raise SpecError(str(err)) from None
    for path in paths:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
