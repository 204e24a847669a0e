"""Full frequency responses at one design, and what the optimisation reads off them.

At a design every load case's frequency response is computed over the band and the
constraints' frequencies (:meth:`DesignProblem.response_range`, widened by 2 % so that the band
edges are crossings, not end points), with stability and branch switching onto the
period-doubled branches as :func:`clearance_hbm.frf.frequency_response` does. If its branch
does not cover the range (it turned back near the start on an overhang, or failed), a second
response is swept down from the top, and the scan says so if the union still leaves a gap.

From the responses:

- the objective's items: every peak of the objective measure inside the band on every branch
  (:func:`clearance_hbm.peaks.branch_peaks`, stable or not, period q >= 2 included), and every
  band edge where the measure rises towards the edge (the maximum of that stretch is then at
  the edge); each with a :class:`~optimisation.tracks.BandTrack` that follows it; and the
  shoulders (local minima of the slope along a branch, where a peak can be born), each as
  the measure at its fixed frequency (:class:`~optimisation.tracks.PointTrack`);
- each measure constraint's items: at one frequency, every branch crossing of it
  (:class:`~optimisation.tracks.PointTrack`); over a band, like the objective;
- each static constraint's item (:class:`~optimisation.tracks.StaticTrack`).

The scan's objective is the largest of the items' values and of the measure at the branch
points in the band (densely sampled extremes, :func:`_values`: never above the exact value),
so it is never below what the response shows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from clearance_hbm.branch import Branch, FrequencyResponse
from clearance_hbm.frf import frequency_response
from clearance_hbm.peaks import branch_peaks
from formulation import fourier
from formulation.equations import numeric_equations
from formulation.errors import InputError
from formulation.measures import parse_measure

from .problem import MEASURE, Constraint, DesignProblem
from .tracks import HIGH_EDGE, LOW_EDGE, BandTrack, PointTrack, StaticTrack, Track

OBJECTIVE = "objective"
PEAK, EDGE, POINT, STATIC = "peak", "band_edge", "point", "static"
SHOULDER, PROBE = "shoulder", "probe"  # the measure at a fixed frequency: never above the max
#: items whose value is the highest of a stretch of a branch (the others bound it from below)
MAXIMA = (PEAK, EDGE)
MARGIN = 1.02  # the response range beyond the band, as a factor


@dataclass
class Counter:
    """Work done: full frequency responses computed."""

    responses: int = 0


@dataclass
class CaseResponse:
    """The frequency response(s) of one load case at one design."""

    case: int
    model: object
    runs: list[FrequencyResponse]
    covered: bool
    notes: list[str] = field(default_factory=list)

    @property
    def branches(self) -> list[Branch]:
        """Every branch of every sweep with two points or more; the items' ``branch`` is the
        position in this list."""
        return [b for r in self.runs for b in r.branches if len(b) >= 2]


@dataclass
class Item:
    """One feature of a scan: an objective peak or band edge, a constraint's point, the
    statics. ``role`` is ``objective`` or the constraint's index; ``track`` follows it (None if
    it could not be solved on its own: then only its sampled value counts)."""

    role: str | int
    case: int
    kind: str
    track: Track | None
    branch: int = -1
    q: int = 1
    omega: float = math.nan
    value: float = math.nan
    stable: bool | None = None
    order: str = ""
    k: int = 0

    def update(self) -> None:
        """Value and frequency from the track's current state."""
        st = self.track.state if self.track is not None else None
        if st is not None:
            self.value, self.omega = st.value, st.omega


@dataclass
class Scan:
    """A design's full responses and their items."""

    mu: np.ndarray
    cases: list[CaseResponse]
    items: list[Item]
    objective: float
    sampled_objective: float
    highest_stable: float
    constraint_values: list[list[float | None]]  # [constraint][case of it]
    violations: list[float]  # per constraint, the worst over its cases (>= 0)
    notes: list[str] = field(default_factory=list)

    @property
    def violation(self) -> float:
        """The largest violation, relative to each constraint's scale."""
        return max(self.violations, default=0.0)

    @property
    def complete(self) -> bool:
        return all(c.covered for c in self.cases)


