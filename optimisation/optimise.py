"""The driver: a coarse start grid, then rounds of (NLP over the tracked peaks, full response at
its design) until a full response confirms the NLP's optimum.

1. Start. The design box is sampled on a grid of ``grid`` points per variable (corners
   included); at each design every load case's frequency response is computed (its period-1
   branches, without stability, unless ``grid_stability``) and the objective and the
   constraints are read off the sampled branch points. The best feasible design (the
   least violating one if none is) starts the rounds; ``starts > 1`` runs rounds from that
   many of the best.
2. Round. At the current design the full response is scanned (:func:`optimisation.scan.scan`):
   every peak and rising band edge of the objective, every constraint's points, each with a
   track. Those within ``window`` (a share of the level) below the highest value, and the
   constraint items within ``window`` of their limit, enter the epigraph NLP
   (:mod:`optimisation.epigraph`), solved by nlpsol with the tracks re-solved by Newton at
   each trial design, warm-started.
3. Refresh. At the NLP's design the full response is computed again: peaks that appeared are
   in it, vanished ones are not. If its highest value agrees with the NLP's level (``tol``)
   and it meets every constraint, the optimum is confirmed; otherwise the next round starts
   there with the new response's items. ``refresh_every`` caps the NLP's iterations per round
   (a full response after every few accepted designs instead of at the NLP's convergence).
4. No feasible design. If the NLP reports the constraints infeasible, an elastic NLP over the
   whole box (minimise the largest scaled violation) finds the least violation, which a full
   response there confirms and the result reports (status infeasible).
5. Trust region. Each round's NLP is confined to a box of ``radius`` (a share of each
   variable's range) around its start, doubled when the full response delivered what the
   tracked peaks promised and the NLP ended on the box, halved when it did not: a peak that
   is born between two designs (from a shoulder of the curve) is invisible to the tracked set
   until a full response shows it, and a smaller step shows it sooner. Shoulders (local
   minima of the slope along a branch) are tracked as the measure at their fixed frequency,
   which rises with the peak about to be born; a round whose design the full response shows
   worse adds the measure at the new peak's frequency (a probe) to the next round.

The result's design is confirmed by a full response at it: its objective is that response's
highest peak or band edge, never the tracked estimate.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from formulation.errors import InputError

from .epigraph import SOLVERS, Epigraph, RoundResult
from .problem import DesignProblem
from .result import INFEASIBLE, NOT_CONFIRMED, OPTIMAL, GridPoint, OptimisationResult
from .scan import (MAXIMA, OBJECTIVE, STATIC, Counter, Scan, constraint_scale, probe_items,
                   responses_at, sampled_values, scan)


@dataclass(frozen=True)
class OptimiseOptions:
    """solver : ``ipopt`` or ``sqpmethod`` (CasADi nlpsol plugins). grid : start-grid points per
    variable (>= 2). starts : rounds started from this many of the best grid designs.
    max_rounds : NLP rounds (each followed by a full response). refresh_every : NLP
    iterations per round (None: until the NLP converges). max_iter : NLP iterations per
    round when refresh_every is None. window : peaks of the objective tracked if within this
    share of the level below it (shoulders within twice that), constraint items if within
    this share of the limit's scale on the safe side. radius : the first round's trust
    region, a share of each variable's range either side of the design (doubled after a
    round that ended on it and whose full response delivered at least 3/4 of the decrease
    the NLP promised, halved when it delivered less than 1/4 or showed the design worse).
    grid_stability : the start grid's responses with Hill's stability and branch switching
    (False: their period-1 branches only, about half the cost; the start design's response
    is then computed again in full). tol : relative agreement of the NLP's level and the full
    response's highest value that confirms an optimum. feasibility_tol : relative constraint
    violation accepted."""

    solver: str = "ipopt"
    grid: int = 3
    starts: int = 1
    max_rounds: int = 8
    refresh_every: int | None = None
    max_iter: int = 60
    window: float = 0.5
    radius: float = 0.25
    grid_stability: bool = False
    tol: float = 1e-6
    feasibility_tol: float = 1e-6

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise InputError(f"solver must be one of {', '.join(SOLVERS)} (got {self.solver!r})")
        for name, low in (("grid", 2), ("starts", 1), ("max_rounds", 1), ("max_iter", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise InputError(f"{name} must be an integer >= {low} (got {v!r})")
        if self.refresh_every is not None and (not isinstance(self.refresh_every, int) or
                                               self.refresh_every < 1):
            raise InputError(f"refresh_every must be None or an integer >= 1 "
                             f"(got {self.refresh_every!r})")
        for name in ("window", "radius", "tol", "feasibility_tol"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be a number > 0 (got {v!r})")


class _Run:
    """The bookkeeping of one optimisation: clock, work, history, path."""

    def __init__(self, problem: DesignProblem, options: OptimiseOptions,
                 progress: Callable[[str], None] | None) -> None:
        self.problem, self.options, self.progress = problem, options, progress
        self.clock = time.perf_counter()
        self.counter = Counter()
        self.history: list[dict[str, Any]] = []
        self.path: list[np.ndarray] = []
        self.iterations = 0
        self.rounds = 0

    def say(self, text: str) -> None:
        if self.progress is not None:
            self.progress(f"{text} ({self.counter.responses} responses, "
                          f"{time.perf_counter() - self.clock:.1f} s)")

    def record(self, kind: str, mu: np.ndarray, objective: float, violation: float,
               round_: int = 0, iteration: int = 0) -> None:
        row = {"kind": kind, "round": round_, "iteration": iteration,
               **self.problem.parameters(mu), "objective": float(objective),
               "max_violation": float(violation),
               "responses_computed": self.counter.responses,
               "seconds": time.perf_counter() - self.clock}
        self.history.append(row)


def _grid(problem: DesignProblem, n: int) -> list[np.ndarray]:
    axes = [np.linspace(v.lower, v.upper, n) for v in problem.variables]
    return [np.array(p) for p in itertools.product(*axes)]


def _rank(objective: float, violation: float, complete: bool, tol: float) -> tuple:
    feasible = violation <= tol
    return (not complete, not feasible, objective if feasible else violation)


def optimise(problem: DesignProblem, options: OptimiseOptions = OptimiseOptions(),
             progress: Callable[[str], None] | None = None) -> OptimisationResult:
    """Minimise the highest peak of ``problem.objective`` in the band over the design box
    (see the module docstring). ``progress`` receives one line per stage."""
    if not isinstance(problem, DesignProblem):
        raise InputError("problem must be a DesignProblem")
    if not isinstance(options, OptimiseOptions):
        raise InputError("options must be an OptimiseOptions")
    run = _Run(problem, options, progress)
    ftol = options.feasibility_tol
    grid: list[GridPoint] = []
    kept: dict[int, list] = {}
    for i, mu in enumerate(_grid(problem, options.grid)):
        cases = responses_at(problem, mu, run.counter, options.grid_stability)
        objective, margins = sampled_values(problem, mu, cases)
        point = GridPoint(mu, objective, margins, all(c.covered for c in cases))
        grid.append(point)
        kept[i] = cases
        run.record("grid", mu, objective, point.violation)
        run.say(f"grid {i + 1}: {problem.parameters(mu)} objective {objective:.6g}, "
                f"violation {point.violation:.3g}")
    order = sorted(range(len(grid)), key=lambda i: _rank(grid[i].objective, grid[i].violation,
                                                         grid[i].complete, ftol))
    chosen = order[: options.starts]
    # the other grid responses are not needed again, nor these without their stability
    kept = {i: kept[i] if options.grid_stability else None for i in chosen}
    best: tuple | None = None
    for k, i in enumerate(chosen):
        outcome = _descend(run, grid[i].mu, kept[i], k)
        key = (outcome[0] != OPTIMAL,) + _rank(outcome[2].objective, outcome[2].violation,
                                               outcome[2].complete, ftol)
        if best is None or key < best[0]:
            best = (key, outcome)
    assert best is not None
    status, message, final, start, multipliers = best[1]
    return OptimisationResult(problem, status, message, final.mu.copy(), final, start,
                              run.iterations, run.rounds, run.counter.responses,
                              time.perf_counter() - run.clock, options.solver, run.history,
                              grid, multipliers, run.path)


def _tracked(problem: DesignProblem, sc: Scan, window: float) -> list:
    """The items of a scan that enter the NLP: peaks and band edges of the objective within
    ``window`` (a share of the level) below the level, its shoulders and probes within twice
    that (they foresee peaks about to be born), each constraint's items within ``window`` of
    its limit on the safe side, every static item."""
    level = sc.objective
    spread = window * max(abs(level), 1e-300)
    out = []
    for it in sc.items:
        if it.track is None or it.track.state is None:
            continue
        if it.role == OBJECTIVE:
            keep = it.value >= level - (spread if it.kind in MAXIMA else 2.0 * spread)
        elif it.kind == STATIC:
            keep = True
        else:
            c = problem.constraints[it.role]
            keep = c.sign * (it.value - c.limit) >= -window * constraint_scale(c)
        if keep:
            out.append(it)
    return out


def _descend(run: _Run, mu0: np.ndarray, cases: list, start_index: int
             ) -> tuple[str, str, Scan, Scan, dict[int, float]]:
    problem, options = run.problem, run.options
    ftol = options.feasibility_tol
    current = scan(problem, mu0, run.counter, cases)
    start = current
    run.path.append(mu0.copy())
    run.record("response", mu0, current.objective, current.violation)
    run.say(f"start {start_index + 1}: {problem.parameters(mu0)} objective "
            f"{current.objective:.6g}")
    scans = [current]
    status, message = NOT_CONFIRMED, ""
    multipliers: dict[int, float] = {}
    radius = options.radius
    for r in range(1, options.max_rounds + 1):
        run.rounds += 1
        items = _tracked(problem, current, options.window)
        if not any(it.role == OBJECTIVE for it in items):
            message = "no peak or band edge of the objective could be tracked at " \
                      f"{problem.parameters(current.mu)}"
            break
        zc = problem.z(current.mu)
        box = (np.maximum(zc - radius, 0.0), np.minimum(zc + radius, 1.0))
        T = max(abs(current.objective), 1e-12)
        epi = Epigraph(problem, items, T)
        t0 = max(it.value for it in items if it.role == OBJECTIVE)
        res = epi.solve(zc, t0, options.solver, options.refresh_every or options.max_iter,
                        box=box)
        # IPOPT says so; sqpmethod ends without success while the constraints stay violated
        infeasible = "infeasible" in res.status.lower() or (
            not res.success and current.violation > ftol and
            float(np.max(res.iterates[-1][2] if res.iterates else 1.0)) > ftol)
        if infeasible:  # the least violation, over the whole box
            res = Epigraph(problem, items, T, elastic=True).solve(
                zc, max(current.violations, default=0.0), options.solver, options.max_iter)
        run.iterations += res.iterations
        for k, (mu, t, g) in enumerate(res.iterates):
            run.record("nlp", mu, t, max(g, 0.0), r, k)
        mu = problem.mu(res.z)
        new = scan(problem, mu, run.counter)
        scans.append(new)
        run.record("response", mu, new.objective, new.violation, r, res.iterations)
        agree = abs(new.objective - res.t) <= options.tol * T
        edge = 1e-7
        on_box = bool(np.any((res.z <= box[0] + edge) & (box[0] > 0.0)) or
                      np.any((res.z >= box[1] - edge) & (box[1] < 1.0)))
        better = _rank(new.objective, new.violation, new.complete, ftol) < \
            _rank(current.objective, current.violation, current.complete, ftol)
        run.say(f"round {r}: NLP {res.status} after {res.iterations} iterations at "
                f"{problem.parameters(mu)} (trust region {radius:.3g}): level {res.t:.8g}, "
                f"full response {new.objective:.8g}, violation {new.violation:.3g}")
        if infeasible:
            if better:
                current = new
                run.path.append(mu.copy())
            if new.violation > ftol:
                break  # the least violation: no design of the box meets every constraint
            continue  # IPOPT's local infeasibility was not the problem's: go on from there
        if res.success and agree and not on_box and new.violation <= ftol and new.complete:
            current, status = new, OPTIMAL
            run.path.append(mu.copy())
            multipliers = _multipliers(problem, res, T)
            break
        # the trust region: how much of the decrease the tracked peaks promised the full
        # response delivers (rho); a feasibility-restoring step counts as delivered
        promised = current.objective - res.t
        rho = (current.objective - new.objective) / promised if promised > 0 else 1.0
        if better or (agree and np.allclose(res.z, zc)):
            current = new
            run.path.append(mu.copy())
            if rho >= 0.75 and on_box:
                radius = min(2.0 * radius, 1.0)
            elif rho < 0.25:
                radius *= 0.5
        else:  # the full response shows what the tracked peaks did not: a smaller step, and
            # the measure at the frequencies of what it found is tracked from now on
            radius *= 0.5
            for it in new.items:
                if it.role == OBJECTIVE and it.kind in MAXIMA and it.value > current.objective:
                    cr = current.cases[it.case]
                    current.items += probe_items(problem, current.mu, cr, problem.objective,
                                                 it.omega, OBJECTIVE)
        if radius < 1e-3:
            message = "the trust region shrank below 1e-3 of the ranges"
            break
    # the best design a full response has confirmed the value of (a confirmed optimum unless
    # an earlier design was as good to rounding: then that one)
    current = min(scans, key=lambda s: _rank(s.objective, s.violation, s.complete, ftol))
    feasible = current.violation <= ftol
    where = ", ".join(f"{k} = {v:.6g}" for k, v in problem.parameters(current.mu).items())
    if not feasible:
        status = INFEASIBLE
        worst = max(range(len(problem.constraints)), key=lambda j: current.violations[j])
        c = problem.constraints[worst]
        values = [v for v in current.constraint_values[worst] if v is not None]
        shown = (max(values) if c.sense == "<=" else min(values)) if values else float("nan")
        message = (f"no design within the bounds meets every constraint: the least violation "
                   f"found is {current.violation:.4g} (relative) at {where}, where "
                   f"{c.text!r} has {shown:.6g} against the limit {c.limit:g}")
    elif status == OPTIMAL:
        message = (f"optimum confirmed by a full response at {where}: highest "
                   f"{problem.objective} {current.objective:.8g} (start "
                   f"{start.objective:.8g})")
    else:
        why = message or "the full response kept disagreeing with the tracked peaks"
        message = (f"not confirmed after {options.max_rounds} round(s) ({why}); the best "
                   f"design a full response was computed at is {where}, highest "
                   f"{problem.objective} {current.objective:.8g}")
    if not current.complete:
        message += "; " + "; ".join(current.notes)
    return status, message, current, start, multipliers


def _multipliers(problem: DesignProblem, res: RoundResult, T: float) -> dict[int, float]:
    """d(objective*)/d(limit_j) from the NLP's multipliers of constraint j's rows: the
    scaled problem's rows are s (g - limit) / S, its objective t / T."""
    from .scan import constraint_scale

    out: dict[int, float] = {}
    for lam, it in zip(res.multipliers, res.rows):
        if it.role == OBJECTIVE:
            continue
        c = problem.constraints[it.role]
        out[it.role] = out.get(it.role, 0.0) - T * c.sign * float(lam) / constraint_scale(c)
    return out
