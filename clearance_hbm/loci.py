"""Loci of special points in two parameters: folds, period doublings and Neimark-Sacker points
of the frequency response continued in (w, mu), mu any scalar of the model.

model -> frequency response at the model's own value of mu (:mod:`clearance_hbm.frf`) -> every
located special point of the asked kind -> its minimally augmented system
(:mod:`clearance_hbm.bifurcation_systems`: the harmonic balance plus a bordered test function,
exact Jacobians from CasADi) -> the generic engine (:mod:`continuation.pseudo_arclength`) in
y = (a, w, mu), both ways from the start, until w leaves the frequency range or mu its range.
Every point of a locus is therefore exactly on the bifurcation (to the corrector's tolerance).

Codimension-2 points met on the way are reported: a turning point of the locus in mu (on a fold
locus, a cusp, where the two folds of a hysteresis merge and it disappears; on a
period-doubling locus, the end of a period-doubling interval, where its two doublings meet and
the sub-harmonic region closes), and the points where a locus leaves the range. Two special
points on one locus (the two folds of one hysteresis) give one locus, not two.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from threadpoolctl import threadpool_limits

from continuation.problem import REACHED_BOUND, ContinuationOptions, ContinuationProblem
from continuation.pseudo_arclength import PseudoArclength, fold_event
from formulation.equations import Model
from formulation.errors import InputError
from formulation.residual import HBSettings
from formulation.solution import HBMSolution

from .bifurcation_systems import FoldSystem, NeimarkSackerSystem, PeriodDoublingSystem
from .branch import FOLD, NEIMARK_SACKER, PERIOD_DOUBLING, FrequencyResponse, SpecialPoint
from .frf import FRFOptions, Progress, frequency_response
from .problem import ParameterLens

#: command-line kinds -> (special-point kind, defining system, name of a turn in mu)
KINDS = {
    "fold": (FOLD, FoldSystem, "cusp"),
    "period-doubling": (PERIOD_DOUBLING, PeriodDoublingSystem, "doubling_interval_end"),
    "neimark-sacker": (NEIMARK_SACKER, NeimarkSackerSystem, "neimark_sacker_turn"),
    "peak": ("peak", None, "peak_turn"),
}
RANGE_EXIT = "range_exit"


@dataclass(frozen=True)
class LocusOptions:
    """continuation : steps of the locus (scaled arc length in (a, w, mu)). frf : the
    frequency response that finds the start points."""

    continuation: ContinuationOptions = ContinuationOptions(max_points=400)
    frf: FRFOptions = FRFOptions()

    def __post_init__(self) -> None:
        if not isinstance(self.continuation, ContinuationOptions):
            raise InputError("continuation must be a ContinuationOptions")
        if not isinstance(self.frf, FRFOptions):
            raise InputError("frf must be an FRFOptions")


@dataclass
class LocusPoint:
    omega: float
    parameter: float
    coefficients: np.ndarray
    residual: float  # max |G| of the defining system (harmonic balance and test function)


@dataclass
class CodimTwo:
    """A codimension-2 point or an end met on a locus."""

    kind: str
    locus: int
    omega: float
    parameter: float
    detail: str = ""


@dataclass
class Locus:
    index: int
    kind: str
    start: SpecialPoint
    settings: HBSettings
    points: list[LocusPoint] = field(default_factory=list)
    events: list[CodimTwo] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)  # one per direction followed
    success: bool = True
    engine: Any = field(default=None, repr=False, compare=False)  # to solve on it again

    def at(self, mu: float) -> list[LocusPoint]:
        """The locus's points at exactly mu (one per crossing of mu), each solved on the
        defining system with mu fixed from the interpolation of its bracketing points."""
        out = []
        system = self.engine.problem.evaluate.__self__
        nvar = system.nvar
        jw, jmu = getattr(system, "index_w", nvar), getattr(system, "index_mu", nvar + 1)
        for a, b in zip(self.points, self.points[1:]):
            if (a.parameter - mu) * (b.parameter - mu) > 0 or a.parameter == b.parameter:
                continue
            s = (mu - a.parameter) / (b.parameter - a.parameter)
            y = system.start(a.coefficients.ravel() + s * (b.coefficients.ravel()
                                                           - a.coefficients.ravel()),
                             a.omega + s * (b.omega - a.omega), float(mu))
            fixed = self.engine.correct_fixed(y, jmu)
            if fixed is not None:
                out.append(_point(system, fixed[0], jw, jmu, fixed[2]))
        return out


@dataclass
class LocusResult:
    model: Model
    kind: str
    vary: str
    omega_range: tuple[float, float]
    parameter_range: tuple[float, float]
    response: FrequencyResponse
    loci: list[Locus] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    message: str = ""
    seconds: float = 0.0
    measure: str = ""  # the measure of a peak locus

    @property
    def reference_frequency(self) -> float:
        return float(self.model.reference_frequency())

    @property
    def events(self) -> list[CodimTwo]:
        return [e for lc in self.loci for e in lc.events]


def locus(model: Model, kind: str, name: str, start: float, end: float,
          omega_start: float, omega_end: float, settings: HBSettings = HBSettings(),
          options: LocusOptions = LocusOptions(),
          progress: Callable[[Progress], None] | None = None,
          measure: str = "p2p") -> LocusResult:
    """Loci of the special points of ``kind`` (``fold``, ``period-doubling``,
    ``neimark-sacker``, or ``peak``: the peaks of ``measure``) of the frequency response over
    [omega_start, omega_end] (rad/s), continued in (w, ``name``) with ``name`` in
    [start, end] (from the model's own value). A peak locus shows how a peak's frequency and
    value move with the parameter; it turns in mu where the peak merges with a trough.

    Raises InputError (before any output) for an unknown kind or parameter, a range outside
    the parameter's domain, or no special point of the kind on the response."""
    if kind not in KINDS:
        raise InputError(f"kind must be one of {', '.join(KINDS)} (got {kind!r})")
    if not isinstance(options, LocusOptions):
        raise InputError("options must be a LocusOptions")
    lens = ParameterLens.of(model, name)
    for label, v in (("start", start), ("end", end)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or \
                not math.isfinite(v):
            raise InputError(f"{name} {label} must be a finite number (got {v!r})")
        lens.model_at(model, float(v))
    if start == end:
        raise InputError(f"the {name} range must not be empty")
    mu_lo, mu_hi = sorted((float(start), float(end)))
    if not mu_lo <= lens.value <= mu_hi:
        raise InputError(f"the {name} range [{mu_lo:g}, {mu_hi:g}] must hold the model's own "
                         f"value {lens.value:g}, where the loci start")
    sp_kind, system_type, turn_name = KINDS[kind]
    if sp_kind == NEIMARK_SACKER and model.ndof < 2:
        raise InputError("Neimark-Sacker points need a model with ndof >= 2")
    frf_options = options.frf if options.frf.stability or sp_kind == FOLD else FRFOptions(
        **{**options.frf.__dict__, "stability": True})
    clock = time.perf_counter()
    response = frequency_response(model, omega_start, omega_end, settings, frf_options,
                                  progress)
    w_r = model.reference_frequency()
    if sp_kind == "peak":
        from .peaks import find_peaks

        specials = []
        for p in find_peaks(response, measure):
            if p.located:
                specials.append(SpecialPoint("peak", p.omega, p.branch, p.index,
                                             p.coefficients, None, f"{measure} {p.value:.6g}"))
    else:
        specials = [sp for sp in response.special_points if sp.kind == sp_kind]
    if not specials:
        raise InputError(f"no {kind} point on the frequency response over Omega "
                         f"{omega_start / w_r:g}-{omega_end / w_r:g} at {name} = "
                         f"{lens.value:g}: nothing to continue")
    result = LocusResult(model, kind, name, tuple(sorted((omega_start, omega_end))),
                         (mu_lo, mu_hi), response, measure=measure if kind == "peak" else "")
    with threadpool_limits(limits=options.frf.blas_threads or None, user_api="blas"):
        for sp in specials:
            branch = response.branch(sp.branch)
            if any(_passes(lc, sp, branch.settings, lens.value) for lc in result.loci):
                result.skipped.append(f"{sp.kind} at Omega {sp.omega / w_r:.6g} (branch "
                                      f"{sp.branch}) lies on an earlier locus")
                continue
            if sp_kind == "peak":
                from formulation.measures import parse_measure

                from .peaks import PeakLocusSystem

                system = PeakLocusSystem(model, branch.settings, parse_measure(
                    measure, model, branch.settings), lens)
            else:
                system = system_type(model, branch.settings, dp=lens.direction(
                    len(model.parameters())), mu_base=lens.value)
            lc = _follow(system, sp, branch.settings, len(result.loci), lens, result, options,
                         turn_name)
            result.loci.append(lc)
    result.seconds = time.perf_counter() - clock
    n_pts = sum(len(lc.points) for lc in result.loci)
    result.message = (f"{len(result.loci)} {kind} locus/loci, {n_pts} points, "
                      f"{len(result.events)} codimension-2 point(s)/end(s) in "
                      f"{result.seconds:.3g} s")
    return result


def _follow(system, sp: SpecialPoint, settings: HBSettings, index: int, lens: ParameterLens,
            result: LocusResult, options: LocusOptions, turn_name: str) -> Locus:
    """One locus through the special point ``sp``, followed both ways from the model's mu."""
    lc = Locus(index, result.kind, sp, settings)
    y0 = system.start(np.asarray(sp.coefficients, float).ravel(), sp.omega, lens.value)
    nvar = system.nvar
    jw, jmu = getattr(system, "index_w", nvar), getattr(system, "index_mu", nvar + 1)
    w_lo, w_hi = result.omega_range
    problem = ContinuationProblem(system.evaluate, system.scale(y0), parameter=jmu,
                                  bounds={jw: (w_lo, w_hi), jmu: result.parameter_range},
                                  names={jw: "w", jmu: lens.name})
    engine = PseudoArclength(problem, options.continuation)
    lc.engine = engine
    # the located point is on the bifurcation to the location's tolerance: put it on exactly
    fixed = engine.correct_fixed(y0)
    if fixed is None:
        lc.success = False
        lc.messages.append(f"the {sp.kind} at Omega {sp.omega / result.reference_frequency:.6g}"
                           " could not be put on its defining system (corrector failed)")
        return lc
    y0 = fixed[0]
    system.refresh(y0)
    turn = fold_event(problem, turn_name)
    halves = []
    for direction in (-1.0, 1.0):
        if (direction < 0 and lens.value <= result.parameter_range[0]) or \
                (direction > 0 and lens.value >= result.parameter_range[1]):
            continue
        system.start(y0[:nvar], float(y0[jw]), float(y0[jmu]))  # fresh borders at the start
        res = engine.run(y0, direction=direction, events=[turn],
                         monitor=lambda cp: system.refresh(cp.y))
        halves.append((direction, res))
        where = f"{lens.name} {res.points[-1].y[jmu]:.6g}, Omega " \
                f"{res.points[-1].y[jw] / result.reference_frequency:.6g}" if res.points else ""
        lc.messages.append(f"towards {'lower' if direction < 0 else 'higher'} {lens.name}: "
                           f"{res.message}" + (f" (last point at {where})" if where else ""))
        if not res.success:
            lc.success = False
        for ev in res.events:
            lc.events.append(CodimTwo(turn_name, index, float(ev.point.y[jw]),
                                      float(ev.point.y[jmu]), "located" if ev.located else
                                      "not refined"))
        if res.status == REACHED_BOUND and res.bound is not None:
            j, v = res.bound
            last = res.points[-1]
            lc.events.append(CodimTwo(RANGE_EXIT, index, float(last.y[jw]), float(last.y[jmu]),
                                      f"left the range at {problem.name(j)} = {v:.8g}"))
    for direction, res in halves:
        pts = [_point(system, cp.y, jw, jmu, cp.residual) for cp in res.points]
        if direction < 0:
            lc.points = pts[::-1] + lc.points
        else:
            lc.points = lc.points + (pts[1:] if lc.points else pts)
    return lc


def _point(system, y: np.ndarray, jw: int, jmu: int, residual: float) -> LocusPoint:
    coeffs = np.asarray(y[:system.nvar], float).reshape(system.model.ndof, -1).copy()
    return LocusPoint(float(y[jw]), float(y[jmu]), coeffs, residual)


def _passes(lc: Locus, sp: SpecialPoint, settings: HBSettings, mu0: float) -> bool:
    """Does the locus cross mu0 at the special point's frequency, on a branch of the same
    discretisation (so the special point lies on it)?"""
    if lc.settings != settings:
        return False
    tol = 1e-4 * abs(sp.omega)
    for a, b in zip(lc.points, lc.points[1:]):
        if (a.parameter - mu0) * (b.parameter - mu0) <= 0 and a.parameter != b.parameter:
            s = (mu0 - a.parameter) / (b.parameter - a.parameter)
            if abs(a.omega + s * (b.omega - a.omega) - sp.omega) <= tol:
                return True
    return False


def locus_table(result: LocusResult) -> tuple[list[str], list[list[Any]]]:
    """Rows of loci.csv: locus, kind, omega, Omega, <NAME>, max, min, mean (of the critical
    solution's primary response), residual (max |G| of the defining system)."""
    header = ["locus", "kind", "omega", "Omega", result.vary, "max", "min", "mean", "residual"]
    if result.kind == "peak":
        from formulation.measures import parse_measure

        header.append(result.measure)
    rows = []
    lens = ParameterLens.of(result.model, result.vary)
    w_r = result.reference_frequency
    for lc in result.loci:
        for pt in lc.points:
            model = lens.model_at(result.model, pt.parameter)
            s = HBMSolution(model, lc.settings, pt.omega, pt.coefficients, True, 0, 0.0).summary()
            row = [lc.index, lc.kind, pt.omega, pt.omega / w_r, pt.parameter, s.max, s.min,
                   s.mean, pt.residual]
            if result.kind == "peak":
                row.append(parse_measure(result.measure, model, lc.settings).value(
                    pt.coefficients.ravel(), pt.omega))
            rows.append(row)
    return header, rows


def save_loci(result: LocusResult, directory) -> list:
    """Write loci.csv, loci.json and loci.png (the loci in the (NAME, Omega) plane) into
    ``directory``; everything is computed before the first file is written."""
    import csv
    import io
    import json
    from pathlib import Path

    header, rows = locus_table(result)
    w_r = result.reference_frequency
    meta = {
        "kind": result.kind, "vary": result.vary, "message": result.message,
        "omega_range": list(result.omega_range), "parameter_range": list(result.parameter_range),
        "reference_frequency": w_r, "columns": header, "skipped": result.skipped,
        "loci": [{"index": lc.index, "settings": {"harmonics": lc.settings.harmonics,
                                                  "samples": lc.settings.samples,
                                                  "subharmonic": lc.settings.subharmonic},
                  "start": {"kind": lc.start.kind, "omega": lc.start.omega,
                            "Omega": lc.start.omega / w_r, "branch": lc.start.branch},
                  "points": len(lc.points), "success": lc.success, "messages": lc.messages}
                 for lc in result.loci],
        "codimension_two": [{"kind": e.kind, "locus": e.locus, "omega": e.omega,
                             "Omega": e.omega / w_r, result.vary: e.parameter,
                             "detail": e.detail} for e in result.events],
    }
    text = io.StringIO()
    writer = csv.writer(text)
    writer.writerow(header)
    for row in rows:
        writer.writerow([repr(float(v)) if isinstance(v, (float, np.floating)) else v
                         for v in row])
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    csv_path, json_path = directory / "loci.csv", directory / "loci.json"
    csv_path.write_text(text.getvalue())
    json_path.write_text(json.dumps(meta, indent=1) + "\n")
    return [csv_path, json_path, plot_loci(result, directory / "loci.png")]


def plot_loci(result: LocusResult, path, ax=None, colour: str | None = None):
    """The loci in the (NAME, Omega) plane, codimension-2 points marked; on ``ax`` if given
    (a study's panel), else written to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(6.5, 4.5))
    w_r = result.reference_frequency
    markers = {RANGE_EXIT: ("x", "leaves the range")}
    for name in {t for _, _, t in KINDS.values()}:
        markers[name] = ("o", name.replace("_", " "))
    shown = set()
    for lc in result.loci:
        mu = [p.parameter for p in lc.points]
        om = [p.omega / w_r for p in lc.points]
        ax.plot(mu, om, "-", color=colour or f"C{lc.index % 10}", lw=1.5,
                label=f"{result.kind} locus {lc.index} (from Omega "
                      f"{lc.start.omega / w_r:.4g})")
    for e in result.events:
        m, label = markers.get(e.kind, ("*", e.kind))
        ax.plot([e.parameter], [e.omega / w_r], m, color="k", ms=7, mfc="w" if m == "o" else
                None, ls="none", label=None if e.kind in shown else label, zorder=5)
        shown.add(e.kind)
    ax.set_xlabel(result.vary)
    ax.set_ylabel("Omega")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    if not own:
        return ax
    ax.set_title(f"{result.kind} loci in ({result.vary}, Omega)", fontsize=10)
    fig.tight_layout()
    from pathlib import Path

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)