def responses_at(problem: DesignProblem, mu: np.ndarray, counter: Counter,
                 stability: bool = True) -> list[CaseResponse]:
    """Every load case's frequency response(s) at design ``mu`` (``stability`` False: without
    Hill's method and branch switching, the period-1 branches only, for the start grid)."""
    options = problem.frf if stability else \
        replace(problem.frf, stability=False, branch_switching=False)
    out = []
    for case in range(len(problem.load_cases)):
        model = problem.model_at(case, mu)
        if not problem.load_cases[case].dynamic:
            out.append(CaseResponse(case, model, [], True))
            continue
        lo, hi = problem.response_range(case)
        ends = (lo / MARGIN, hi * MARGIN)
        runs: list[FrequencyResponse] = []
        notes: list[str] = []
        for start, end in (ends, ends[::-1]):
            try:
                runs.append(frequency_response(model, start, end, problem.settings, options))
                counter.responses += 1
            except (InputError, RuntimeError) as exc:  # no solution found at the start
                notes.append(f"response from {start:.6g} rad/s: {exc}")
            if _covered(runs, lo, hi):
                break
        covered = _covered(runs, lo, hi)
        if not covered:
            name = problem.load_cases[case].name
            notes.append(f"load case {name}: the period-1 branches do not cover "
                         f"{lo:.6g} .. {hi:.6g} rad/s")
        for r in runs:
            if getattr(r, "status", "complete") != "complete":
                notes.append(str(getattr(r, "status_reason", "")))
        out.append(CaseResponse(case, model, runs, covered, notes))
    return out


def _covered(runs: list[FrequencyResponse], lo: float, hi: float) -> bool:
    spans = sorted((float(b.omega.min()), float(b.omega.max())) for r in runs
                   for b in r.branches if b.q == 1 and len(b) >= 2)
    reach = lo
    for a, b in spans:
        if a > reach + 1e-12 * hi:
            break
        reach = max(reach, b)
    return bool(spans) and reach >= hi


def _crossings(omega: np.ndarray, w: float) -> list[int]:
    """Segments [i, i+1] of a branch that cross the frequency w."""
    d = omega - w
    return [i for i in range(len(omega) - 1) if d[i] * d[i + 1] <= 0.0 and d[i] != d[i + 1]]


def _interpolate(b: Branch, i: int, w: float) -> np.ndarray:
    p0, p1 = b.points[i], b.points[i + 1]
    t = (w - p0.omega) / (p1.omega - p0.omega)
    return ((1 - t) * p0.coefficients + t * p1.coefficients).ravel()


#: measures whose value is an extreme of a series: sampled densely at the branch points
EXTREMES = ("max", "min", "p2p", "max_abs", "torque_p2p")
DENSE = 32  # samples per (2H+1)


def _values(b: Branch, measure: str) -> np.ndarray:
    """The measure at every point of a branch. Extremes (max, min, p2p, max_abs, torque_p2p)
    are taken from 32 (2H+1) samples of the series instead of the exact extreme: they are
    only the branch points' values (a lower bound of the exact extreme, within about 1e-3 of
    it), read to rank the start grid, find shoulders and interpolate; every peak, band edge
    and constraint point is then solved exactly. The exact extreme's Newton costs about a
    millisecond a point, as much as the continuation itself."""
    m = parse_measure(measure, b.model, b.settings)
    kind, _, selector = m.name.partition("@")
    if kind not in EXTREMES or not len(b):
        return np.array([m.value(pt.coefficients.ravel(), pt.omega) for pt in b.points])
    S = np.array([m.signal(pt.coefficients.ravel(), pt.omega) for pt in b.points])
    H = b.settings.harmonics
    X = S @ fourier.basis(H, fourier.sample_times(DENSE * (2 * H + 1))).T
    hi, lo = X.max(axis=1), X.min(axis=1)
    if kind == "max":
        return hi
    if kind == "min":
        return lo
    if kind == "p2p":
        return hi - lo
    if kind == "max_abs":
        return np.maximum(hi, -lo)
    c = next(c for c in numeric_equations(b.model).couplings if c.name == selector)
    return c.stiffness * (np.asarray(c.clearance.force(hi), float)
                          - np.asarray(c.clearance.force(lo), float))


