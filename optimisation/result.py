"""The result of an optimisation: what was found, how sure it is, and how it got there; saved
as ``optimum.json`` and ``history.csv``.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from clearance_hbm.results_io import plain

from .problem import MEASURE, DesignProblem
from .scan import MAXIMA, OBJECTIVE, Scan, constraint_scale

#: statuses: a local optimum confirmed by a full response; the best design found when the
#: rounds ran out before a confirmation; no design met every constraint
OPTIMAL, NOT_CONFIRMED, INFEASIBLE = "optimal", "not_confirmed", "infeasible"
ACTIVE_TOL = 1e-4  # a constraint within this share of its scale of its limit is active


@dataclass
class GridPoint:
    """A design of the coarse start grid: its objective and each constraint's margin (<= 0
    met, relative to the constraint's scale) from the sampled branch points."""

    mu: np.ndarray
    objective: float
    margins: list[float]
    complete: bool

    @property
    def violation(self) -> float:
        return max([max(m, 0.0) for m in self.margins if np.isfinite(m)], default=0.0)


@dataclass
class OptimisationResult:
    """``status`` (optimal / not_confirmed / infeasible) and ``message``; the design
    (``parameters``), its ``objective`` (the highest peak or band edge of the full response
    there, over every load case) and ``highest_stable`` (the same over stable solutions only);
    ``start`` and ``optimum`` scans (full responses and their items); the work done."""

    problem: DesignProblem
    status: str
    message: str
    mu: np.ndarray
    optimum: Scan
    start: Scan
    iterations: int
    rounds: int
    responses_computed: int
    seconds: float
    solver: str
    history: list[dict[str, Any]] = field(default_factory=list)
    grid: list[GridPoint] = field(default_factory=list)
    multipliers: dict[int, float] = field(default_factory=dict)  # constraint -> d obj / d limit
    path: list[np.ndarray] = field(default_factory=list)  # every accepted design, in order

    @property
    def success(self) -> bool:
        return self.status == OPTIMAL

    @property
    def parameters(self) -> dict[str, float]:
        return self.problem.parameters(self.mu)

    @property
    def objective(self) -> float:
        return float(self.optimum.objective)

    def peaks(self, scan: Scan) -> list[dict[str, Any]]:
        """The objective's items of a scan (peaks and rising band edges), highest first, with
        dJ/dmu of each (the adjoint sensitivities) where it is tracked."""
        w_r = [self.problem.case_model(c).reference_frequency()
               for c in range(len(self.problem.load_cases))]
        out = []
        for it in sorted((i for i in scan.items if i.role == OBJECTIVE and i.kind in MAXIMA),
                         key=lambda i: -i.value):
            st = it.track.state if it.track is not None else None
            out.append({
                "load_case": self.problem.load_cases[it.case].name, "kind": it.kind,
                "branch": it.branch, "q": it.q, "omega": it.omega,
                "Omega": it.omega / w_r[it.case], "value": it.value, "stable": it.stable,
                "order": it.order, "k": it.k,
                "sensitivities": {} if st is None else
                {n: float(g) for n, g in zip(self.problem.names, st.grad)}})
        return out

    def constraints(self, scan: Scan | None = None) -> list[dict[str, Any]]:
        """Every constraint at a scan (default the optimum): per load case its worst value
        over the periodic solutions, the limit, whether it is met and whether it is active."""
        scan = self.optimum if scan is None else scan
        out = []
        for j, c in enumerate(self.problem.constraints):
            for k, case in enumerate(self.problem.cases_of(c)):
                value = scan.constraint_values[j][k]
                scale = constraint_scale(c)
                entry: dict[str, Any] = {
                    "constraint": c.text, "load_case": self.problem.load_cases[case].name,
                    "value": value, "sense": c.sense, "limit": c.limit,
                    "satisfied": value is None or c.violation(value) / scale <= 1e-6,
                    "active": value is not None and abs(value - c.limit) <= ACTIVE_TOL * scale,
                }
                if c.kind == MEASURE:
                    entry["measure"] = c.measure
                    entry["where"] = ({"omega": c.omega} if c.band is None else
                                      {"band": list(c.band)})
                    if value is None:
                        entry["note"] = "no periodic solution there"
                else:
                    entry["unit"] = "torque margin to the stage boundary (>= 0: inside)"
                    st = next((i.track.state for i in scan.items if i.role == j and
                               i.case == case and i.track is not None), None)
                    if st is not None:
                        entry["detail"] = st.detail
                items = [i for i in scan.items if i.role == j and i.case == case and
                         i.track is not None and i.track.state is not None]
                if items:
                    worst = max(items, key=lambda i: c.sign * i.value).track.state
                    entry["sensitivities"] = {n: float(g) for n, g in
                                              zip(self.problem.names, worst.grad)}
                if j in self.multipliers:
                    entry["objective_per_limit"] = self.multipliers[j]
                out.append(entry)
        return out

    def bounds(self) -> dict[str, dict[str, Any]]:
        out = {}
        for v, value in zip(self.problem.variables, self.mu):
            tol = 1e-6 * v.width
            at = "lower" if value <= v.lower + tol else "upper" if value >= v.upper - tol \
                else None
            out[v.name] = {"lower": v.lower, "upper": v.upper, "active": at}
        return out

    def as_dict(self) -> dict[str, Any]:
        """The JSON of ``optimum.json`` and ``--json``."""
        return plain({
            "status": self.status, "message": self.message, "parameters": self.parameters,
            "objective": self.objective, "objective_measure": self.problem.objective,
            "highest_stable": self.optimum.highest_stable,
            "band_rad_s": list(self.problem.band),
            "load_cases": [{"name": lc.name, "parameters": dict(lc.parameters)}
                           for lc in self.problem.load_cases],
            "bounds": self.bounds(),
            "peaks": {"optimum": self.peaks(self.optimum), "start": self.peaks(self.start)},
            "constraints": self.constraints(),
            "start": {"parameters": self.problem.parameters(self.start.mu),
                      "objective": self.start.objective,
                      "highest_stable": self.start.highest_stable,
                      "constraints": self.constraints(self.start)},
            "notes": self.optimum.notes,
            "iterations": self.iterations, "rounds": self.rounds,
            "responses_computed": self.responses_computed, "seconds": self.seconds,
            "solver": self.solver,
            "settings": {"harmonics": self.problem.settings.harmonics,
                         "samples": self.problem.settings.samples},
            "history": self.history,
        })


HISTORY_COLUMNS = ("kind", "round", "iteration")


def history_columns(problem: DesignProblem) -> list[str]:
    return [*HISTORY_COLUMNS, *problem.names, "objective", "max_violation",
            "responses_computed", "seconds"]


def save_result(result: OptimisationResult, folder: str | Path) -> list[Path]:
    """``optimum.json``, ``history.csv`` and the plots into ``folder`` (created)."""
    from .plots import plot_design_path, plot_responses

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    files = []
    path = folder / "optimum.json"
    data = result.as_dict()
    path.write_text(json.dumps(data, indent=1, allow_nan=False) + "\n")
    files.append(path)
    path = folder / "history.csv"
    columns = history_columns(result.problem)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for row in result.history:
            w.writerow(["" if row.get(c) is None else
                        repr(float(row[c])) if isinstance(row.get(c), (float, np.floating))
                        else row.get(c) for c in columns])
    files.append(path)
    files.append(plot_responses(result, folder / "response_before_after.png"))
    if len(result.problem.variables) >= 1:
        files.append(plot_design_path(result, folder / "design_path.png"))
    return files
