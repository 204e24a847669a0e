"""Clutch design: choose the first stage (half-clearance b, stiffness ratio alpha) to minimise
the highest resonance peak of the transmitted torque over the operating range, under stated
requirements; for the paper's Case 2 (normalised, inferred parameters) and for the sdof
reduction of the Table 1 rig (physical units: N m, rad, rpm).

The transmitted torque is the clutch spring's, K f_s(delta) (measure ``torque_p2p``: its
peak-to-peak over the period; the viscous part C delta' is not in it). The objective covers
every periodic solution the frequency response finds in the range (period-1 and period-doubled
branches, stable or not); the highest stable value is reported beside it.

Requirements (the same three for both parts; without them the torque optimum is the softest,
widest first stage the bounds allow):

1. isolation at the stated operating speed: the transmitted torque there, for every periodic
   solution, at most the excitation's own peak-to-peak 2 T_p (transmissibility <= 1);
2. the idle mean torque inside the first stage: a static load case ``idle`` whose mean point
   must sit in the first stage (torque margin alpha K b - T_idle >= 0);
3. travel: the clutch's relative displacement stays within a stop over the range (p2p for
   Case 2, max |delta| for the rig).

Each part: the optimisation (optimisation.optimise: start grid, epigraph NLP over the tracked
peaks with exact adjoint gradients, full response at every accepted design), the response
before and after, the design path on the objective map with each constraint's boundary, the
sensitivities of the active peaks at the optimum and each constraint's shadow price
(d objective / d limit), and the brute-force check: a grid of full responses over the bounds
(21 x 21 in the full version) evaluated independently (optimisation.brute_force), whose best
feasible design the optimum must not be worse than, and the objective recomputed at the
optimum by that route.
"""

from __future__ import annotations

import math
import sys
from typing import Sequence

from clearance_hbm.frf import FRFOptions
from continuation.problem import ContinuationOptions
from formulation import cases
from formulation.residual import HBSettings
from optimisation import (DesignProblem, LoadCase, OptimiseOptions, Variable, brute_force,
                          optimise, parse_constraint)
from optimisation.plots import plot_design_path, plot_responses

from . import runner

NAME = "clutch-design"
TITLE = ("Clutch design: (b, alpha) against the highest transmitted-torque peak, Case 2 and the "
         "Table 1 rig (sdof, N m and rpm)")

#: the rig's engine order: a four-cylinder four-stroke engine fires twice per revolution
ORDER = 2


def rpm_to_rad_s(rpm: float) -> float:
    return ORDER * rpm * 2.0 * math.pi / 60.0


def rad_s_to_rpm(w: float) -> float:
    return w * 60.0 / (ORDER * 2.0 * math.pi)


def case2_problem(settings: HBSettings, low: float = 0.2,
                  frf: FRFOptions = FRFOptions()) -> tuple[DesignProblem, dict]:
    """Case 2 (normalised units, Omega = w): range Omega 0.2-1.6 (from ``low``), operating speed
    Omega 1.4 (above the resonance, where the period-2 response lives), idle F_m 0.02, travel
    p2p 1.45 over the range."""
    model = cases.case2()
    req = {"range_Omega": [low, 1.6], "operating_Omega": 1.4,
           "isolation_limit": 2 * 0.03, "idle_Fm": 0.02, "travel_p2p": 1.45,
           "b_bounds": [0.05, 0.5], "alpha_bounds": [0.05, 1.0]}
    problem = DesignProblem(
        model, [Variable("b", *req["b_bounds"]), Variable("alpha", *req["alpha_bounds"])],
        "torque_p2p", tuple(req["range_Omega"]),
        [parse_constraint(f"[drive] torque_p2p@{req['operating_Omega']}<="
                          f"{req['isolation_limit']}"),
         parse_constraint("[idle] mean_in_first_stage"),
         parse_constraint(f"[drive] p2p@{low}:1.6<={req['travel_p2p']}")],
        [LoadCase("drive"), LoadCase("idle", {"Fm": req["idle_Fm"]}, dynamic=False)], settings,
        frf)
    return problem, req