def _band_items(problem: DesignProblem, mu: np.ndarray, cr: CaseResponse, measure: str,
                band: tuple[float, float], role: str | int) -> tuple[list[Item], float, float]:
    """Peaks and rising band edges of ``measure`` in ``band``; with the sampled maximum over
    the band and that over stable points."""
    items: list[Item] = []
    sampled, stable_max = -math.inf, -math.inf
    lo, hi = band
    w_r = float(cr.model.reference_frequency())
    for index, b in enumerate(cr.branches):
        values = _values(b, measure)
        inside = (b.omega >= lo) & (b.omega <= hi)
        if inside.any():
            sampled = max(sampled, float(values[inside].max()))
            st = inside & (b.stable == 1)
            if st.any():
                stable_max = max(stable_max, float(values[st].max()))
        for pk in branch_peaks(b, measure, w_r) if len(b) >= 3 else []:
            if not lo <= pk.omega <= hi:
                continue
            track = BandTrack(problem, cr.case, b.settings, measure, band, mu,
                              peak=np.append(pk.coefficients.ravel(), pk.omega))
            item = Item(role, cr.case, PEAK, track if track.state else None, index, b.q,
                        pk.omega, pk.value, pk.stable, pk.order, pk.k)
            item.update()
            items.append(item)
        for w, mode in ((lo, LOW_EDGE), (hi, HIGH_EDGE)):
            for i in _crossings(b.omega, w):
                track = BandTrack(problem, cr.case, b.settings, measure, band, mu,
                                  edge=(mode, _interpolate(b, i, w)))
                st = track.state
                if st is None:  # not solved at the edge: the sampled values still count
                    continue
                if (st.slope > 0.0) != (mode == HIGH_EDGE):
                    continue  # the measure falls towards the edge: not this stretch's maximum
                near = b.points[i] if abs(b.points[i].omega - w) <= \
                    abs(b.points[i + 1].omega - w) else b.points[i + 1]
                item = Item(role, cr.case, EDGE, track, index, b.q, w, st.value, near.stable,
                            "band edge", 0)
                items.append(item)
        for i in _shoulders(b.omega, values, inside):
            track = PointTrack(problem, cr.case, b.settings, measure, float(b.omega[i]),
                               b.points[i].coefficients, mu)
            if track.state is not None:
                items.append(Item(role, cr.case, SHOULDER, track, index, b.q,
                                  float(b.omega[i]), track.state.value, b.points[i].stable,
                                  "shoulder", 0))
    return _unique(items), sampled, stable_max


def _shoulders(omega: np.ndarray, values: np.ndarray, inside: np.ndarray,
               most: int = 3) -> list[int]:
    """Branch points in the band where the measure's slope dJ/dw has a local minimum in size
    without changing sign: a shoulder, where a new peak is born when the design changes. The
    measure there (at that fixed frequency, :class:`PointTrack`) is tracked too: it can never
    exceed the highest value of the stretch, and it rises with the peak about to be born,
    which the NLP would otherwise not see until the next full response. The ``most`` highest
    per branch."""
    dw, dv = np.diff(omega), np.diff(values)
    ok = np.abs(dw) > 1e-9 * float(np.max(np.abs(omega)))
    slope = np.where(ok, dv / np.where(ok, dw, 1.0), np.nan)
    out = []
    for i in range(1, slope.size - 1):
        a, b, c = slope[i - 1], slope[i], slope[i + 1]
        if not (np.isfinite(a) and np.isfinite(b) and np.isfinite(c)):
            continue
        if np.sign(a) == np.sign(b) == np.sign(c) != 0 and abs(b) < min(abs(a), abs(c)):
            j = i if values[i] >= values[i + 1] else i + 1
            if inside[j]:
                out.append(j)
    return sorted(out, key=lambda j: -values[j])[:most]


def probe_items(problem: DesignProblem, mu: np.ndarray, cr: CaseResponse, measure: str,
                omega: float, role: str | int) -> list[Item]:
    """The measure at the fixed frequency ``omega`` on every branch of ``cr`` that crosses it
    (where a round's full response found a peak the tracked ones did not foresee)."""
    items = []
    for index, b in enumerate(cr.branches):
        for i in _crossings(b.omega, omega):
            track = PointTrack(problem, cr.case, b.settings, measure, omega,
                               _interpolate(b, i, omega), mu)
            if track.state is not None:
                items.append(Item(role, cr.case, PROBE, track, index, b.q, omega,
                                  track.state.value, b.points[i].stable, "probe", 0))
    return items


def _point_items(problem: DesignProblem, mu: np.ndarray, cr: CaseResponse, c: Constraint,
                 role: int) -> tuple[list[Item], float]:
    items = []
    worst = -math.inf
    for index, b in enumerate(cr.branches):
        values = _values(b, c.measure)
        for i in _crossings(b.omega, c.omega):
            t = (c.omega - b.points[i].omega) / (b.points[i + 1].omega - b.points[i].omega)
            worst = max(worst, c.sign * ((1 - t) * values[i] + t * values[i + 1]))
            track = PointTrack(problem, cr.case, b.settings, c.measure, c.omega,
                               _interpolate(b, i, c.omega), mu)
            item = Item(role, cr.case, POINT, track if track.state else None, index, b.q,
                        c.omega, (1 - t) * values[i] + t * values[i + 1],
                        b.points[i].stable if t < 0.5 else b.points[i + 1].stable)
            item.update()
            items.append(item)
    return _unique(items), c.sign * worst


