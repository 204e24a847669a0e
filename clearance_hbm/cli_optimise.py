"""``clearance-hbm optimise``: minimise the highest resonance peak of a measure over a band by
choosing model parameters (optimisation/).

    clearance-hbm optimise [model options] --vary b=0.05:0.5 --vary alpha=0.05:1 \\
        --objective p2p --band 0.2 1.6 [--constraint "torque_p2p@1.4<=0.5"] \\
        [--constraint "mean_in_first_stage"] [--load-case FILE.toml | NAME:P=V,...] \\
        [--spec FILE.toml] --out DIR [--json]

Writes DIR/optimum.json (the result: status, message, parameters, objective, peaks at the
optimum and the start, constraints, iterations, responses_computed, seconds, history),
DIR/history.csv, DIR/response_before_after.png, DIR/design_path.png (on an N x N brute-force
map of the objective with ``--map N``, then also DIR/map.csv) and the optimum's full response
per load case (DIR/response_CASE/, loadable by clearance_hbm.results_io). Exit 0 for
a confirmed optimum, 1 when no design meets every constraint (the least violation is reported)
or the optimum could not be confirmed, 2 for bad input (one line, nothing written).

A spec file holds the same as TOML (command-line values win)::

    objective = "torque_p2p"
    band = [0.2, 1.6]                 # in --omega-unit (default: Omega = w / w_r)
    omega_unit = "dimensionless"
    constraints = ["p2p@0.2:1.6<=1.5", "[idle] mean_in_first_stage"]
    solver = "ipopt"
    grid = 3
    [vary]
    b = [0.05, 0.5]
    alpha = [0.05, 1.0]
    [[load_case]]
    name = "idle"
    Fm = 0.01

A load-case file is one such table: ``name = "idle"``, the parameters it changes and
optionally ``static = true`` (a load case of static constraints only: no response, not in
the objective; inline ``idle:Tm=0.05,static``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any, Sequence

from formulation.errors import InputError
from formulation.model_io import read_toml

#: the command line's defaults (a spec file's values come between these and the flags)
DEFAULTS: dict[str, Any] = {"objective": "p2p", "band": (0.2, 1.6), "omega_unit": "dimensionless",
                            "solver": "ipopt", "grid": 3, "starts": 1, "max_rounds": 6,
                            "refresh_every": None}
SPEC_KEYS = {"objective", "band", "omega_unit", "constraints", "vary", "load_case", "solver",
             "grid", "starts", "max_rounds", "refresh_every"}


def add_parser(subparsers) -> argparse.ArgumentParser:
    """The ``optimise`` subcommand on an argparse subparsers object."""
    from clearance_hbm.cli import _curve_options, _model_options

    p = subparsers.add_parser(
        "optimise", help="choose model parameters (b, alpha, ...) to minimise the highest "
        "resonance peak of a measure over a band, subject to constraints; exact gradients "
        "from the peaks' adjoints, IPOPT or sqpmethod, every optimum confirmed by a full "
        "frequency response")
    _model_options(p)
    p.add_argument("--vary", action="append", default=[], metavar="NAME=LO:HI",
                   help="a design variable and its bounds (repeatable; default b from a "
                        "quarter to three times its value and alpha=0.05:1)")
    p.add_argument("--objective", default=None, metavar="MEASURE",
                   help="the measure whose highest peak in the band is minimised (rms, p2p, "
                        "max, min, max_abs, mean, harmonic:K, torque_p2p, @SELECTOR for "
                        "chains; default p2p)")
    p.add_argument("--band", nargs=2, type=float, default=None, metavar=("LO", "HI"),
                   help="the frequency band of the objective (default 0.2 1.6)")
    p.add_argument("--omega-unit", choices=("dimensionless", "rad/s"), default=None,
                   help="unit of --band and of the constraints' frequencies (default Omega)")
    p.add_argument("--constraint", action="append", default=[], metavar="TEXT",
                   help="MEASURE@OMEGA<=LIMIT, MEASURE@LO:HI<=LIMIT (or >=), "
                        "mean_in_first_stage, mean_in_stage:STAGE[@CLEARANCE], optionally "
                        "after [LOAD_CASE] (repeatable)")
    p.add_argument("--load-case", action="append", default=[], metavar="FILE.toml|NAME:P=V,..",
                   help="a load case: the model with some parameters changed (repeatable; "
                        "the objective covers every load case)")
    p.add_argument("--spec", default=None, metavar="FILE.toml",
                   help="the problem as a TOML file (see the module docstring)")
    p.add_argument("--solver", choices=("ipopt", "sqpmethod"), default=None,
                   help="CasADi nlpsol plugin (default ipopt)")
    p.add_argument("--grid", type=int, default=None,
                   help="start-grid points per design variable (default 3)")
    p.add_argument("--starts", type=int, default=None,
                   help="NLP rounds from this many of the best grid designs (default 1)")
    p.add_argument("--max-rounds", type=int, default=None,
                   help="NLP rounds, each followed by a full response (default 6)")
    p.add_argument("--refresh-every", type=int, default=None, metavar="N",
                   help="a full response after every N NLP iterations (default: when the "
                        "NLP has converged)")
    p.add_argument("--map", type=int, default=None, metavar="N",
                   help="draw the design path on an N x N brute-force map of the objective "
                        "(N^2 more full responses, written to map.csv; default: the start "
                        "grid's designs)")
    _curve_options(p)
    return p


def _load_case_table(table: Any, where: str):
    from optimisation.problem import LoadCase

    if not isinstance(table, dict) or "name" not in table:
        raise InputError(f"{where}: a load case is a table with a name and the parameters it "
                         "changes")
    values = {}
    dynamic = not table.get("static", False)
    if not isinstance(table.get("static", False), bool):
        raise InputError(f"{where}: static must be true or false")
    for k, v in table.items():
        if k in ("name", "static"):
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise InputError(f"{where}: {k} must be a number (got {v!r})")
        values[k] = float(v)
    return LoadCase(str(table["name"]), values, dynamic)


def _settings(args: argparse.Namespace) -> dict[str, Any]:
    """Defaults, then the spec file, then the flags."""
    spec = read_toml(args.spec, "spec file") if args.spec else {}
    unknown = sorted(set(spec) - SPEC_KEYS)
    if unknown:
        raise InputError(f"unknown key(s) {', '.join(unknown)} in spec file {args.spec}; "
                         f"allowed: {', '.join(sorted(SPEC_KEYS))}")
    out = dict(DEFAULTS)
    out.update({k: v for k, v in spec.items() if k in DEFAULTS})
    for key in DEFAULTS:
        flag = getattr(args, key, None)
        if flag is not None:
            out[key] = flag
    band = out["band"]
    if not isinstance(band, (list, tuple)) or len(band) != 2:
        raise InputError(f"band must be two numbers LO HI (got {band!r})")
    vary = [f"{k}={v[0]}:{v[1]}" if isinstance(v, (list, tuple)) and len(v) == 2 else
            f"{k}={v}" for k, v in spec.get("vary", {}).items()] if isinstance(
                spec.get("vary", {}), dict) else None
    if vary is None:
        raise InputError("spec file: [vary] must be a table NAME = [LO, HI]")
    out["vary"] = args.vary or vary
    out["constraints"] = list(spec.get("constraints", [])) + list(args.constraint)
    cases = [_load_case_table(t, f"spec file {args.spec}, load_case {i + 1}")
             for i, t in enumerate(spec.get("load_case", []))]
    for text in args.load_case:
        if text.endswith(".toml"):
            cases.append(_load_case_table(read_toml(text, "load-case file"), text))
        else:
            from optimisation.problem import parse_load_case

            cases.append(parse_load_case(text))
    out["load_cases"] = cases
    return out


def build_problem(args: argparse.Namespace):
    """The DesignProblem and OptimiseOptions of the command line (bad input raises
    InputError before any computation)."""
    from clearance_hbm.cli import _frf_options, model_from_args
    from formulation.residual import HBSettings
    from optimisation.optimise import OptimiseOptions
    from optimisation.problem import DesignProblem, Variable, parse_constraint, parse_variable

    model = model_from_args(args, "case2")
    s = _settings(args)
    if s["omega_unit"] not in ("dimensionless", "rad/s"):
        raise InputError(f"omega_unit must be dimensionless or rad/s (got {s['omega_unit']!r})")
    scale = 1.0 if s["omega_unit"] == "rad/s" else model.reference_frequency()
    if s["vary"]:
        variables = [parse_variable(v) for v in s["vary"]]
    else:
        params = model.parameters()
        if "b" not in params or "alpha" not in params:
            raise InputError("this model has no parameters b and alpha; give the design "
                             "variables with --vary NAME=LO:HI (e.g. --vary clutch.b=0.005:0.02)")
        variables = [Variable("b", 0.25 * params["b"], 3.0 * params["b"]),
                     Variable("alpha", 0.05, 1.0)]
    constraints = [parse_constraint(c, scale) for c in s["constraints"]]
    lo, hi = (float(v) for v in s["band"])
    settings = HBSettings(args.harmonics, args.samples, args.subharmonic)
    problem = DesignProblem(model, variables, s["objective"], (lo * scale, hi * scale),
                            constraints, s["load_cases"], settings, _frf_options(args))
    options = OptimiseOptions(solver=s["solver"], grid=s["grid"], starts=s["starts"],
                              max_rounds=s["max_rounds"], refresh_every=s["refresh_every"])
    return problem, options, scale


def run(args: argparse.Namespace) -> int:
    """The ``optimise`` command: 0 a confirmed optimum, 1 infeasible or not confirmed."""
    from clearance_hbm.cli import _computed
    from optimisation.optimise import optimise
    from optimisation.result import INFEASIBLE, OPTIMAL

    out = _check_output(args.out)
    problem, options, scale = build_problem(args)
    show = not args.quiet

    def progress(text: str) -> None:
        if show:
            print(f"optimise: {text}", file=sys.stderr, flush=True)

    if args.map is not None and (args.map < 2 or len(problem.variables) > 2):
        raise InputError("--map needs N >= 2 and at most two design variables")
    result = _computed(lambda: optimise(problem, options, progress))
    rows = None
    if args.map is not None:
        from optimisation import brute_force

        rows = _computed(lambda: brute_force.grid(
            problem, args.map, lambda k, r: progress(f"map {k}/{args.map ** 2}")))
    files = _write(out, result, rows)
    data = result.as_dict()
    if args.json:
        print(json.dumps({**data, "files": [str(f) for f in files]}, indent=1))
    else:
        _print(result, data, scale, files)
    if result.status == OPTIMAL:
        return 0
    if result.status == INFEASIBLE:
        print(f"clearance-hbm optimise: infeasible: {result.message}", file=sys.stderr)
    return 1


def _check_output(out: str):
    try:
        from clearance_hbm.output import check_output
    except ImportError:  # pragma: no cover - the result folder helpers are optional
        return Path(out)
    return check_output(out)


def _write(out, result, rows=None) -> list[Path]:
    """The result folder, whole or not at all (clearance_hbm.output where present)."""
    import csv

    from clearance_hbm.results_io import save_response
    from optimisation.plots import plot_design_path
    from optimisation.result import save_result

    def write(folder: Path) -> list[Path]:
        files = save_result(result, folder)
        if rows is not None:
            files = [f for f in files if Path(f).name != "design_path.png"]
            files.append(plot_design_path(result, folder / "design_path.png",
                                          [(r.mu, r.objective, r.margins) for r in rows]))
            path = folder / "map.csv"
            with open(path, "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow([*result.problem.names, "objective",
                            *(f"margin {c.text}" for c in result.problem.constraints)])
                for r in rows:
                    w.writerow([*(repr(float(v)) for v in r.mu), repr(float(r.objective)),
                                *(repr(float(m)) for m in r.margins)])
            files.append(path)
        for case, cr in zip(result.problem.load_cases, result.optimum.cases):
            if cr.runs:
                files += save_response(cr.runs[0], folder / f"response_{case.name}")
        return files

    try:
        from clearance_hbm.output import result_directory
    except ImportError:  # pragma: no cover
        return write(Path(out))
    with result_directory(out) as tmp:
        files = write(tmp)
    return [Path(out) / os.path.relpath(f, tmp) for f in files]


def _print(result, data: dict, scale: float, files: list[Path]) -> None:
    print(f"{data['status']}: {data['message']}")
    start = data["start"]
    for name, value in data["parameters"].items():
        at = data["bounds"][name]["active"]
        print(f"  {name:<12} {start['parameters'][name]:.6g} -> {value:.6g}"
              + (f"  (at its {at} bound)" if at else ""))
    print(f"  highest {result.problem.objective} in the band: {start['objective']:.6g} -> "
          f"{data['objective']:.6g} (stable solutions only: {data['highest_stable']:.6g})")
    for c in data["constraints"]:
        value = "none" if c["value"] is None else f"{c['value']:.6g}"
        print(f"  constraint {c['constraint']!r} [{c['load_case']}]: {value} {c['sense']} "
              f"{c['limit']:g}  {'ACTIVE' if c['active'] else 'inactive'}"
              f"{'' if c['satisfied'] else '  VIOLATED'}")
    for p in data["peaks"]["optimum"][:6]:
        sens = ", ".join(f"d/d{k} {v:+.4g}" for k, v in p["sensitivities"].items())
        stable = {True: "stable", False: "unstable", None: "?"}[p["stable"]]
        print(f"  {p['kind']:<9} [{p['load_case']}] q {p['q']} Omega {p['Omega']:.6f}  "
              f"{p['value']:.6g}  {stable:<8} {p['order']}  {sens}")
    print(f"  {data['iterations']} NLP iterations in {data['rounds']} round(s), "
          f"{data['responses_computed']} full responses, {data['seconds']:.1f} s")
    print("written: " + ", ".join(str(f) for f in files))


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m clearance_hbm.cli_optimise ARGS`` = ``clearance-hbm optimise ARGS`` (the
    command line's own error handling: one line, exit 2 for bad input, 130 when
    interrupted)."""
    from .cli import main as cli_main

    return cli_main(["optimise", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
