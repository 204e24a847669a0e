"""Command line: ``clearance-hbm frf`` (frequency-response curves with stability and
sub-harmonic branches), ``curve`` (the same in any model parameter at a fixed frequency),
``locus`` (folds, period doublings, Neimark-Sacker points continued in a second parameter),
``validate`` (re-check a saved curve by shooting), ``point`` (harmonic
balance at one frequency) and ``simulate`` (time integration at one frequency).

Bad input gets one line naming the parameter and its range, exit status 2; a solve that does not
converge says so and exits 1. Omega is dimensionless (w / w_r, w_r = sqrt(K/I) for the sdof model)
unless ``--omega-unit rad/s``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import sys
import time
import warnings
from typing import Any, Sequence

from formulation.cases import CASES, FIG14, INFERRED, get_case
from formulation.errors import (ConvergenceError, InputError, check_int, check_nonnegative,
                               check_positive)
from formulation.model_io import load_model
from formulation.models import SdofModel
from formulation.residual import HBSettings

from clearance_hbm.output import check_file_output, check_output

DEFAULTS = FIG14  # the paper's Fig. 14 case when no model is given
DEFAULT_OMEGA = 0.6
FRF_CASE = "case2"  # frf with no model: the paper's Fig. 8 case
FRF_RANGE = (0.2, 1.6)


#: the largest magnitude of a number on the command line (anything larger overflows somewhere
#: in a torque, a frequency squared or an amplitude, far from where it was given)
MAX_MAGNITUDE = 1e12
#: Omega (w / w_r) outside this range is not a torsional-vibration question that the solvers
#: can answer in reasonable time (one excitation period spans 1000 natural periods at 1e-3)
OMEGA_RANGE = (1e-3, 1e3)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        # "-inf", "-1e-3", "-.5" are values, not options
        self._negative_number_matcher = re.compile(
            r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)

    def error(self, message: str) -> None:  # one line, not usage + message
        self.exit(2, f"{self.prog}: error: {message}\n")


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a finite number (got {text!r})") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number (got {text!r})")
    if abs(value) > MAX_MAGNITUDE:
        raise argparse.ArgumentTypeError(f"must be a number of magnitude <= {MAX_MAGNITUDE:g} "
                                         f"(got {text})")
    return value


def _check_omega(name: str, value: float, unit: str, w_r: float) -> None:
    """Omega inside OMEGA_RANGE (w / w_r, whatever unit it was given in)."""
    Omega = value / w_r if unit == "rad/s" else value
    lo, hi = OMEGA_RANGE
    if not lo <= Omega <= hi:
        raise InputError(f"{name} must give Omega = w / w_r between {lo:g} and {hi:g} (got "
                         f"{value:g} {'rad/s' if unit == 'rad/s' else '(dimensionless)'}, w_r = "
                         f"{w_r:g} rad/s)")


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer (got {text!r})") from None


def _assignment(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"must be NAME=VALUE (got {text!r})")
    return name.strip(), _finite(value)


def _model_options(p: argparse.ArgumentParser, default: str = "fig14") -> None:
    g = p.add_argument_group(f"model (a TOML file, a built-in case, or sdof flags; default: the "
                             f"built-in case {default}, whose values also fill any sdof flag "
                             "not given)")
    g.add_argument("model_file", nargs="?", help="TOML model file (see formulation/model_io.py)")
    g.add_argument("--case", choices=sorted(CASES), help="built-in parameter set of the paper")
    for name, help_ in (("I", "inertia (default 1)"), ("K", "second-stage stiffness (default 1)"),
                        ("C", "viscous damping"), ("zeta", "damping ratio C/(2 sqrt(K I))"),
                        ("alpha", "first-stage stiffness ratio, >= 0"),
                        ("b", "transition (half clearance), > 0"),
                        ("b-plus", "positive transition of an asymmetric clearance"),
                        ("b-minus", "negative transition of an asymmetric clearance"),
                        ("Tm", "mean torque"), ("Tp", "harmonic torque amplitude"),
                        ("Fm", "mean torque / I"), ("Fp", "harmonic torque / I"),
                        ("sharpness", "regularised sign tanh(sharpness x) instead of exact law")):
        g.add_argument(f"--{name}", type=_finite, dest=name.replace("-", "_"), help=help_)
    g.add_argument("--set", type=_assignment, action="append", default=[], metavar="NAME=VALUE",
                   help="change any model parameter by name (repeatable)")


def _frequency_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--omega", type=_finite, default=None,
                   help=f"excitation frequency (default {DEFAULT_OMEGA})")
    p.add_argument("--omega-unit", choices=("dimensionless", "rad/s"), default="dimensionless")
    p.add_argument("--json", action="store_true", help="machine-readable result on stdout")
    p.add_argument("--plot", metavar="PNG", help="write the time history over one response "
                   "period to this image file")


def _curve_options(p: argparse.ArgumentParser) -> None:
    """The options of every continued curve (frf, curve)."""
    p.add_argument("--harmonics", type=_integer, default=12, help="H (n_max), default 12")
    p.add_argument("--samples", type=_integer, default=256, help="AFT samples N, default 256")
    p.add_argument("--subharmonic", type=_integer, default=1,
                   help="q: follow the branch of period q 2pi/w (it must exist at the start)")
    p.add_argument("--no-branch-switching", "--no-branch-switch", action="store_true",
                   dest="no_branch_switching",
                   help="do not switch onto period-doubled branches at period doublings")
    p.add_argument("--no-stability", action="store_true",
                   help="skip stability (and the period doublings it finds)")
    p.add_argument("--stability", choices=("hill", "monodromy", "both"), default="hill",
                   dest="stability_method",
                   help="Floquet multipliers by Hill's method (default), by the monodromy of "
                        "the HBM orbit (exact for the piecewise-linear law), or both (the "
                        "monodromy decides; disagreements are reported)")
    p.add_argument("--hill-everywhere", action="store_true",
                   help="with --stability hill: Hill's full eigenproblem at every point (by "
                        "default a cheaper method stands in where it can vouch for the verdict)")
    p.add_argument("--max-period", type=_integer, default=4,
                   help="largest period (in excitation periods) reached by switching")
    p.add_argument("--max-step", type=_finite, default=None,
                   help="largest continuation step (scaled arc length, default 0.1)")
    p.add_argument("--max-points", type=_integer, default=None,
                   help="points per branch before the branch is cut (default 5000); a cut "
                        "branch makes the result incomplete (exit 1)")
    p.add_argument("--out", default="out", metavar="DIR",
                   help="output directory for branches.csv, response.json and the plots "
                        "(default ./out)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--json", action="store_true", help="summary as JSON on stdout")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="clearance-hbm", description=(
        "Harmonic balance for torsional systems with clearances: frequency responses with "
        "stability and sub-harmonic branches (frf), curves in any parameter (curve), resonance "
        "peaks (peaks), loci of bifurcations (locus), validation by shooting (validate), "
        "single frequencies (point, simulate) and the paper's studies (study)."))
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    frf = sub.add_parser("frf", help="frequency-response curve: continuation, Hill stability, "
                         "bifurcations, period-doubled branches (default: the paper's Fig. 8 "
                         "case, Case 2 with alpha = 0.25, Omega 0.2-1.6)")
    _model_options(frf, FRF_CASE)
    frf.add_argument("--omega-start", type=_finite, default=None,
                     help=f"start frequency (default {FRF_RANGE[0]})")
    frf.add_argument("--omega-end", type=_finite, default=None,
                     help=f"end frequency (default {FRF_RANGE[1]}; below the start sweeps down)")
    frf.add_argument("--omega-unit", choices=("dimensionless", "rad/s"), default="dimensionless")
    _curve_options(frf)
    curve = sub.add_parser("curve", help="periodic responses at a fixed frequency as one model "
                           "parameter varies (alpha, b, zeta, Fm, Fp, a chain's clutch.K, ...), "
                           "with stability, bifurcations and period-doubled branches")
    _model_options(curve, FRF_CASE)
    curve.add_argument("--vary", required=True, metavar="NAME",
                       help="the parameter continued (omega gives the frequency response)")
    curve.add_argument("--from", dest="start", type=_finite, required=True, metavar="A",
                       help="start value of the parameter (the curve starts from a solve there)")
    curve.add_argument("--to", dest="end", type=_finite, required=True, metavar="B",
                       help="end value of the parameter")
    curve.add_argument("--omega", type=_finite, default=None,
                       help=f"the fixed excitation frequency (default {DEFAULT_OMEGA})")
    curve.add_argument("--omega-unit", choices=("dimensionless", "rad/s"),
                       default="dimensionless")
    _curve_options(curve)
    pk = sub.add_parser("peaks", help="every resonance peak of a measure on the frequency "
                        "response, located exactly, with its order, stability and (with "
                        "--sensitivity) the derivatives of its value and frequency")
    _model_options(pk, FRF_CASE)
    pk.add_argument("--omega-start", type=_finite, default=None,
                    help=f"start frequency (default {FRF_RANGE[0]})")
    pk.add_argument("--omega-end", type=_finite, default=None,
                    help=f"end frequency (default {FRF_RANGE[1]})")
    pk.add_argument("--omega-unit", choices=("dimensionless", "rad/s"), default="dimensionless")
    pk.add_argument("--measure", default="p2p",
                    help="rms, p2p, max, min, max_abs, mean, harmonic:K, torque_p2p, with "
                         "@SELECTOR for chains (e.g. p2p@clutch, rms@accel:gear); default p2p")
    pk.add_argument("--sensitivity", default="", metavar="NAMES",
                    help="comma-separated model parameters (e.g. b,alpha): derivatives of each "
                         "peak's value and Omega by the adjoint")
    _curve_options(pk)
    loc = sub.add_parser("locus", help="loci of folds, period doublings or Neimark-Sacker "
                         "points in (omega, NAME): each special point of the frequency response "
                         "continued in a second parameter, exactly on the bifurcation")
    loc.add_argument("kind", choices=("fold", "period-doubling", "neimark-sacker", "peak"))
    loc.add_argument("--measure", default="p2p",
                     help="the measure whose peaks a 'peak' locus follows (default p2p)")
    _model_options(loc, FRF_CASE)
    loc.add_argument("--vary", required=True, metavar="NAME", help="the second parameter")
    loc.add_argument("--from", dest="start", type=_finite, required=True, metavar="A",
                     help="one end of its range (the range must hold the model's value)")
    loc.add_argument("--to", dest="end", type=_finite, required=True, metavar="B",
                     help="the other end")
    loc.add_argument("--omega-start", type=_finite, default=None,
                     help=f"frequency range of the loci (default {FRF_RANGE[0]})")
    loc.add_argument("--omega-end", type=_finite, default=None,
                     help=f"(default {FRF_RANGE[1]})")
    loc.add_argument("--omega-unit", choices=("dimensionless", "rad/s"), default="dimensionless")
    _curve_options(loc)
    from clearance_hbm import cli_optimise, cli_sweep

    cli_sweep.add_parser(sub)
    cli_optimise.add_parser(sub)
    val = sub.add_parser("validate", help="re-check a saved frf result by shooting: HBM vs "
                         "time-domain max/min/mean and Hill vs monodromy stability")
    val.add_argument("result_dir", help="directory written by clearance-hbm frf --out")
    val.add_argument("--points", type=_integer, default=6, help="points per branch (default 6)")
    val.add_argument("--tol", type=_finite, default=1e-4,
                     help="tolerance on max/min/mean (default 1e-4)")
    val.add_argument("--json", action="store_true", help="rows as JSON on stdout")
    point = sub.add_parser("point", help="harmonic balance at one frequency")
    _model_options(point)
    _frequency_options(point)
    point.add_argument("--harmonics", type=_integer, default=12, help="H (n_max), default 12")
    point.add_argument("--samples", type=_integer, default=256, help="AFT samples N, default 256")
    point.add_argument("--subharmonic", type=_integer, default=1, help="q: period q 2pi/w")
    point.add_argument("--method", choices=("newton", "kinsol"), default="newton",
                       help="CasADi rootfinder plugin")
    point.add_argument("--max-iter", type=_integer, default=50, help="Newton iterations per try")
    point.add_argument("--initial", metavar="FILE",
                       help="start Newton from these coefficients (the JSON of point --json, "
                            "a JSON list, or numbers in a text file) to pick one of several "
                            "coexisting solutions")
    point.add_argument("--no-fallback", action="store_true",
                       help="Newton from the initial guess only: no amplitude homotopy, no "
                            "simulated guess, no IPOPT least squares")
    sim = sub.add_parser("simulate", help="time integration (Dormand-Prince) to steady state")
    _model_options(sim)
    _frequency_options(sim)
    sim.add_argument("--integrator", choices=("DOP853", "RK45"), default="DOP853")
    sim.add_argument("--harmonics", type=_integer, default=12,
                     help="harmonics of the reported Fourier coefficients of the steady state")
    sim.add_argument("--samples", type=_integer, default=2048,
                     help="samples per excitation period of the recorded steady state")
    sim.add_argument("--max-periods", type=_integer, default=3000)
    sim.add_argument("--subharmonic", type=_integer, default=None,
                     help="expected period in excitation periods; the detected period is "
                          "compared with it (detection covers 1..8)")
    sim.add_argument("--quiet", action="store_true", help="no progress on stderr")
    sim.add_argument("--progress", action="store_true",
                     help="progress lines on stderr even when it is not a terminal")
    study = sub.add_parser("study", help="run one of the paper's studies (figures and tables) "
                           "into studies_out/NAME; 'list' shows them, 'all' runs every one")
    study.add_argument("name", help="study name (see 'clearance-hbm study list'), list or all")
    study.add_argument("--quick", action="store_true",
                       help="reduced version (fewer frequencies / harmonics), seconds per study")
    study.add_argument("--out", default=None, metavar="DIR",
                       help="output folder (default studies_out/NAME; with 'all', DIR/NAME)")
    study.add_argument("--quiet", action="store_true", help="print nothing but errors")
    study.add_argument("--check", action="store_true",
                       help="re-run the study's recorded result from scratch (table3)")
    return parser


def model_from_args(args: argparse.Namespace, default_case: str | None = None):
    flags = {k: getattr(args, k) for k in ("I", "K", "C", "zeta", "alpha", "b", "b_plus",
                                           "b_minus", "Tm", "Tp", "Fm", "Fp", "sharpness")}
    given = {k: v for k, v in flags.items() if v is not None}
    if args.model_file and args.case:
        raise InputError("give a model file or --case, not both")
    if (args.model_file or args.case) and given:
        raise InputError(f"model flags ({', '.join('--' + k for k in given)}) apply to the "
                         "built-in sdof model only; use --set NAME=VALUE to change a file's or "
                         "case's parameters")
    if args.model_file:
        model = load_model(args.model_file)
    elif args.case:
        model = get_case(args.case)
        if args.case in INFERRED:
            print(f"note: case {args.case} uses inferred parameters (Table 3 of the paper is "
                  "missing)", file=sys.stderr)
    elif default_case is not None and not given:
        model = get_case(default_case)
        print(f"note: no model given, using the built-in case {default_case}"
              + (" (inferred parameters: Table 3 of the paper is missing)"
                 if default_case in INFERRED else ""), file=sys.stderr)
    else:
        base = default_case or "fig14"
        model = _sdof_from_flags(given, _normalised(get_case(base)))
        if default_case is not None:  # (point and simulate say theirs in --help)
            print(f"note: sdof flags given; the others are those of the built-in case {base}",
                  file=sys.stderr)
    if args.set:
        model = model.with_parameters(**dict(args.set))
    return model


def _normalised(model: SdofModel) -> dict[str, float]:
    """zeta, alpha, b, Fm, Fp of an sdof case (the defaults of the sdof flags)."""
    return {"zeta": model.zeta, "alpha": model.clearance.alpha, "b": model.clearance.b_plus,
            "Fm": model.excitation.mean / model.I,
            "Fp": model.excitation.harmonics[0].amplitude / model.I}


def _sdof_from_flags(f: dict[str, float], defaults: dict[str, float] = DEFAULTS) -> SdofModel:
    from formulation.clearance import Clearance
    from formulation.excitation import Excitation

    for a, b in (("C", "zeta"), ("Tm", "Fm"), ("Tp", "Fp"), ("b", "b_plus"), ("b", "b_minus")):
        if a in f and b in f:
            raise InputError(f"give --{a} or --{b.replace('_', '-')}, not both")
    if ("b_plus" in f) != ("b_minus" in f):
        raise InputError("an asymmetric clearance needs both --b-plus and --b-minus")
    # I, K and zeta enter C = 2 zeta sqrt(K I) before the model validates them
    I, K = check_positive("I", f.get("I", 1.0)), check_positive("K", f.get("K", 1.0))
    C = f["C"] if "C" in f else 2.0 * check_nonnegative(
        "zeta", f.get("zeta", defaults["zeta"])) * math.sqrt(K * I)
    alpha = f.get("alpha", defaults["alpha"])
    sharp = f.get("sharpness")
    if "b_plus" in f:
        clr = Clearance(alpha, f["b_plus"], f["b_minus"], sharp)
    else:
        clr = Clearance.symmetric(alpha, f.get("b", defaults["b"]), sharp)
    Tm = f["Tm"] if "Tm" in f else I * f.get("Fm", defaults["Fm"])
    Tp = f["Tp"] if "Tp" in f else I * f.get("Fp", defaults["Fp"])
    return SdofModel(I, C, K, clr, Excitation.single(Tm, Tp))


def _omega(args: argparse.Namespace, model) -> tuple[float, float]:
    """(omega in the user's unit, omega in rad/s)."""
    value = DEFAULT_OMEGA if args.omega is None else args.omega
    if value <= 0:
        raise InputError(f"omega must be > 0 (got {value:g})")
    _check_omega("omega", value, args.omega_unit, model.reference_frequency())
    if args.omega_unit == "rad/s":
        return value, value
    return value, value * model.reference_frequency()


def _print_table(title: str, data: dict[str, Any]) -> None:
    print(title)
    keys = ("mean", "max", "min", "rms", "p2p", "regime", "mean_stage", "period", "converged",
            "iterations", "residual_norm", "method", "message")
    for k in keys:
        if k in data and data[k] not in (None, ""):
            v = data[k]
            print(f"  {k:<14}{v:.8g}" if isinstance(v, float) else f"  {k:<14}{v}")


def _plot(path: str, t, series: dict, model, title: str) -> None:
    from formulation.equations import numeric_equations

    from clearance_hbm.plots import plot_time_history

    couplings = numeric_equations(model).couplings
    out = plot_time_history(path, t, series, couplings[0].clearance if couplings else None, title)
    print(f"plot written to {out}", file=sys.stderr)


def _read_coefficients(path: str, size: int):
    """Coefficients for --initial: the "coefficients" of a JSON object (point --json writes
    one), a JSON list, or whitespace / comma separated numbers."""
    import numpy as np

    try:
        text = open(path).read()
    except OSError as exc:
        raise InputError(f"--initial {path}: cannot be read ({exc.strerror})") from None
    try:
        data = json.loads(text)
        if isinstance(data, dict):
            data = data.get("coefficients")
        values = np.asarray(data, dtype=float).ravel()
    except (json.JSONDecodeError, TypeError, ValueError):
        try:
            values = np.array([float(v) for v in re.split(r"[\s,]+", text.strip()) if v])
        except ValueError:
            raise InputError(f"--initial {path}: not JSON coefficients nor a list of numbers"
                             ) from None
    if values.size != size or not np.all(np.isfinite(values)):
        raise InputError(f"--initial {path}: needs {size} finite coefficients for this model "
                         f"and --harmonics (got {values.size})")
    return values


def run_point(args: argparse.Namespace) -> int:
    from clearance_hbm.point import HOMOTOPY, PointOptions, solve_point
    from continuation.newton import NewtonOptions

    if args.plot:
        check_file_output(args.plot, "--plot")
    model = model_from_args(args)
    settings = HBSettings(args.harmonics, args.samples, args.subharmonic)
    omega, omega_rad = _omega(args, model)
    initial = None if args.initial is None else _read_coefficients(
        args.initial, model.ndof * settings.size)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sol = solve_point(model, omega_rad, settings, PointOptions(
            NewtonOptions(method=args.method, max_iter=args.max_iter,
                          fallback=not args.no_fallback),
            homotopy=None if args.no_fallback else HOMOTOPY,
            simulation_guess=not args.no_fallback), initial)
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    data = {"omega": omega, "omega_unit": args.omega_unit, **sol.as_dict(), "message": sol.message}
    if args.plot:
        t, values = sol.time_series(points=2048)
        _plot(args.plot, t, {f"HBM, H = {settings.harmonics}": values}, model,
              f"HBM at Omega = {omega:g} ({args.omega_unit}), q = {settings.subharmonic}")
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        _print_table(f"HBM  Omega = {omega:g} ({args.omega_unit}), H = {settings.harmonics}, "
                     f"N = {settings.samples}, q = {settings.subharmonic}", data)
    if not sol.converged:
        print(f"clearance-hbm point: error: Newton did not converge after {sol.iterations} "
              f"iterations (residual {sol.residual_norm:.3g}); {sol.message}", file=sys.stderr)
        return 1
    return 0


def run_simulate(args: argparse.Namespace) -> int:
    from simulation import SimulationOptions, simulate

    if args.plot:
        check_file_output(args.plot, "--plot")
    model = model_from_args(args)
    omega, omega_rad = _omega(args, model)
    if args.subharmonic is not None and args.subharmonic < 1:
        raise InputError(f"subharmonic must be an integer >= 1 (got {args.subharmonic})")
    # progress on a terminal (overwritten in place), or as lines when asked for with --progress
    tty = sys.stderr.isatty()
    show = not args.quiet and (tty or args.progress)
    last = [0.0]

    def progress(periods: int, change: float) -> None:
        now = time.monotonic()
        if show and now - last[0] > 0.5:
            last[0] = now
            text = f"simulating: {periods} periods, period-map change {change:.2e}"
            print(f"\r{text}" if tty else text, end="" if tty else "\n", file=sys.stderr,
                  flush=True)

    if args.harmonics < 1:
        raise InputError(f"harmonics must be an integer >= 1 (got {args.harmonics})")
    if args.samples < 2 * args.harmonics + 1:
        raise InputError(f"samples must be >= 2*harmonics+1 = {2 * args.harmonics + 1} "
                         f"(got {args.samples})")
    options = SimulationOptions(method=args.integrator, max_periods=args.max_periods,
                                record_samples=args.samples, progress=progress)
    result = simulate(model, omega_rad, options=options)
    if show and tty and last[0]:
        print(file=sys.stderr)
    data = {"omega": omega, "omega_unit": args.omega_unit, **result.as_dict(),
            "coefficients": [float(v) for v in result.coefficients(args.harmonics)]}
    if args.plot:
        _plot(args.plot, result.t - result.t0, {f"simulation, {args.integrator}": result.output},
              model, f"Simulation at Omega = {omega:g} ({args.omega_unit}), period "
              f"{result.period} T")
    if args.subharmonic is not None and result.period != args.subharmonic:
        print(f"note: expected period {args.subharmonic}, detected {result.period}",
              file=sys.stderr)
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        _print_table(f"Simulation  Omega = {omega:g} ({args.omega_unit}), {args.integrator}", data)
    return 0


def _frf_options(args: argparse.Namespace):
    from clearance_hbm.frf import FRFOptions
    from continuation.problem import ContinuationOptions

    kw: dict = {}
    if args.max_step is not None:
        kw.update(max_step=check_positive("max-step", args.max_step),
                  step=min(ContinuationOptions().step, args.max_step))
        if args.max_step < ContinuationOptions().min_step:
            raise InputError(f"max-step must be >= {ContinuationOptions().min_step:g} (the "
                             f"smallest step; got {args.max_step:g})")
    if args.max_points is not None:
        kw["max_points"] = check_int("max-points", args.max_points, 2)
    cont = ContinuationOptions(**kw)
    return FRFOptions(continuation=cont, stability=not args.no_stability,
                      stability_method=args.stability_method,
                      stability_screen=not args.hill_everywhere,
                      branch_switching=not args.no_branch_switching, max_period=args.max_period)


def _progress_printer(args: argparse.Namespace, command: str, model=None,
                      settings: HBSettings | None = None):
    from clearance_hbm.frf import Progress

    tty = sys.stderr.isatty()
    show = not args.quiet
    last = [0.0]
    if show and model is not None and settings is not None:
        # the first point costs the build of the CasADi Functions: say so before it starts
        print(f"{command}: building the harmonic-balance residual ({model.ndof * settings.size} "
              "unknowns) and solving at the start ...", file=sys.stderr, flush=True)

    def progress(p: Progress) -> None:
        now = time.monotonic()
        if show and (p.done or now - last[0] > (0.2 if tty else 2.0)):
            last[0] = now
            where = f"Omega {p.Omega:.5f}" if p.vary == "omega" else f"{p.vary} {p.value:.6g}"
            text = (f"{command}: branch {p.branch} (period {p.q}) at {where}, "
                    f"{p.points} points on it, {p.total_points} in all, {p.special} special "
                    f"point(s), {p.elapsed:.1f} s")
            print(f"\r{text:<100}" if tty else text, end="" if tty and not p.done else "\n",
                  file=sys.stderr, flush=True)
    return progress


def _computed(compute):
    """Run a computation, turning its warnings into one line each on stderr."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = compute()
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    return result


def _write_result(out: str, write) -> list:
    """Write a result folder whole or not at all (clearance_hbm.output); the paths returned
    are those of the folder in place."""
    from clearance_hbm.output import result_directory
    from continuation.interrupts import checkpoint

    checkpoint()  # an interrupt during the computation stops here, before any file
    target = check_output(out)
    with result_directory(target) as d:
        files = write(d)
    return [target / os.path.relpath(f, d) for f in files]


def _frequency_range(args: argparse.Namespace, model) -> tuple[float, float]:
    """--omega-start / --omega-end (defaults FRF_RANGE), checked, in the user's unit."""
    start = FRF_RANGE[0] if args.omega_start is None else args.omega_start
    end = FRF_RANGE[1] if args.omega_end is None else args.omega_end
    for name, v in (("omega-start", start), ("omega-end", end)):
        if v <= 0:
            raise InputError(f"{name} must be > 0 (got {v:g})")
        _check_omega(name, v, args.omega_unit, model.reference_frequency())
    return start, end


def _report_curve(args: argparse.Namespace, response) -> int:
    """Write a curve's files and print (or --json) its summary; frf and curve alike."""
    from clearance_hbm.plots import plot_frequency_response
    from clearance_hbm.results_io import save_response

    def write(d):
        files = save_response(response, d)
        files.append(plot_frequency_response(response, d / "frf.png"))
        if response.options.get("stability"):
            files.append(plot_frequency_response(response, d / "frf_rms.png", quantity="rms"))
        return files

    files = _write_result(args.out, write)
    w_r = response.reference_frequency
    curve = response.vary != "omega"

    def span(b):
        if not len(b):
            return None
        v = b.values if curve else b.omega / w_r
        return [float(v.min()), float(v.max())]

    key = f"{response.vary}_range" if curve else "Omega_range"
    summary = {
        "message": response.message,
        "branches": [{"index": b.index, "q": b.q, "parent": b.parent, "points": len(b),
                      key: span(b), "message": b.message} for b in response.branches],
        "special_points": [{"kind": sp.kind, "Omega": sp.omega / w_r, "branch": sp.branch,
                            "detail": sp.detail, **({response.vary: sp.parameter}
                                                    if curve else {})}
                           for sp in response.special_points],
        "files": [str(f) for f in files],
    }
    status = 0 if response.status == "complete" else 1
    summary = {"status": response.status, "status_reason": response.status_reason, **summary}
    if args.json:
        print(json.dumps(summary, indent=2))
        return status
    if status:
        print(f"INCOMPLETE: {response.status_reason}")
    print(response.message)
    label = response.vary if curve else "Omega"
    for b in summary["branches"]:
        rng = b[key]
        origin = "" if b["parent"] is None else f", switched from branch {b['parent']}"
        where = "" if rng is None else f", {label} {rng[0]:.5f} .. {rng[1]:.5f}"
        print(f"  branch {b['index']}: period {b['q']}{origin}, {b['points']} points"
              f"{where}; {b['message']}")
    for sp in summary["special_points"]:
        at = f"{label} {sp[response.vary]:.6f}  " if curve else ""
        print(f"  {sp['kind']:<16} {at}Omega {sp['Omega']:.6f}  branch {sp['branch']}  "
              f"{sp['detail']}")
    print("written: " + ", ".join(summary["files"]))
    return status


def run_frf(args: argparse.Namespace) -> int:
    check_output(args.out)  # before any work
    from clearance_hbm.frf import frequency_response

    model = model_from_args(args, FRF_CASE)
    settings = HBSettings(args.harmonics, args.samples, args.subharmonic)
    start, end = _frequency_range(args, model)
    scale = 1.0 if args.omega_unit == "rad/s" else model.reference_frequency()
    options = _frf_options(args)
    progress = _progress_printer(args, "frf", model, settings)
    response = _computed(lambda: frequency_response(model, start * scale, end * scale,
                                                    settings, options, progress))
    return _report_curve(args, response)


def run_curve(args: argparse.Namespace) -> int:
    check_output(args.out)  # before any work
    from clearance_hbm.frf import frequency_response, parameter_curve
    from clearance_hbm.problem import OMEGA, ParameterLens

    model = model_from_args(args, FRF_CASE)
    settings = HBSettings(args.harmonics, args.samples, args.subharmonic)
    options = _frf_options(args)
    progress = _progress_printer(args, "curve", model, settings)
    scale = 1.0 if args.omega_unit == "rad/s" else model.reference_frequency()
    if args.start == args.end:
        raise InputError(f"--from and --to must differ (both {args.start:g})")
    if args.vary == OMEGA:
        if args.omega is not None:
            raise InputError("--omega is the continued quantity with --vary omega; give "
                             "--from and --to only")
        for name, v in (("from", args.start), ("to", args.end)):
            if v <= 0:
                raise InputError(f"--{name} must be > 0 for omega (got {v:g})")
        response = _computed(lambda: frequency_response(
            model, args.start * scale, args.end * scale, settings, options, progress))
        return _report_curve(args, response)
    lens = ParameterLens.of(model, args.vary)  # unknown names fail before any work
    for v in (args.start, args.end):
        lens.model_at(model, v)
    omega, omega_rad = _omega(args, model)
    response = _computed(lambda: parameter_curve(model, args.vary, args.start, args.end,
                                                 omega_rad, settings, options, progress))
    return _report_curve(args, response)


def run_peaks(args: argparse.Namespace) -> int:
    check_output(args.out)  # before any work
    import csv

    from clearance_hbm.frf import frequency_response
    from clearance_hbm.peaks import find_peaks, peaks_table
    from clearance_hbm.problem import ParameterLens
    from formulation.measures import parse_measure

    model = model_from_args(args, FRF_CASE)
    settings = HBSettings(args.harmonics, args.samples, args.subharmonic)
    names = [n.strip() for n in args.sensitivity.split(",") if n.strip()]
    for name in names:
        ParameterLens.of(model, name)
    parse_measure(args.measure, model, settings)  # bad input before any work
    start, end = _frequency_range(args, model)
    scale = 1.0 if args.omega_unit == "rad/s" else model.reference_frequency()
    options = _frf_options(args)
    progress = _progress_printer(args, "peaks", model, settings)
    response = _computed(lambda: frequency_response(model, start * scale, end * scale,
                                                    settings, options, progress))
    peaks = _computed(lambda: find_peaks(response, args.measure, names))
    from clearance_hbm.results_io import save_response

    header, rows = peaks_table(peaks, names)
    data = {"measure": args.measure, "message": response.message,
            "peaks": [p.as_dict() for p in peaks], "sensitivity": names}

    def write(d):
        files = save_response(response, d)
        with open(d / "peaks.csv", "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(header)
            for row in rows:
                writer.writerow([repr(float(v)) if isinstance(v, float) else v for v in row])
        with open(d / "peaks.json", "w") as fh:
            json.dump(data, fh, indent=1)
        return files + [d / "peaks.csv", d / "peaks.json"]

    files = _write_result(args.out, write)
    if args.json:
        print(json.dumps({k: v for k, v in data.items()} | {"files": [str(f) for f in files]},
                         indent=2, default=float))
        return 0
    print(f"{len(peaks)} peak(s) of {args.measure}; {response.message}")
    for p in peaks:
        sens = "  ".join(f"d/d{n}: value {s['value']:+.5g}, Omega {s['Omega']:+.5g}"
                         for n, s in p.sensitivities.items())
        stable = {True: "stable", False: "unstable", None: "?"}[p.stable]
        print(f"  branch {p.branch} (period {p.q}) Omega {p.Omega:.6f}  {args.measure} "
              f"{p.value:.6g}  {stable:<8} {p.order} (k = {p.k})"
              f"{'' if p.located else '  NOT LOCATED'}  {sens}")
    print("written: " + ", ".join(str(f) for f in files))
    return 0 if all(p.located for p in peaks) else 1


def run_locus(args: argparse.Namespace) -> int:
    check_output(args.out)  # before any work
    from clearance_hbm.loci import LocusOptions, locus, save_loci
    from clearance_hbm.problem import ParameterLens

    model = model_from_args(args, FRF_CASE)
    settings = HBSettings(args.harmonics, args.samples, args.subharmonic)
    start, end = _frequency_range(args, model)
    lens = ParameterLens.of(model, args.vary)  # bad names and ranges fail before any work
    for v in (args.start, args.end):
        lens.model_at(model, v)
    scale = 1.0 if args.omega_unit == "rad/s" else model.reference_frequency()
    options = LocusOptions(frf=_frf_options(args))
    progress = _progress_printer(args, "locus", model, settings)
    if args.kind == "peak":
        from formulation.measures import parse_measure

        parse_measure(args.measure, model, settings)
    result = _computed(lambda: locus(model, args.kind, args.vary, args.start, args.end,
                                     start * scale, end * scale, settings, options, progress,
                                     args.measure))
    files = _write_result(args.out, lambda d: save_loci(result, d))
    w_r = result.reference_frequency
    summary = {"message": result.message,
               "loci": [{"index": lc.index, "start_Omega": lc.start.omega / w_r,
                         "points": len(lc.points), "success": lc.success,
                         "messages": lc.messages} for lc in result.loci],
               "codimension_two": [{"kind": e.kind, "locus": e.locus, "Omega": e.omega / w_r,
                                    args.vary: e.parameter, "detail": e.detail}
                                   for e in result.events],
               "skipped": result.skipped, "files": [str(f) for f in files]}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(result.message)
        for lc in summary["loci"]:
            print(f"  locus {lc['index']} from Omega {lc['start_Omega']:.6f}: {lc['points']} "
                  f"points; " + "; ".join(lc["messages"]))
        for e in summary["codimension_two"]:
            print(f"  {e['kind']:<22} locus {e['locus']}  {args.vary} {e[args.vary]:.6g}  "
                  f"Omega {e['Omega']:.6f}  {e['detail']}")
        for s in result.skipped:
            print(f"  skipped: {s}")
        print("written: " + ", ".join(summary["files"]))
    return 0 if all(lc.success for lc in result.loci) else 1


def _run_optimise(args: argparse.Namespace) -> int:
    from clearance_hbm import cli_optimise

    return cli_optimise.run(args)


def _run_sweep(args: argparse.Namespace) -> int:
    from clearance_hbm import cli_sweep

    return cli_sweep.run(args)


def run_validate(args: argparse.Namespace) -> int:
    from clearance_hbm.results_io import load_response, plain
    from clearance_hbm.validate import format_table, validate_response

    tol = check_positive("tol", args.tol)
    check_int("--points", args.points, 1)
    response = load_response(args.result_dir)
    rows = validate_response(response, per_branch=args.points)
    if args.json:
        # an infinite uncertainty (a tangential crossing) as "inf": JSON has no infinity
        print(json.dumps(plain([r.as_dict() for r in rows], infinity_as_text=True), indent=2))
    else:
        print(format_table(rows, tol))
    return 0 if all(r.passes(tol) for r in rows) else 1


def run_study_command(args: argparse.Namespace) -> int:
    from pathlib import Path

    import studies
    from studies.runner import DEFAULT_ROOT, run_module

    if args.name == "list":
        for name in studies.STUDIES:
            print(f"{name:<10} {studies.load(name).TITLE}")
        return 0
    names = list(studies.STUDIES) if args.name == "all" else [args.name]
    modules = [studies.load(n) for n in names]  # unknown names fail before anything runs
    for module in modules:
        if args.out is None:
            out = None
        else:
            out = Path(args.out) / module.NAME if args.name == "all" else Path(args.out)
        run_module(module, args.quick, out, args.quiet, args.check)
    if args.name == "all" and not args.quiet:
        print(f"all {len(modules)} studies written under {args.out or DEFAULT_ROOT}/")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse has printed its one line (or --help)
        return int(exc.code or 0)
    from continuation.interrupts import deferred

    try:
        with deferred():
            return {"point": run_point, "simulate": run_simulate, "frf": run_frf,
                    "curve": run_curve, "locus": run_locus, "peaks": run_peaks,
                    "sweep": _run_sweep, "optimise": _run_optimise,
                    "validate": run_validate,
                    "study": run_study_command}[args.command](args)
    except KeyboardInterrupt:
        print(f"clearance-hbm {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of stdout went away (| head): not an error of ours
        with contextlib.suppress(OSError):
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - no flush errors at exit
        return 0
    except InputError as exc:
        print(f"clearance-hbm {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ConvergenceError as exc:
        print(f"clearance-hbm {args.command}: not converged: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # a bug, not bad input: say so in one line unless debugging
        if os.environ.get("CLEARANCE_HBM_DEBUG"):
            raise
        print(f"clearance-hbm {args.command}: internal error ({type(exc).__name__}): {exc} "
              "(set CLEARANCE_HBM_DEBUG=1 for the traceback)", file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