def _unique(items: list[Item]) -> list[Item]:
    """The two sweeps of a case find the same features twice: count each once."""
    out: list[Item] = []
    for it in items:
        if any(o.kind == it.kind and o.q == it.q and
               abs(o.omega - it.omega) <= 1e-7 * max(abs(it.omega), 1e-300) and
               abs(o.value - it.value) <= 1e-7 * max(abs(it.value), 1e-300) for o in out):
            continue
        out.append(it)
    return out


def constraint_scale(c: Constraint) -> float:
    """The scale a constraint's violation is measured in (its limit, or 1 N m-like units for
    a zero limit)."""
    return abs(c.limit) if c.limit != 0.0 else 1.0


def scan(problem: DesignProblem, mu: np.ndarray, counter: Counter,
         cases: list[CaseResponse] | None = None) -> Scan:
    """The full responses at ``mu`` (or the given ones) and every item of the objective and
    the constraints, each with a track started at ``mu``."""
    mu = np.asarray(mu, float)
    if cases is None:
        cases = responses_at(problem, mu, counter)
    items: list[Item] = []
    sampled, stable = -math.inf, -math.inf
    notes = [n for cr in cases for n in cr.notes]
    for cr in cases:
        its, s, st = _band_items(problem, mu, cr, problem.objective, problem.band, OBJECTIVE)
        items += its
        sampled, stable = max(sampled, s), max(stable, st)
        stable = max([stable] + [it.value for it in its if it.stable])
    values: list[list[float | None]] = []
    violations = []
    for j, c in enumerate(problem.constraints):
        per_case: list[float | None] = []
        for case in problem.cases_of(c):
            cr = cases[case]
            if c.kind == MEASURE and c.band is not None:
                its, s, _ = _band_items(problem, mu, cr, c.measure, c.band, j)
                vals = [it.value for it in its] + ([s] if math.isfinite(s) else [])
                worst = (max(vals) if c.sense == "<=" else min(vals)) if vals else None
            elif c.kind == MEASURE:
                its, s = _point_items(problem, mu, cr, c, j)
                vals = [it.value for it in its]
                worst = (max(vals) if c.sense == "<=" else min(vals)) if vals else None
            else:
                track = StaticTrack(problem, case, problem.clearance_index(c, cr.model),
                                    c.stage, mu)
                its = [Item(j, case, STATIC, track)]
                its[0].update()
                worst = its[0].value
            items += its
            per_case.append(worst)
        values.append(per_case)
        scale = constraint_scale(c)
        violations.append(max([c.violation(v) / scale for v in per_case if v is not None],
                              default=0.0))
    objective_items = [it.value for it in items if it.role == OBJECTIVE]
    objective = max(objective_items + [sampled])
    return Scan(mu, cases, items, objective, sampled, stable, values, violations, notes)


def sampled_values(problem: DesignProblem, mu: np.ndarray, cases: list[CaseResponse]
                   ) -> tuple[float, list[float]]:
    """(objective, margins) from the sampled branch points only (the coarse start grid: no
    peaks located, constraints at a frequency interpolated between branch points). A
    constraint's margin is sign (worst value - limit) / scale over its load cases: <= 0 met
    (nan where no solution is there)."""
    objective = -math.inf
    for cr in cases:
        for b in cr.branches:
            values = _values(b, problem.objective)
            inside = (b.omega >= problem.band[0]) & (b.omega <= problem.band[1])
            if inside.any():
                objective = max(objective, float(values[inside].max()))
    margins = []
    for c in problem.constraints:
        worst = -math.inf
        for case in problem.cases_of(c):
            cr = cases[case]
            if c.kind == MEASURE:
                for b in cr.branches:
                    values = _values(b, c.measure)
                    if c.band is not None:
                        inside = (b.omega >= c.band[0]) & (b.omega <= c.band[1])
                        if inside.any():
                            worst = max(worst, float(np.max(c.sign * values[inside])))
                    for i in _crossings(b.omega, c.omega) if c.band is None else []:
                        t = (c.omega - b.omega[i]) / (b.omega[i + 1] - b.omega[i])
                        worst = max(worst, c.sign * ((1 - t) * values[i] + t * values[i + 1]))
            else:
                st = StaticTrack(problem, case, problem.clearance_index(c, cr.model), c.stage,
                                 mu).state
                if st is not None:
                    worst = max(worst, c.sign * st.value)
        margins.append((worst - c.sign * c.limit) / constraint_scale(c)
                       if math.isfinite(worst) else math.nan)
    return objective, margins