def rig_problem(settings: HBSettings) -> tuple[DesignProblem, dict]:
    """The Table 1 rig reduced to Eq. (6) (I = I1 (I2 + I3) / (I1 + I2 + I3), K = k_c2,
    T_p on I1 scaled by I / I1; assumed clutch damping zeta 0.05; studies/fig4_5_clutch_rig.py):
    range 1000-4000 rpm (firing order 2), isolation at 3000 rpm, idle mean torque 1.5 N m,
    travel max |delta| 0.025 rad (1.43 deg)."""
    from .fig4_5_clutch_rig import reduced_model

    model = reduced_model(cases.clutch_rig())
    tp = model.excitation.harmonics[0].amplitude
    req = {"range_rpm": [1000.0, 4000.0], "operating_rpm": 3000.0,
           "isolation_limit_Nm": 2 * tp, "idle_Tm_Nm": 1.5, "travel_rad": 0.025,
           "b_bounds_rad": [0.004, 0.03], "alpha_bounds": [0.05, 1.0]}
    lo, hi = (rpm_to_rad_s(r) for r in req["range_rpm"])
    w_op = rpm_to_rad_s(req["operating_rpm"])
    problem = DesignProblem(
        model, [Variable("b", *req["b_bounds_rad"]), Variable("alpha", *req["alpha_bounds"])],
        "torque_p2p", (lo, hi),
        [parse_constraint(f"[drive] torque_p2p@{w_op!r}<={req['isolation_limit_Nm']!r}"),
         parse_constraint("[idle] mean_in_first_stage"),
         parse_constraint(f"[drive] max_abs@{lo!r}:{hi!r}<={req['travel_rad']}")],
        [LoadCase("drive"), LoadCase("idle", {"Tm": req["idle_Tm_Nm"]}, dynamic=False)],
        settings)
    return problem, req


def _part(study: runner.Study, key: str, problem: DesignProblem, options: OptimiseOptions,
          n_grid: int, unit_scale: float, unit: str, labels: list[str]) -> None:
    """Optimise, check by brute force, write the figures and numbers of one part."""
    result = optimise(problem, options, progress=lambda s: study.log(f"{key}: {s}", every=2))
    p = result.parameters
    study.report(f"{key}_status", result.status, f"{key}: status")
    study.report(f"{key}_parameters", p, f"{key}: optimum")
    study.report(f"{key}_start_parameters", problem.parameters(result.start.mu),
                 f"{key}: start (best of the {options.grid} x {options.grid} grid)")
    study.report(f"{key}_start_objective", result.start.objective,
                 f"{key}: highest transmitted torque p2p at the start")
    study.report(f"{key}_objective", result.objective,
                 f"{key}: highest transmitted torque p2p at the optimum")
    study.report(f"{key}_highest_stable", result.optimum.highest_stable,
                 f"{key}: the same over stable solutions only")
    study.report(f"{key}_bounds_active", {n: b["active"] for n, b in result.bounds().items()},
                 f"{key}: bounds active at the optimum")
    cons = result.constraints()
    study.report(f"{key}_constraints",
                 [{"constraint": c["constraint"], "value": c["value"], "limit": c["limit"],
                   "active": c["active"], "satisfied": c["satisfied"],
                   "objective_per_limit": c.get("objective_per_limit")} for c in cons],
                 f"{key}: constraints at the optimum (value, limit, active, d objective / d "
                 "limit)")
    peaks = result.peaks(result.optimum)
    top = [pk for pk in peaks if pk["value"] >= result.objective * (1 - 1e-4)]
    study.report(f"{key}_active_peaks",
                 [{"Omega": pk["Omega"], "value": pk["value"], "stable": pk["stable"],
                   "order": pk["order"], "sensitivities": pk["sensitivities"]} for pk in top],
                 f"{key}: the highest peak(s) at the optimum with d value / d (b, alpha)")
    active = [c["constraint"] for c in cons if c["active"]]
    at_bound = [f"{n} at its {b['active']} bound" for n, b in result.bounds().items()
                if b["active"]]
    flat = sorted({n for pk in top for n, d in pk["sensitivities"].items()
                   if abs(d) <= 1e-9 * max(1.0, abs(pk["value"]))})
    study.note(f"{key}: at the optimum the active constraint(s) are "
               f"{', '.join(active) or 'none'}; {', '.join(at_bound) or 'no bound is active'}"
               + (f"; the highest peak does not depend on {', '.join(flat)} there"
                  + (" (the motion at the peak stays inside the first stage, so the "
                     "clearance's width does not enter it: a wider b is as good)"
                     if "b" in flat else "") if flat else ""))
    study.report(f"{key}_constraint_sensitivities",
                 {c["constraint"]: c.get("sensitivities") for c in cons},
                 f"{key}: d (constraint value) / d (b, alpha) at the optimum")
    study.report(f"{key}_work", {"responses": result.responses_computed,
                                 "iterations": result.iterations, "rounds": result.rounds,
                                 "seconds": round(result.seconds, 2)},
                 f"{key}: work")
    again = brute_force.evaluate(problem, result.mu)
    study.report(f"{key}_recomputed_objective", again.objective,
                 f"{key}: objective recomputed at the optimum by the brute-force route")
    study.report(f"{key}_recomputed_margins", again.margins,
                 f"{key}: constraint margins recomputed there (<= 0 met)")
    if not study.quick:  # the discretisation: the same design at the paper's n_max = 12
        paper = DesignProblem(problem.model, problem.variables, problem.objective, problem.band,
                              problem.constraints, problem.load_cases, HBSettings(12, 256),
                              problem.frf)
        h12 = brute_force.evaluate(paper, result.mu).objective
        study.report(f"{key}_objective_h12", h12,
                     f"{key}: the optimum's objective at H = 12, N = 256")
        study.report(f"{key}_objective_h12_relative_difference", result.objective / h12 - 1,
                     f"{key}: H = {problem.settings.harmonics} against H = 12, relative")
    study.log(f"{key}: brute-force grid {n_grid} x {n_grid}")
    rows = brute_force.grid(problem, n_grid,
                            lambda k, r: study.log(f"{key}: brute force {k}/{n_grid ** 2}",
                                                   every=5))
    best = brute_force.best_feasible(rows)
    study.report(f"{key}_brute_force_best", math.nan if best is None else best.objective,
                 f"{key}: best feasible objective of the {n_grid} x {n_grid} brute-force grid")
    study.report(f"{key}_brute_force_best_parameters",
                 {} if best is None else problem.parameters(best.mu),
                 f"{key}: at")
    study.report(f"{key}_no_worse_than_grid",
                 bool(best is None or result.objective <= best.objective * (1 + 1e-9)),
                 f"{key}: optimum no worse than the grid's best feasible design")
    columns = {n: [float(r.mu[i]) for r in rows] for i, n in enumerate(problem.names)}
    columns["objective"] = [r.objective for r in rows]
    for j, c in enumerate(problem.constraints):
        columns[f"margin {c.text}"] = [r.margins[j] for r in rows]
    columns["complete"] = [r.complete for r in rows]
    study.write_csv(f"{key}_brute_force.csv", columns)
    hist = result.history
    study.write_csv(f"{key}_history.csv", {k: [row.get(k) for row in hist] for k in hist[0]})
    study.write_csv(f"{key}_peaks_at_optimum.csv", {
        "Omega": [pk["Omega"] for pk in peaks], "value": [pk["value"] for pk in peaks],
        "stable": [pk["stable"] for pk in peaks], "order": [pk["order"] for pk in peaks],
        "kind": [pk["kind"] for pk in peaks], "q": [pk["q"] for pk in peaks],
        **{f"d_value_d_{n}": [pk["sensitivities"].get(n) for pk in peaks]
           for n in problem.names}})
    study.files.append(plot_responses(result, study.path(f"{key}_response.png"), unit_scale,
                                      unit))
    study.files.append(plot_design_path(
        result, study.path(f"{key}_design_path.png"),
        [(r.mu, r.objective, r.margins) for r in rows],
        title=f"{key}: highest torque_p2p over the range ({n_grid} x {n_grid} brute force), "
              "constraint boundaries, design path", labels=labels))


