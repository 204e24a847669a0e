"""One task of a parameter sweep, as a worker runs it: the model at the task's parameter point,
its frequency response (:func:`clearance_hbm.frf.curve`, every ``frf`` option applies), and what
designers read off it.

Everything here runs in the worker process (a local pool's or a Dask worker's) and returns plain
Python and NumPy values; the collecting process turns them into table rows
(:mod:`clearance_hbm.sweep_store`). A worker receives the base problem (an
:class:`~clearance_hbm.problem.HBProblem`: data only) and the parameter values, and rebuilds
the CasADi Functions on first use; :func:`formulation.residual.build_residual` caches them per
structure in the process, so a worker builds them once for the whole sweep (parameter values
are inputs of the Functions).

The summary of one task (columns of ``summary.parquet``; Omega = w / w_r of the task's model):

- ``status`` ``ok``, ``incomplete`` (the response has branches but did not cover the range:
  :attr:`FrequencyResponse.status`; its message says why) or ``failed`` (no response: an
  invalid model, no periodic solution at the start, ...), ``message`` (the frequency
  response's message, or the error of a failed task), ``seconds`` (the task's time in the
  worker), ``points``, ``branches``, ``worker`` (host:pid);
- per measure M (``--measure``, :mod:`formulation.measures`; default ``p2p``):
  ``M_peaks``, every peak of M on every branch (:func:`clearance_hbm.peaks.find_peaks`: branch,
  q, Omega, value, stable, order, k, located); ``M_highest_peak`` / ``M_highest_stable_peak``
  and their ``_Omega``; ``M_highest`` / ``M_highest_stable``, the largest value of M over all
  points and located peaks (the stable ones) of all branches, whether at a peak or at a band
  edge, and their ``_Omega``;
- ``folds`` (count on all branches) and ``hysteresis_width``: the widest Omega interval between
  two successive folds of one branch (the overhang where the jump up and the jump down happen);
- ``period_doublings`` and ``period_doubling_Omega`` (all branches); ``pd_intervals``: per
  period-doubled branch switched at a doubling, the Omega interval from that doubling to where
  the branch came back to its parent (``closed``), or to its last point if it left the range,
  its period q, its ``parent`` branch and the doubling's Omega (``start``), and whether it is
  ``genuine`` (sub-harmonic content above
  :data:`MIN_SUBHARMONIC_CONTENT` somewhere on it); ``subharmonic``: a genuine period-doubled
  branch exists (with branch switching off: a period doubling exists);
- ``neimark_sacker`` and ``neimark_sacker_Omega``;
- ``unstable_fraction``: the share of the Omega band where the first branch (the period-q
  branch started at omega_start) has unstable points and no stable ones: where no stable
  response of the starting period exists. A segment between a stable and an unstable point is
  split at the special point located on it, else at its middle. NaN without stability.
"""

from __future__ import annotations

import bisect
import math
import os
import socket
import threading
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from formulation import fourier
from formulation.equations import numeric_equations
from formulation.errors import ConvergenceError, InputError
from formulation.measures import parse_measure
from formulation.summary import classify

from .branch import FOLD, NEIMARK_SACKER, PERIOD_DOUBLING, Branch, FrequencyResponse
from .frf import FRFOptions, curve
from .problem import HBProblem, ParameterLens, _derived
from .results_io import SUMMARY_COLUMNS, coefficient_columns, multiplier_columns

OK, FAILED, INCOMPLETE = "ok", "failed", "incomplete"
#: a period-doubled branch is a genuine sub-harmonic one where its content outside the
#: multiples of its parent's period exceeds this share somewhere (as in the Fig. 13 study)
MIN_SUBHARMONIC_CONTENT = 1e-3
#: one task at a time per process: a Dask worker started with several threads runs its tasks
#: one after the other (the residual caches and CasADi's Functions are per process, not per
#: thread); start one worker process per core instead (``--nworkers N --nthreads 1``)
_LOCK = threading.Lock()


@dataclass(frozen=True)
class Task:
    """One parameter point: its index in the sweep and the values, in the sweep's order."""

    index: int
    values: tuple[tuple[str, float], ...]

    @property
    def parameters(self) -> dict[str, float]:
        return dict(self.values)


@dataclass(frozen=True)
class TaskJob:
    """What every task of a sweep shares besides the base problem: the frequency range (in
    ``omega_unit``: ``dimensionless`` is Omega = w / w_r of each task's model), the frf
    options, the measures summarised and the widest coefficient table (harmonics of the most
    doubled branch)."""

    omega_start: float
    omega_end: float
    omega_unit: str
    options: FRFOptions
    measures: tuple[str, ...]
    harmonics_max: int
    ndof: int


