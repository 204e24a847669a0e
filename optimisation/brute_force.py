"""The brute-force check: the objective and the constraints of a design problem on a grid of
designs, each from full frequency responses, by a route independent of the optimiser.

Nothing of the optimiser's own machinery is used (no tracks, no NLP, no scan): at each design
every dynamic load case's frequency response is computed over exactly the band and the
constraints' frequencies (:func:`clearance_hbm.frf.frequency_response`, swept down from the
top as well when the branch from the bottom does not reach it), and

- the objective is the largest of the measure at every branch point in the band (the band's
  end points included) and at every peak located on the branches
  (:func:`clearance_hbm.peaks.find_peaks`, inside the band);
- a constraint at a frequency takes every branch crossing of it, each solved there by
  :func:`clearance_hbm.point.solve_point` from the interpolated branch point; over a band, as
  the objective;
- the mean-point constraint is computed in numpy from the static equilibrium
  (:func:`formulation.initial_guess.mean_point`) and the clearance's numeric law.

Each constraint's margin is sign (worst value - limit) / scale (<= 0 met), as the optimiser
reports them.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from clearance_hbm.frf import frequency_response
from clearance_hbm.peaks import find_peaks
from clearance_hbm.point import solve_point
from formulation.equations import numeric_equations
from formulation.errors import InputError
from formulation.initial_guess import mean_point
from formulation.measures import parse_measure

from .problem import MEASURE, DesignProblem


@dataclass
class GridResult:
    """One design of the brute-force grid."""

    mu: np.ndarray
    objective: float
    margins: list[float]
    complete: bool

    @property
    def feasible(self) -> bool:
        return all(not m > 0.0 for m in self.margins)


def _responses(problem: DesignProblem, model, lo: float, hi: float) -> tuple[list, bool]:
    runs = []
    for start, end in ((lo, hi), (hi, lo)):
        try:
            runs.append(frequency_response(model, start, end, problem.settings, problem.frf))
        except (InputError, RuntimeError):
            pass
        top = max((float(b.omega.max()) for r in runs for b in r.branches if b.q == 1 and
                   len(b)), default=-math.inf)
        bottom = min((float(b.omega.min()) for r in runs for b in r.branches if b.q == 1 and
                      len(b)), default=math.inf)
        if top >= hi * (1 - 1e-9) and bottom <= lo * (1 + 1e-9):
            return runs, True
    return runs, False


def _band_max(runs: list, model, measure: str, band: tuple[float, float], sign: float,
              timing: dict | None = None) -> float:
    """max over the band of sign * measure: branch points, and for sign +1 the located peaks
    (the minima of a lower limit have no located counterpart: branch points only)."""
    import time

    lo, hi = band
    best = -math.inf
    for r in runs:
        clock = time.perf_counter()
        for b in r.branches:
            if not len(b):
                continue
            m = parse_measure(measure, model, b.settings)
            v = np.array([m.value(pt.coefficients.ravel(), pt.omega) for pt in b.points])
            inside = (b.omega >= lo * (1 - 1e-12)) & (b.omega <= hi * (1 + 1e-12))
            if inside.any():
                best = max(best, float(np.max(sign * v[inside])))
        sampled = time.perf_counter()
        if sign > 0:
            for p in find_peaks(r, measure):
                if lo <= p.omega <= hi:
                    best = max(best, p.value)
        if timing is not None:
            timing["sampled"] = timing.get("sampled", 0.0) + sampled - clock
            timing["peaks"] = timing.get("peaks", 0.0) + time.perf_counter() - sampled
    return best


def _at_frequency(runs: list, model, measure: str, omega: float, sign: float) -> float:
    worst = -math.inf
    for r in runs:
        for b in r.branches:
            m = parse_measure(measure, model, b.settings)
            w = b.omega
            for i in range(len(w) - 1):
                d0, d1 = w[i] - omega, w[i + 1] - omega
                if d0 * d1 > 0 or d0 == d1:
                    continue
                t = -d0 / (d1 - d0)
                guess = (1 - t) * b.points[i].coefficients + t * b.points[i + 1].coefficients
                sol = solve_point(model, omega, b.settings, initial=guess.ravel())
                if sol.converged:
                    worst = max(worst, sign * m.value(sol.coefficients.ravel(), omega))
    return worst


def _static_margin(model, clearance: int, stage: str) -> float:
    x, _ = mean_point(model)
    c = numeric_equations(model).couplings[clearance]
    law = c.clearance
    T = c.stiffness * float(law.force(float(c.selector @ x)))
    plus, minus = c.stiffness * law.alpha * law.b_plus, c.stiffness * law.alpha * law.b_minus
    if stage == "first":
        return min(plus - T if math.isfinite(plus) else math.inf,
                   T + minus if math.isfinite(minus) else math.inf)
    return T - plus if stage == "second_positive" else -T - minus


def evaluate(problem: DesignProblem, mu: np.ndarray, timing: dict | None = None
             ) -> GridResult:
    """The objective and every constraint's margin at design ``mu`` (``timing``: seconds in
    the frequency responses are added to its ``responses``, their count to ``count``, the
    objective's sampled values to ``sampled`` and its located peaks to ``peaks``)."""
    import time

    from .scan import constraint_scale

    mu = np.asarray(mu, float)
    runs, models, complete = {}, {}, True
    for case, lc in enumerate(problem.load_cases):
        models[case] = problem.model_at(case, mu)
        if lc.dynamic:
            lo, hi = problem.response_range(case)
            clock = time.perf_counter()
            runs[case], covered = _responses(problem, models[case], lo, hi)
            if timing is not None:
                timing["responses"] = timing.get("responses", 0.0) + \
                    time.perf_counter() - clock
                timing["count"] = timing.get("count", 0) + len(runs[case])
            complete = complete and covered
    objective = max(_band_max(runs[c], models[c], problem.objective, problem.band, 1.0, timing)
                    for c in runs)
    margins = []
    for c in problem.constraints:
        worst = -math.inf
        for case in problem.cases_of(c):
            if c.kind == MEASURE and c.band is not None:
                v = _band_max(runs[case], models[case], c.measure, c.band, c.sign)
            elif c.kind == MEASURE:
                v = _at_frequency(runs[case], models[case], c.measure, c.omega, c.sign)
            else:
                v = c.sign * _static_margin(models[case],
                                            problem.clearance_index(c, models[case]), c.stage)
            worst = max(worst, v)
        margins.append((worst - c.sign * c.limit) / constraint_scale(c)
                       if math.isfinite(worst) else math.nan)
    return GridResult(mu, objective, margins, complete)


def grid(problem: DesignProblem, n: int = 21, progress=None,
         timing: dict | None = None) -> list[GridResult]:
    """:func:`evaluate` on the n x n x ... grid over the bounds (corners included)."""
    axes = [np.linspace(v.lower, v.upper, n) for v in problem.variables]
    out = []
    for k, mu in enumerate(itertools.product(*axes)):
        out.append(evaluate(problem, np.array(mu), timing))
        if progress is not None:
            progress(k + 1, out[-1])
    return out


def best_feasible(rows: list[GridResult]) -> GridResult | None:
    """The feasible design of lowest objective (None if none is feasible)."""
    ok = [r for r in rows if r.feasible and r.complete and math.isfinite(r.objective)]
    return min(ok, key=lambda r: r.objective) if ok else None
