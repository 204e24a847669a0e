"""Optimisation against resonance peaks (optimisation/, clearance-hbm optimise), checked by
independent methods: central differences of peaks re-solved from scratch at perturbed designs
(the tracked gradients), closed-form statics (the mean-point margin), and brute-force grids of
full frequency responses (optimisation.brute_force: its own responses, peaks located by
clearance_hbm.peaks, constraints solved by solve_point) for the optimum and for the objective
and constraints recomputed at the reported design. The 21 x 21 grids are slow tests."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from clearance_hbm import cli_optimise
from clearance_hbm.peaks import PeakSystem
from clearance_hbm.point import solve_point
from formulation import cases
from formulation.measures import parse_measure
from formulation.residual import HBSettings
from optimisation import (DesignProblem, LoadCase, OptimiseOptions, Variable, brute_force,
                          optimise, parse_constraint)
from optimisation.examples import PROBLEMS
from optimisation.scan import EDGE, PEAK, POINT, STATIC, Counter, scan

LOW = HBSettings(4, 90)
SDOF = ["--zeta", "0.025", "--alpha", "0.25", "--b", "0.1745", "--Fm", "0.05", "--Fp", "0.03"]
QUICK = [*SDOF, "--harmonics", "4", "--samples", "90", "--quiet"]


# -- the problem's text forms -------------------------------------------------------------------
def test_constraint_texts():
    c = parse_constraint("torque_p2p@1.4<=0.5", frequency_scale=2.0)
    assert (c.kind, c.measure, c.omega, c.band, c.sense, c.limit) == \
        ("measure", "torque_p2p", 2.8, None, "<=", 0.5)
    c = parse_constraint("[drive] p2p@clutch@0.2:1.6<=1e-3")
    assert (c.measure, c.band, c.sense, c.limit, c.load_case) == \
        ("p2p@clutch", (0.2, 1.6), "<=", 1e-3, "drive")
    c = parse_constraint("rms@0.8>=0.1")
    assert (c.omega, c.sense, c.sign) == (0.8, ">=", -1.0)
    c = parse_constraint("[idle] mean_in_first_stage")
    assert (c.kind, c.stage, c.load_case, c.sense, c.limit) == \
        ("mean_in_stage", "first", "idle", ">=", 0.0)
    c = parse_constraint("mean_in_stage:second_positive@clutch")
    assert (c.stage, c.clearance) == ("second_positive", "clutch")
    assert c.violation(-0.5) == 0.5 and c.violation(0.1) == 0.0


# -- bad input: one line, exit 2, nothing written ------------------------------------------------
@pytest.mark.parametrize("args, words", [
    (["--objective", "peak2peak"], "unknown measure"),
    (["--vary", "beta=0.1:0.2"], "unknown parameter 'beta'"),
    (["--vary", "b=0.2:0.2"], "empty"),
    (["--vary", "b=0.3:0.1"], "inverted"),
    (["--vary", "alpha=-0.5:0.5"], "alpha"),
    (["--vary", "b"], "NAME=LO:HI"),
    (["--band", "-0.5", "1.0"], "band"),
    (["--band", "1.6", "0.2"], "inverted"),
    (["--band", "0", "1.0"], "band"),
    (["--constraint", "foo@1.0<=1"], "unknown measure"),
    (["--constraint", "p2p<=1"], "@OMEGA"),
    (["--constraint", "p2p@-1<=1"], "constraint"),
    (["--constraint", "p2p@0.2:1.0>=1"], "only <="),
    (["--constraint", "[idle] mean_in_first_stage"], "unknown load case 'idle'"),
    (["--constraint", "mean_in_stage:third"], "stage"),
    (["--load-case", "idle:Fm=abc"], "PARAM=NUMBER"),
    (["--load-case", "idle:beta=0.1"], "unknown parameter"),
    (["--solver", "snopt"], "invalid choice"),
])
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, args, words):
    out = tmp_path / "out"
    code = cli_optimise.main([*QUICK, "--vary", "alpha=0.3:0.9", *args, "--out", str(out)])
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("note:")]
    assert code == 2, err
    assert len(lines) == 1 and words in lines[0] and "Traceback" not in err, err
    assert not out.exists()


# -- gradients: the adjoint against central differences of independently re-solved features ---
def _resolve_peak(peak_item, model):
    """The peak re-solved from scratch (a fresh PeakSystem from the located peak's point) on
    the model at a perturbed design: value."""
    st = peak_item.track.state
    settings = peak_item.track.settings
    system = PeakSystem(model, settings, parse_measure("torque_p2p", model, settings))
    n = system.nvar
    it = system.solve(system.start(st.x[:n], st.x[n]))
    assert it.converged
    return system.measure.value(it.x[:n], it.x[n])


def test_tracked_sensitivities_against_central_differences():
    """Peaks and rising band edges of torque_p2p, a constraint at a frequency and the static
    mean-point margin of a second load case, at Case 2 with (b, alpha) varied: every tracked
    gradient against central differences (h = 1e-5) of the feature solved afresh at mu +- h
    (peaks by Newton on a new peak system, points by solve_point, the statics in closed form:
    alpha K b - T_m)."""
    problem = DesignProblem(
        cases.case2(), [Variable("b", 0.05, 0.5), Variable("alpha", 0.05, 1.0)], "torque_p2p",
        (0.3, 0.8), [parse_constraint("p2p@0.7<=2.0"),
                     parse_constraint("[idle] mean_in_first_stage")],
        [LoadCase("drive"), LoadCase("idle", {"Fm": 0.02}, dynamic=False)], LOW)
    mu = np.array([0.2, 0.3])
    sc = scan(problem, mu, Counter())
    kinds = {it.kind for it in sc.items}
    assert {PEAK, EDGE, POINT, STATIC} <= kinds, kinds
    h = 1e-5
    for it in sc.items:
        if it.track is None or it.kind not in (PEAK, EDGE, POINT, STATIC):
            continue
        grad = it.track.state.grad
        for i in range(2):
            e = np.zeros(2)
            e[i] = h
            vals = []
            for sign in (1, -1):
                model = problem.model_at(it.case, mu + sign * e)
                if it.kind == PEAK:
                    vals.append(_resolve_peak(it, model))
                elif it.kind in (EDGE, POINT):
                    st = it.track.state
                    measure = "torque_p2p" if it.role == "objective" else "p2p"
                    sol = solve_point(model, st.omega, it.track.settings, initial=st.x)
                    assert sol.converged
                    vals.append(parse_measure(measure, model, it.track.settings).value(
                        sol.coefficients.ravel(), st.omega))
                else:
                    b, alpha = mu + sign * e
                    vals.append(alpha * model.K * b - model.excitation.mean)
            fd = (vals[0] - vals[1]) / (2 * h)
            assert abs(grad[i] - fd) <= 1e-5 * max(abs(fd), 1e-2), (it.kind, it.omega, i,
                                                                    grad[i], fd)
    static = next(it for it in sc.items if it.kind == STATIC)
    assert static.value == pytest.approx(0.3 * 1.0 * 0.2 - 0.02, rel=1e-12)


# -- a whole run through the command line -----------------------------------------------------
def test_cli_optimum_confirmed_and_no_worse_than_a_brute_force_grid(tmp_path, capsys):
    """Case 2, b fixed at 0.25, alpha in 0.3..0.9: minimise the highest torque_p2p peak over
    Omega 0.5-1.2 keeping p2p over the band <= 1.4 (softer lowers the torque and raises the
    travel, so the optimum is on the constraint). Exit 0, the files and their keys; the
    objective and the constraint recomputed at the reported design by the brute-force route;
    no feasible design of a 5-point brute-force grid is better."""
    out = tmp_path / "opt"
    args = [*QUICK, "--vary", "alpha=0.3:0.9", "--set", "b=0.25", "--objective",
            "torque_p2p", "--band", "0.5", "1.2", "--constraint", "p2p@0.5:1.2<=1.4",
            "--grid", "2", "--out", str(out), "--json"]
    code = cli_optimise.main(args)
    captured = capsys.readouterr()
    assert code == 0, captured.err
    data = json.loads(captured.out)
    for key in ("status", "message", "parameters", "objective", "peaks", "constraints",
                "iterations", "responses_computed", "seconds", "history", "highest_stable"):
        assert key in data
    assert data["status"] == "optimal" and set(data["parameters"]) == {"alpha"}
    assert data["peaks"]["optimum"] and data["peaks"]["start"]
    (con,) = data["constraints"]
    assert con["active"] and con["value"] <= 1.4 * (1 + 1e-6)
    saved = json.loads((out / "optimum.json").read_text())
    assert saved["objective"] == data["objective"]
    with open(out / "history.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {"kind", "alpha", "objective", "max_violation"} <= set(rows[0])
    assert {r["kind"] for r in rows} >= {"grid", "nlp", "response"}
    for name in ("response_before_after.png", "design_path.png"):
        assert (out / name).stat().st_size > 5000
    problem = DesignProblem(cases.case2().with_parameters(b=0.25),
                            [Variable("alpha", 0.3, 0.9)], "torque_p2p", (0.5, 1.2),
                            [parse_constraint("p2p@0.5:1.2<=1.4")], settings=LOW)
    alpha = data["parameters"]["alpha"]
    again = brute_force.evaluate(problem, np.array([alpha]))
    assert again.objective == pytest.approx(data["objective"], rel=1e-6)
    assert again.margins[0] <= 1e-6
    rows = brute_force.grid(problem, 5)
    best = brute_force.best_feasible(rows)
    assert best is not None and data["objective"] <= best.objective * (1 + 1e-9)
    assert any(not r.feasible for r in rows)  # the constraint does cut the range


def test_cli_infeasible_reports_the_least_violation(tmp_path, capsys):
    """p2p over the band <= 0.5 cannot be met for alpha in 0.3..0.9 (the linear value alone is
    about 1.2): exit 1, one line saying so with the least violation, the result written with
    status infeasible at the least violating design, which no end of the range beats."""
    out = tmp_path / "opt"
    code = cli_optimise.main([*QUICK, "--vary", "alpha=0.3:0.9", "--set", "b=0.25",
                              "--objective", "torque_p2p", "--band", "0.5", "1.2",
                              "--constraint", "p2p@0.5:1.2<=0.5", "--grid", "2",
                              "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1
    assert "infeasible" in err and "least violation" in err
    data = json.loads((out / "optimum.json").read_text())
    assert data["status"] == "infeasible"
    (con,) = data["constraints"]
    assert not con["satisfied"] and con["value"] > 0.5
    problem = DesignProblem(cases.case2().with_parameters(b=0.25),
                            [Variable("alpha", 0.3, 0.9)], "torque_p2p", (0.5, 1.2),
                            [parse_constraint("p2p@0.5:1.2<=0.5")], settings=LOW)
    ends = [brute_force.evaluate(problem, np.array([a])).margins[0] for a in (0.3, 0.9)]
    assert (con["value"] - 0.5) / 0.5 <= min(ends) + 1e-6


# -- the two check problems against 21 x 21 brute-force grids (slow) ---------------------------
@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(PROBLEMS))
def test_optimum_no_worse_than_the_21x21_brute_force_grid(name):
    """absorber (optimum inside the bounds: two equal peaks) and travel (optimum on the
    travel constraint), H = 4: the optimum is confirmed, no worse than the best feasible
    design of a 21 x 21 grid of full responses, and the brute-force route at the reported
    design gives the reported objective and meets the constraints."""
    problem = PROBLEMS[name](LOW)
    result = optimise(problem, OptimiseOptions())
    assert result.status == "optimal", result.message
    again = brute_force.evaluate(problem, result.mu)
    assert again.objective == pytest.approx(result.objective, rel=1e-6)
    assert all(m <= 1e-6 for m in again.margins)
    best = brute_force.best_feasible(brute_force.grid(problem, 21))
    assert best is not None
    assert result.objective <= best.objective * (1 + 1e-9), (result.parameters, best.mu)
    bounds = result.bounds()
    if name == "absorber":
        assert all(b["active"] is None for b in bounds.values())
        top = [p for p in result.peaks(result.optimum)][:2]
        assert top[1]["value"] == pytest.approx(top[0]["value"], rel=1e-5)  # equal peaks
    else:
        assert any(c["active"] for c in result.constraints())


# -- the design study -------------------------------------------------------------------------
def test_clutch_design_quick(tmp_path):
    from studies import clutch_design, runner

    s = runner.run_module(clutch_design, quick=True, out=tmp_path)
    n = s["numbers"]
    assert n["case2_status"] == "optimal"
    assert n["case2_objective"] <= n["case2_start_objective"]
    assert n["case2_objective"] <= n["case2_brute_force_best"] * (1 + 1e-9)
    assert n["case2_recomputed_objective"] == pytest.approx(n["case2_objective"], rel=1e-6)
    assert (tmp_path / "case2_design_path.png").stat().st_size > 10_000
    assert not math.isnan(n["case2_highest_stable"])


def test_spec_file_and_load_case_file_build_the_same_problem(tmp_path):
    """A TOML spec (objective, band, vary, constraints, a static load case) and a load-case
    file give the problem the flags describe; flags win over the spec; unknown keys are
    refused."""
    import argparse

    from clearance_hbm.cli import _Parser

    spec = tmp_path / "spec.toml"
    spec.write_text('objective = "torque_p2p"\nband = [0.5, 1.2]\n'
                    'constraints = ["[idle] mean_in_first_stage"]\nsolver = "sqpmethod"\n'
                    '[vary]\nalpha = [0.3, 0.9]\nb = [0.1, 0.4]\n'
                    '[[load_case]]\nname = "idle"\nFm = 0.02\nstatic = true\n')
    case = tmp_path / "drive.toml"
    case.write_text('name = "drive"\nFp = 0.02\n')
    parser = _Parser(prog="clearance-hbm")
    sub = parser.add_subparsers(dest="command")
    cli_optimise.add_parser(sub)
    args = parser.parse_args(["optimise", *QUICK, "--spec", str(spec), "--load-case",
                              str(case), "--band", "0.6", "1.1", "--out", str(tmp_path / "o")])
    assert isinstance(args, argparse.Namespace)
    problem, options, scale = cli_optimise.build_problem(args)
    assert problem.objective == "torque_p2p" and problem.band == (0.6, 1.1)
    assert [(v.name, v.lower, v.upper) for v in problem.variables] == \
        [("alpha", 0.3, 0.9), ("b", 0.1, 0.4)]
    assert [(c.name, c.dynamic) for c in problem.load_cases] == [("idle", False),
                                                                 ("drive", True)]
    assert problem.case_model(1).excitation.harmonics[0].amplitude == pytest.approx(0.02)
    assert options.solver == "sqpmethod"
    spec.write_text('objectiv = "p2p"\n')
    assert cli_optimise.main([*QUICK, "--spec", str(spec), "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()
