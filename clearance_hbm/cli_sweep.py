"""``clearance-hbm sweep``: frequency responses over a grid (or a Sobol sample) of model
parameters, on local worker processes or on a Dask cluster (:mod:`clearance_hbm.sweep`).

    clearance-hbm sweep --case fig12 --grid alpha=0:0.25:6 --grid Fp=0.15:0.3:4 \\
        --omega-start 2.0 --omega-end 0.6 --harmonics 6 --out maps
    clearance-hbm sweep --spec sweep.toml --scheduler tcp://127.0.0.1:8786

The model options are those of ``frf`` (a TOML file, ``--case``, sdof flags, ``--set``); so are
the curve options (``--harmonics``, ``--samples``, ``--max-period``, ``--no-stability``, ...),
applied to every task. ``--spec FILE.toml`` gives the same keys in a file (long option names,
``-`` or ``_``; ``grid``, ``range`` and ``set`` as tables, e.g. ``grid = {alpha = "0:1:21",
Fp = [0.1, 0.2]}``); options given on the command line win. Exit status 0 when every task is
recorded (failed tasks included: they are results), 1 when the sweep stopped early (a lost
cluster; run the same command again to finish), 2 for bad input, 130 on Ctrl-C.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Sequence

from formulation.errors import InputError

DEFAULT_OUT = "sweep_out"
#: keys of a spec file that are lists on the command line
_LISTS = {"grid", "range", "set", "measure"}


def add_parser(subparsers) -> argparse.ArgumentParser:
    """The ``sweep`` subcommand on ``subparsers`` (of the ``clearance-hbm`` parser)."""
    from .cli import FRF_CASE, FRF_RANGE, _curve_options, _finite, _integer, _model_options

    p = subparsers.add_parser(
        "sweep", help="frequency responses over a grid or a Sobol sample of model parameters, "
        "on local processes or a Dask cluster, with per-task summaries (Parquet), resume and "
        "design maps")
    try:  # the default case named in the group's title, where cli.py supports it
        _model_options(p, FRF_CASE)
    except TypeError:
        _model_options(p)
    g = p.add_argument_group("the sweep")
    g.add_argument("--grid", action="append", default=[], metavar="NAME=VALUES",
                   help="a grid axis: NAME=START:STOP:COUNT, NAME=V1,V2,... or NAME=VALUE "
                        "(repeatable; the grid is their product)")
    g.add_argument("--sample", default=None, metavar="sobol:COUNT",
                   help="a scrambled Sobol sample of COUNT points in the --range box, crossed "
                        "with the grid")
    g.add_argument("--range", action="append", default=[], metavar="NAME=LO:HI",
                   help="a sampled parameter's range (repeatable; with --sample)")
    g.add_argument("--seed", type=_integer, default=0, help="the sample's seed (default 0)")
    g.add_argument("--spec", default=None, metavar="FILE.toml",
                   help="the sweep's keys in a TOML file (command-line options win)")
    g.add_argument("--measure", action="append", default=[], metavar="MEASURE",
                   help="measure whose peaks are summarised: p2p (default), max, rms, "
                        "harmonic:K, ...@SELECTOR (repeatable)")
    g.add_argument("--omega-start", type=_finite, default=None,
                   help=f"start frequency of every response (default {FRF_RANGE[0]})")
    g.add_argument("--omega-end", type=_finite, default=None,
                   help=f"end frequency (default {FRF_RANGE[1]})")
    g.add_argument("--omega-unit", choices=("dimensionless", "rad/s"), default="dimensionless",
                   help="dimensionless: Omega = w / w_r of each task's model")
    _curve_options(p)
    p.set_defaults(out=DEFAULT_OUT)
    for action in p._actions:
        if action.dest == "out":
            action.help = (f"the sweep's folder (default ./{DEFAULT_OUT}): manifest.json, "
                           "summary.parquet/, branches.parquet/, maps/")
    x = p.add_argument_group("where the tasks run")
    x.add_argument("--workers", type=_integer, default=None,
                   help="local worker processes (default: one per core)")
    x.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the tasks on an existing dask.distributed cluster "
                        "(e.g. tcp://127.0.0.1:8786) instead")
    x.add_argument("--connect-timeout", type=_finite, default=5.0, metavar="SECONDS",
                   help="how long to wait for the scheduler (default 5)")
    x.add_argument("--overwrite", action="store_true",
                   help="replace a sweep of another spec in --out")
    x.add_argument("--retry-failed", action="store_true",
                   help="run the tasks recorded as failed again")
    x.add_argument("--loci", action="store_true",
                   help="continue the period-doubling loci of each row of a two-parameter grid "
                        "and draw them over the design maps")
    x.add_argument("--no-maps", action="store_true", help="do not draw the design maps")
    return p


def _spec_file(args: argparse.Namespace, parser_defaults: dict[str, Any]) -> None:
    """Fill ``args`` from a TOML spec file where the command line left the default."""
    from formulation.model_io import read_toml

    path = Path(args.spec)
    data = read_toml(path, "spec file")
    allowed = set(parser_defaults) - {"spec", "json", "quiet", "command"}
    flips = {"stability": "no_stability", "branch_switching": "no_branch_switching",
             "maps": "no_maps"}
    for raw, value in data.items():
        key = raw.replace("-", "_")
        key = {"measures": "measure", "model": "model_file", "ranges": "range"}.get(key, key)
        if key in flips:
            if not isinstance(value, bool):
                raise InputError(f"spec file {path}: {raw} must be true or false")
            key, value = flips[key], not value
        if key not in allowed:
            raise InputError(f"spec file {path}: unknown key {raw!r}")
        if key in _LISTS:
            if getattr(args, key):
                raise InputError(f"give {key} in the spec file or on the command line, not "
                                 "both")
            if key in ("grid", "range", "set"):
                if not isinstance(value, dict):
                    raise InputError(f"spec file {path}: {raw} must be a table, e.g. "
                                     f"{raw} = {{alpha = \"0:1:11\"}}")
                value = list(value.items())
            elif isinstance(value, str):
                value = [value]
            setattr(args, key, list(value))
            args._from_file = getattr(args, "_from_file", set()) | {key}
            continue
        if key == "model_file" and isinstance(value, str):
            value = str((path.parent / value).resolve()) if not Path(value).is_absolute() \
                else value
        if getattr(args, key) == parser_defaults[key]:
            setattr(args, key, value)


def load_spec_file(args: argparse.Namespace) -> None:
    """Fill ``args`` from the TOML file ``args.spec`` (options given on the command line
    win; a list option given in both places is an error)."""
    parser = argparse.ArgumentParser(add_help=False)
    sweep_parser = add_parser(parser.add_subparsers(dest="command"))
    defaults = {a.dest: sweep_parser.get_default(a.dest) for a in sweep_parser._actions
                if a.dest != "help"}
    _spec_file(args, defaults)


def build_spec(args: argparse.Namespace):
    """The :class:`~clearance_hbm.sweep.SweepSpec` of parsed arguments."""
    from formulation.residual import HBSettings

    from .cli import FRF_CASE, FRF_RANGE, _frf_options, model_from_args
    from .sweep import (Sample, SweepSpec, grid_values, parse_grid, parse_measures,
                        parse_range, parse_sample, range_values)

    from_file = getattr(args, "_from_file", set())
    if "set" in from_file:
        args.set = [(str(k), float(v)) for k, v in args.set]
    model = model_from_args(args, FRF_CASE)
    grid = [grid_values(str(k), v) for k, v in args.grid] if "grid" in from_file \
        else [parse_grid(t) for t in args.grid]
    ranges = [range_values(str(k), v) for k, v in args.range] if "range" in from_file \
        else [parse_range(t) for t in args.range]
    sample = None
    if args.sample is not None:
        method, count = parse_sample(args.sample)
        if not ranges:
            raise InputError("--sample needs at least one --range NAME=LO:HI")
        sample = Sample(count, tuple(ranges), int(args.seed), method)
    elif ranges:
        raise InputError("--range needs --sample sobol:COUNT")
    for name in ("harmonics", "samples", "subharmonic", "max_period"):
        v = getattr(args, name)
        if isinstance(v, bool) or not isinstance(v, int):
            raise InputError(f"{name} must be an integer (got {v!r})")
    settings = HBSettings(args.harmonics, args.samples, args.subharmonic)
    start = FRF_RANGE[0] if args.omega_start is None else args.omega_start
    end = FRF_RANGE[1] if args.omega_end is None else args.omega_end
    return SweepSpec(model, tuple(grid), sample, start, end, args.omega_unit, settings,
                     _frf_options(args), parse_measures(args.measure))


def run(args: argparse.Namespace) -> int:
    """Run ``clearance-hbm sweep``; InputError for bad input (the caller prints one line)."""
    from .sweep import SweepInterrupted, run_sweep

    if args.spec is not None:
        load_spec_file(args)
    if args.workers is not None and args.scheduler is not None:
        raise InputError("give --workers (a local pool) or --scheduler (a Dask cluster), "
                         "not both")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be >= 1 (got {args.workers})")
    if args.connect_timeout <= 0:
        raise InputError(f"--connect-timeout must be > 0 (got {args.connect_timeout:g})")
    spec = build_spec(args)
    if not args.quiet:
        for note in spec.notes():
            print(f"note: {note}", file=sys.stderr)
    try:
        report = run_sweep(spec, args.out, workers=args.workers, scheduler=args.scheduler,
                           overwrite=args.overwrite, retry_failed=args.retry_failed,
                           progress=False if args.quiet else None, loci=args.loci,
                           maps=not args.no_maps, connect_timeout=args.connect_timeout)
    except SweepInterrupted as exc:
        report = exc.report
        if args.json:
            print(json.dumps(report.as_dict(), indent=2))
        print(f"clearance-hbm sweep: {report.message}", file=sys.stderr)
        return 130
    if not args.quiet:
        for note in report.notes[len(spec.notes()):]:
            print(f"note: {note}", file=sys.stderr)
    if args.json:
        print(json.dumps(report.as_dict(), indent=2))
    else:
        print(report.message)
        print(f"  on: {report.executor}")
        print(f"  summary: pandas.read_parquet('{Path(args.out) / 'summary.parquet'}'), "
              f"branches: {Path(args.out) / 'branches.parquet'}, or "
              f"clearance_hbm.sweep.load_sweep('{args.out}')")
        if report.files:
            print("  written: " + ", ".join(report.files))
    if report.status != "complete":
        print(f"clearance-hbm sweep: {report.message}", file=sys.stderr)
        return 1
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m clearance_hbm.cli_sweep ARGS`` = ``clearance-hbm sweep ARGS`` (the command
    line's own error handling: one line, exit 2 for bad input, 130 when interrupted)."""
    from .cli import main as cli_main

    return cli_main(["sweep", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
