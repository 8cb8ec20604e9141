"""Sweeps and Monte Carlo studies: many rollouts from one spec, run in local worker
processes (default) or on a Dask cluster, recorded run by run in SQLite, resumable.

Stages, one module each: :mod:`.spec` (the spec: base scenario, parameters, metrics;
validated before any run) -> :mod:`.runner` (one run: scenario -> rollout -> metrics,
never raising) -> :mod:`.engines` (local processes or Dask) -> :mod:`.store` (the SQLite
database) -> :mod:`.driver` (resume, progress) -> :mod:`.report` (table, CSV, plots).

Command line::

    rover-dyn sweep SPEC --out DIR [--workers N] [--scheduler ADDRESS] [--retry-failed]

Re-running the same command resumes the sweep. From Python, the spec can be a dict::

    from rover_dyn.sweep import run_sweep, read_table
    spec = {"base": {"urdf": "urdf/rover4.urdf", "soil": "jfr2007", "duration_s": 5.0,
                     "dt": 0.01, "integrator": "implicit"},
            "grid": {"steer_deg": [0, 10, 20], "slope_deg": [0, 10]},
            "random": {"samples": 5, "soil.c": {"dist": "uniform", "low": 400, "high": 1200}},
            "seed": 1, "metrics": ["final_x_m", "turning_radius_m", "stuck"]}
    run_sweep(spec, "out/my_sweep", workers=2)          # or scheduler="tcp://host:8786"
    rows = read_table("out/my_sweep")

The format is documented in :mod:`.spec`, the database in :mod:`.store`, the metrics in
:mod:`.metrics`. Examples: ``examples/sweep_*.yaml``; benchmark:
``benchmarks/bench_sweep.py``.
"""
from __future__ import annotations

import sys

from .driver import SweepSummary, run_sweep
from .spec import SweepSpec, load_spec
from .store import SweepDirectoryError, SweepStore, read_table

__all__ = ["SweepSpec", "SweepStore", "SweepSummary", "SweepDirectoryError", "load_spec",
           "read_table", "run_sweep", "register_cli", "main"]


def register_cli(subparsers) -> None:
    """Add ``rover-dyn sweep`` to the ``rover-dyn`` command line."""
    p = subparsers.add_parser(
        "sweep", help="run a parameter sweep / Monte Carlo study (resumable)",
        description="Run every run of a sweep spec (YAML or TOML) and record each in "
                    "DIR/sweep.sqlite as it finishes. Re-running the same command resumes: "
                    "recorded runs are skipped. At the end: a summary table, DIR/results.csv "
                    "and plots in DIR/plots.")
    p.add_argument("spec", metavar="SPEC", help="sweep spec, .yaml/.yml or .toml")
    p.add_argument("--out", required=True, metavar="DIR", help="directory of the results database")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: the cores available; 0: in this process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on a Dask cluster: scheduler address (tcp://host:port) or scheduler file")
    p.add_argument("--retry-failed", action="store_true", help="run the failed runs again")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run_cli)


def _run_cli(args) -> int:
    from ..errors import ParameterError

    if args.workers is not None and args.workers < 0:
        raise ParameterError("--workers", args.workers, "an integer >= 0 (0: run in this process)")
    try:
        summary = run_sweep(args.spec, args.out, workers=args.workers, scheduler=args.scheduler,
                            retry_failed=args.retry_failed, progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f"rover-dyn sweep: interrupted; the runs recorded in {args.out} are kept: "
              "re-run the same command to resume", file=sys.stderr)
        return 130
    return 0 if summary.ran + summary.skipped == summary.n_runs else 1


def main(argv=None) -> int:
    """``python -m rover_dyn.sweep SPEC --out DIR ...``: the sweep command on its own."""
    import argparse

    from ..errors import RoverDynError

    parser = argparse.ArgumentParser(prog="rover-dyn")
    register_cli(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["sweep", *(sys.argv[1:] if argv is None else argv)])
    try:
        return args.func(args)
    except RoverDynError as exc:
        print(f"rover-dyn sweep: error: {exc}", file=sys.stderr)
        return 2