@dataclass
class TaskResult:
    """What a worker sends back: the summary (column -> value) and the branch table (column ->
    array, None for a failed task)."""

    index: int
    values: tuple[tuple[str, float], ...]
    summary: dict[str, Any]
    branches: dict[str, np.ndarray] | None = None
    worker: str = ""
    extra: dict[str, Any] = field(default_factory=dict)


def ignore_sigint() -> None:
    """Initializer of a local worker process: Ctrl-C is the driver's to handle (it stops the
    workers); a worker interrupted while it waits for a task would print a traceback."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def model_at(model, values) -> Any:
    """The base model with the task's parameters set: names of ``model.parameters()`` first,
    then the derived scalars of the sdof model (zeta, Fm, Fp), which depend on I and K, each
    through :class:`ParameterLens` (an invalid value raises InputError naming it)."""
    items = list(values.items() if isinstance(values, dict) else values)
    derived = set(_derived(model))
    for name, v in [kv for kv in items if kv[0] not in derived] + \
            [kv for kv in items if kv[0] in derived]:
        model = ParameterLens.of(model, name).model_at(model, float(v))
    return model


def run_task(problem: HBProblem, job: TaskJob, task: Task) -> TaskResult:
    """The frequency response at one parameter point and its summary; never raises for a
    failed solve or an invalid model (the task is returned as failed with the message)."""
    with _LOCK:
        clock = time.perf_counter()
        worker = f"{socket.gethostname()}:{os.getpid()}"
        notes: list[str] = []
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                # the AFT sample-count advice comes once per process, when a residual is
                # built: the spec's notes give it once for the sweep (SweepSpec.notes)
                warnings.filterwarnings("ignore", message=".*recommended.*")
                warnings.filterwarnings("ignore", message=".*AFT evaluation.*")
                model = model_at(problem.model, task.values)
                scale = 1.0 if job.omega_unit == "rad/s" else model.reference_frequency()
                response = curve(HBProblem(model, problem.settings), job.omega_start * scale,
                                 job.omega_end * scale, job.options)
                summary = summarize(response, job)
                branches = branch_columns(response, job)
            notes = sorted({str(w.message) for w in caught})
        except InputError as exc:
            return _failed(task, str(exc), clock, worker)
        except ConvergenceError as exc:
            return _failed(task, f"not converged: {exc}", clock, worker)
        except Exception as exc:  # a bug or a numerical breakdown: recorded, never raised
            return _failed(task, f"internal error ({type(exc).__name__}): {exc}", clock,
                           worker)
        if getattr(response, "status", "complete") != "complete":
            summary["status"] = INCOMPLETE
        summary["message"] = response.message + "".join(f"; warning: {n}" for n in notes)
        summary["seconds"] = time.perf_counter() - clock
        return TaskResult(task.index, task.values, summary, branches, worker)


def _failed(task: Task, message: str, clock: float, worker: str) -> TaskResult:
    return TaskResult(task.index, task.values, {"status": FAILED, "message": message,
                                                "seconds": time.perf_counter() - clock},
                      None, worker)


# -- the summary --------------------------------------------------------------------------------
def summarize(response: FrequencyResponse, job: TaskJob) -> dict[str, Any]:
    """The summary columns of one frequency response (module docstring)."""
    from .peaks import find_peaks

    w_r = response.reference_frequency
    out: dict[str, Any] = {"status": OK, "points": sum(len(b) for b in response.branches),
                           "branches": len(response.branches)}
    stability = bool(job.options.stability)
    for name in job.measures:
        peaks = find_peaks(response, name)
        rows = [{"branch": p.branch, "q": p.q, "Omega": float(p.Omega), "value": float(p.value),
                 "stable": p.stable, "order": p.order, "k": int(p.k),
                 "located": bool(getattr(p, "located", True))} for p in peaks]
        values = [_measure_values(b, name) for b in response.branches]
        out.update(_highest(response, values, rows, name, stability))
        out[f"{name}_peaks"] = rows
        top = max(rows, key=lambda r: r["value"], default=None)
        top_stable = max((r for r in rows if r["stable"]), key=lambda r: r["value"],
                         default=None)
        for key, r in (("highest_peak", top), ("highest_stable_peak", top_stable)):
            out[f"{name}_{key}"] = math.nan if r is None else r["value"]
            out[f"{name}_{key}_Omega"] = math.nan if r is None else r["Omega"]
    specials = response.special_points
    folds = [sp for sp in specials if sp.kind == FOLD]
    out["folds"] = len(folds)
    out["hysteresis_width"] = _hysteresis_width(response)
    pds = [sp for sp in specials if sp.kind == PERIOD_DOUBLING]
    out["period_doublings"] = len(pds)
    out["period_doubling_Omega"] = [float(sp.omega / w_r) for sp in pds]
    intervals = _pd_intervals(response)
    out["pd_intervals"] = intervals
    out["subharmonic"] = any(r["genuine"] for r in intervals) if job.options.branch_switching \
        else bool(pds)
    ns = [sp for sp in specials if sp.kind == NEIMARK_SACKER]
    out["neimark_sacker"] = len(ns)
    out["neimark_sacker_Omega"] = [float(sp.omega / w_r) for sp in ns]
    lo, hi = sorted((job.omega_start, job.omega_end))
    if job.omega_unit == "rad/s":
        lo, hi = lo / w_r, hi / w_r
    out["unstable_fraction"] = _unstable_fraction(response.branches[0], w_r, (lo, hi)) \
        if stability and response.branches else math.nan
    return out


def _measure_values(b: Branch, name: str) -> np.ndarray:
    """The measure at every point: the branch table's own column for its names (mean, max,
    min, rms, p2p of the primary response), else :func:`formulation.measures.parse_measure`."""
    if not len(b):
        return np.zeros(0)
    if name in SUMMARY_COLUMNS:
        return b.column(name)
    m = parse_measure(name, b.model, b.settings)
    return np.array([m.value(pt.coefficients.ravel(), pt.omega) for pt in b.points])


def _highest(response: FrequencyResponse, values: list[np.ndarray], peaks: list[dict],
             name: str, stability: bool) -> dict[str, float]:
    """The largest value of the measure over every point and every located peak (a peak lies
    between points and is higher than both), and over the stable ones."""
    w_r = response.reference_frequency
    best = (math.nan, math.nan)
    best_stable = (math.nan, math.nan)
    candidates = [(float(v[i]), pt.omega / w_r, pt.stable)
                  for b, v in zip(response.branches, values) for i, pt in enumerate(b.points)]
    candidates += [(p["value"], p["Omega"], p["stable"]) for p in peaks if p["located"]]
    for value, Omega, stable in candidates:
        if not math.isfinite(value):
            continue
        if math.isnan(best[0]) or value > best[0]:
            best = (value, Omega)
        if stable and (math.isnan(best_stable[0]) or value > best_stable[0]):
            best_stable = (value, Omega)
    return {f"{name}_highest": best[0], f"{name}_highest_Omega": best[1],
            f"{name}_highest_stable": best_stable[0] if stability else math.nan,
            f"{name}_highest_stable_Omega": best_stable[1] if stability else math.nan}


def _hysteresis_width(response: FrequencyResponse) -> float:
    """Widest Omega interval between two successive folds (1st-2nd, 3rd-4th, ...) of a
    branch; 0 without a pair of folds."""
    w_r = response.reference_frequency
    width = 0.0
    for b in response.branches:
        folds = [sp for sp in b.special if sp.kind == FOLD]
        for a, c in zip(folds[0::2], folds[1::2]):
            width = max(width, abs(a.omega - c.omega) / w_r)
    return width


def _pd_intervals(response: FrequencyResponse) -> list[dict[str, Any]]:
    w_r = response.reference_frequency
    out = []
    for b in response.branches:
        if b.parent is None or b.origin is None:
            continue
        parent = response.branch(b.parent)
        start = parent.special[b.origin].omega / w_r
        if b.rejoin is not None:
            end, closed = 0.5 * (b.rejoin[0] + b.rejoin[1]) / w_r, True
        elif len(b):
            end, closed = b.points[-1].omega / w_r, False
        else:
            end, closed = start, False
        content = max((b.solution(i).subharmonic_content() for i in range(len(b))),
                      default=0.0)
        lo, hi = sorted((float(start), float(end)))
        out.append({"branch": b.index, "parent": parent.index, "q": b.q,
                    "start": float(start), "lo": lo, "hi": hi, "closed": closed,
                    "genuine": bool(content > MIN_SUBHARMONIC_CONTENT)})
    return out


def _merge(intervals: list[tuple[float, float]]) -> list[tuple[float, float]]:
    out: list[list[float]] = []
    for a, b in sorted(intervals):
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


def _inside(merged: list[tuple[float, float]], x: float) -> bool:
    k = bisect.bisect_right([a for a, _ in merged], x) - 1
    return k >= 0 and merged[k][0] <= x <= merged[k][1]


def _unstable_fraction(b: Branch, w_r: float, band: tuple[float, float]) -> float:
    lo, hi = band
    if len(b) < 2 or hi <= lo or any(pt.stable is None for pt in b.points):
        return math.nan
    Om = b.omega / w_r
    st = [bool(pt.stable) for pt in b.points]
    split_at = {sp.index: sp.omega / w_r for sp in b.special}
    pieces: dict[bool, list[tuple[float, float]]] = {True: [], False: []}
    for i in range(len(b) - 1):
        a, c = float(Om[i]), float(Om[i + 1])
        if st[i] == st[i + 1]:
            pieces[st[i]].append((min(a, c), max(a, c)))
            continue
        m = split_at.get(i, 0.5 * (a + c))
        m = min(max(m, min(a, c)), max(a, c))
        pieces[st[i]].append((min(a, m), max(a, m)))
        pieces[st[i + 1]].append((min(m, c), max(m, c)))
    unstable, stable = _merge(pieces[False]), _merge(pieces[True])
    cuts = sorted({lo, hi} | {min(max(x, lo), hi) for iv in unstable + stable for x in iv})
    length = 0.0
    for a, c in zip(cuts, cuts[1:]):
        mid = 0.5 * (a + c)
        if c > a and _inside(unstable, mid) and not _inside(stable, mid):
            length += c - a
    return length / (hi - lo)


def _regimes(b: Branch) -> list[str | None]:
    """Impact regime of the first clearance at every point (as ``branches.csv``), from the
    branch's cached summaries when the primary response is that clearance's displacement."""
    couplings = numeric_equations(b.model).couplings
    if not couplings:
        return [None] * len(b)
    first = couplings[0]
    if np.array_equal(np.asarray(first.selector, float).ravel(),
                      np.asarray(b.model.output_selector(), float).ravel()):
        b.column("mean")  # fills the cached summaries
        return [classify(s, first.clearance).regime for s in b._summaries]
    out = []
    for i in range(len(b)):
        regime = b.solution(i).regime()
        out.append(None if regime is None else regime.regime)
    return out


# -- the branch table ---------------------------------------------------------------------------
def branch_column_names(ndof: int, harmonics_max: int) -> tuple[list[str], list[str]]:
    """(multiplier columns, coefficient columns) of the long table: every task has the same
    columns, as wide as the most doubled branch of the sweep can be."""
    return multiplier_columns(2 * ndof), coefficient_columns(ndof, harmonics_max)


def branch_columns(response: FrequencyResponse, job: TaskJob) -> dict[str, np.ndarray]:
    """Every point of every branch as columns: the frf CSV's (``branch, q, omega, Omega, mean,
    max, min, rms, p2p, regime, stable, max_abs_multiplier, iterations, residual``, the
    multipliers and the coefficients, NaN where a branch has fewer harmonics) and ``parent``
    (the branch switched from, -1 for none) and ``point`` (index along the branch)."""
    w_r = response.reference_frequency
    mu_cols, coef_cols = branch_column_names(job.ndof, job.harmonics_max)
    n = sum(len(b) for b in response.branches)
    size = fourier.size(job.harmonics_max)
    cols: dict[str, Any] = {
        "branch": np.zeros(n, np.int32), "q": np.zeros(n, np.int32),
        "omega": np.zeros(n), "Omega": np.zeros(n),
        **{k: np.zeros(n) for k in SUMMARY_COLUMNS},
        "regime": [None] * n, "stable": [None] * n, "max_abs_multiplier": np.full(n, np.nan),
        "iterations": np.zeros(n, np.int32), "residual": np.zeros(n),
    }
    mu = np.full((n, len(mu_cols)), np.nan)
    coef = np.full((n, job.ndof, size), np.nan)
    parent = np.full(n, -1, np.int32)
    point = np.zeros(n, np.int32)
    r = 0
    for b in response.branches:
        if not len(b):
            continue
        b.invalidate()
        summaries = {k: b.column(k) for k in SUMMARY_COLUMNS}
        regimes = _regimes(b)
        for i, pt in enumerate(b.points):
            cols["branch"][r], cols["q"][r] = b.index, b.q
            cols["omega"][r], cols["Omega"][r] = pt.omega, pt.omega / w_r
            for k in SUMMARY_COLUMNS:
                cols[k][r] = summaries[k][i]
            cols["regime"][r] = regimes[i]
            cols["stable"][r] = None if pt.stable is None else bool(pt.stable)
            if pt.multipliers is not None and len(pt.multipliers):
                m = np.asarray(pt.multipliers, complex)
                cols["max_abs_multiplier"][r] = float(np.max(np.abs(m)))
                mu[r, 0:2 * m.size:2], mu[r, 1:2 * m.size:2] = m.real, m.imag
            cols["iterations"][r], cols["residual"][r] = int(pt.iterations), pt.residual
            c = np.asarray(pt.coefficients, float).reshape(b.model.ndof, -1)
            coef[r, : c.shape[0], : c.shape[1]] = c
            parent[r] = -1 if b.parent is None else b.parent
            point[r] = i
            r += 1
    for k, name in enumerate(mu_cols):
        cols[name] = mu[:, k]
    flat = coef.reshape(n, -1)
    for k, name in enumerate(coef_cols):
        cols[name] = flat[:, k]
    cols["parent"], cols["point"] = parent, point
    return cols