def run(study: runner.Study) -> None:
    quick = study.quick
    H = 4 if quick else 6
    settings = HBSettings(H, 10 * (2 * H + 1) if H > 4 else 90)
    options = OptimiseOptions(grid=2 if quick else 3)
    n_grid = 3 if quick else 21
    # quick: continuation steps up to 3 times longer (fewer points; peaks are located exactly)
    frf = FRFOptions(continuation=ContinuationOptions(max_step=0.3)) if quick else FRFOptions()
    problem, req = case2_problem(settings, frf=frf)
    study.describe("Case 2", cases.case2().parameters(), inferred=True)
    study.report("case2_requirements", req, "Case 2 requirements")
    _part(study, "case2", problem, options, n_grid, 1.0, "Omega",
          [f"isolation at Omega {req['operating_Omega']}", "idle mean point in the first stage",
           f"travel p2p <= {req['travel_p2p']}"])
    if not quick:
        rig, req = rig_problem(settings)
        study.describe("rig (sdof reduction of Table 1)", rig.model.parameters(), inferred=True,
                       why="the clutch damping is assumed (zeta 0.05 of the clutch mode; "
                           "Table 1 gives none) and the engine order is ours")
        study.report("rig_requirements", req, "rig requirements (N m, rad, rpm)")
        _part(study, "rig", rig, options, n_grid, 1.0 / rpm_to_rad_s(1.0), "engine speed (rpm)",
              [f"isolation at {req['operating_rpm']:.0f} rpm",
               f"idle {req['idle_Tm_Nm']} N m in the first stage",
               f"travel max |delta| <= {req['travel_rad']} rad"])
    study.note(f"harmonic balance with H = {H}, N = {settings.samples}: the optimum and the "
               "brute-force grid use the same discretisation"
               + ("" if quick else "; the optimum's objective at the paper's n_max = 12 is "
                  "reported beside it (*_objective_h12)"))
    study.note("the transmitted torque here is the clutch spring's K f_s(delta); the damper's "
               "C delta' is not included in torque_p2p")
    if quick:
        study.note("quick version: Case 2 only, H = 4, continuation steps up to 0.3, a 2 x 2 "
                   "start grid and a 3 x 3 brute-force check (the full version: both parts, "
                   "H = 6, steps up to 0.1, 3 x 3 and 21 x 21)")


def main(argv: Sequence[str] | None = None) -> int:
    return runner.main(run, NAME, TITLE, argv)


if __name__ == "__main__":
    sys.exit(main())
