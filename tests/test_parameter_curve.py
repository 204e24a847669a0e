"""Curves in a model parameter at a fixed frequency (clearance_hbm.frf.parameter_curve,
``clearance-hbm curve``) checked against independent computations: single-frequency solves at
the curve's parameter values, and shooting's monodromy for the stability verdict."""

import json
import pickle
import subprocess
import sys

import numpy as np
import pytest

from clearance_hbm.cli import main
from clearance_hbm.frf import parameter_curve
from clearance_hbm.point import solve_point
from clearance_hbm.problem import HBProblem, ParameterLens
from clearance_hbm.results_io import load_response, save_response
from formulation import cases
from formulation.errors import InputError
from formulation.residual import HBSettings
from simulation.shooting import shoot

SETTINGS = HBSettings(12, 256)


@pytest.fixture(scope="module")
def alpha_curve():
    """Fig. 14's case at Omega 0.9 (a single period-1 orbit over the range) as alpha goes
    from 0.25 to 0.6."""
    return parameter_curve(cases.fig14(), "alpha", 0.25, 0.6, 0.9, SETTINGS)


def test_alpha_curve_equals_point_solves_and_shooting(alpha_curve):
    b = alpha_curve.branches[0]
    assert b.message.startswith("reached alpha = 0.6")
    assert b.points[0].parameter == 0.25 and b.points[-1].parameter == 0.6
    picks = np.linspace(0, len(b) - 1, 5).astype(int)
    for i in picks:
        pt = b.points[i]
        model = cases.fig14().with_parameters(alpha=pt.parameter)
        sol = solve_point(model, 0.9, SETTINGS, initial=pt.coefficients.ravel())
        assert sol.converged
        assert np.max(np.abs(sol.coefficients - pt.coefficients)) < 1e-9
        # the same orbit from the linear guess: an independent start
        fresh = solve_point(model, 0.9, SETTINGS)
        assert np.max(np.abs(fresh.coefficients - pt.coefficients)) < 1e-8
        r = shoot(model, 0.9, sol.state(0.0))
        assert r.converged
        if abs(r.max_multiplier - 1.0) > 0.02:
            assert r.stable == pt.stable, (pt.parameter, r.max_multiplier, pt.multipliers)


def test_curve_in_fp_through_a_fold_matches_independent_solves():
    """Case 2 at Omega 0.8 (inside the hysteresis of its primary resonance, folds at Omega
    0.754 and 0.874) in F_p: the response folds twice in the excitation amplitude (the jump
    phenomenon); every fifth point is re-solved from its own coefficients at its F_p and the
    parameter has an extremum at each fold."""
    r = parameter_curve(cases.case2(), "Fp", 0.01, 0.05, 0.8, SETTINGS,
                        progress=None)
    b = r.branches[0]
    assert b.points[-1].parameter == pytest.approx(0.05)
    folds = [sp for sp in b.special if sp.kind == "fold"]
    assert len(folds) == 2, b.message
    # the fold of the first (resonant) sheet lies below the range's upper end, the other above
    # its lower end: the curve is an S in (F_p, delta)
    assert 0.01 < min(sp.parameter for sp in folds) < max(sp.parameter for sp in folds) < 0.05
    values = b.values
    for sp in folds:  # the parameter has an extremum there
        near = values[max(sp.index - 2, 0): sp.index + 3]
        assert near.max() <= sp.parameter + 1e-9 or near.min() >= sp.parameter - 1e-9
    for i in range(0, len(b), 5):
        pt = b.points[i]
        model = ParameterLens.of(cases.case2(), "Fp").model_at(cases.case2(), pt.parameter)
        sol = solve_point(model, 0.8, SETTINGS, initial=pt.coefficients.ravel())
        assert sol.converged and np.max(np.abs(sol.coefficients - pt.coefficients)) < 1e-9


def test_lens_names_and_domains():
    m = cases.fig14()
    zeta = ParameterLens.of(m, "zeta")
    assert zeta.target == "C" and zeta.value == pytest.approx(0.025)
    assert zeta.model_at(m, 0.05).C == pytest.approx(0.1)
    assert ParameterLens.of(m, "Fp").model_at(m, 0.02).excitation.harmonics[0].amplitude == 0.02
    with pytest.raises(InputError, match="unknown parameter 'beta'"):
        ParameterLens.of(m, "beta")
    with pytest.raises(InputError, match="alpha = -0.1 is outside"):
        ParameterLens.of(m, "alpha").model_at(m, -0.1)
    with pytest.raises(InputError, match="b = 0 is outside"):
        parameter_curve(m, "b", 0.2, 0.0, 0.9)


def test_problem_description_pickles_and_computes_in_another_process():
    """The description is data only: unpickled in a fresh interpreter it rebuilds its CasADi
    Functions and gives the same curve, point for point."""
    problem = HBProblem(cases.fig14(), HBSettings(6, 130), "alpha", 0.9)
    blob = pickle.dumps(problem)
    assert pickle.loads(blob) == problem
    code = ("import pickle, sys, numpy as np\n"
            "from clearance_hbm.frf import curve, FRFOptions\n"
            "p = pickle.loads(sys.stdin.buffer.read())\n"
            "r = curve(p, 0.25, 0.4, FRFOptions(stability=False))\n"
            "sys.stdout.write(repr([float(v) for v in r.branches[0].values]))\n")
    out = subprocess.run([sys.executable, "-c", code], input=blob, capture_output=True,
                         check=True).stdout.decode()
    from clearance_hbm.frf import FRFOptions, curve

    here = curve(problem, 0.25, 0.4, FRFOptions(stability=False)).branches[0].values
    assert np.allclose(eval(out), here, rtol=0, atol=1e-14)


def test_saved_curve_loads_with_its_parameter_column(alpha_curve, tmp_path):
    save_response(alpha_curve, tmp_path)
    header = (tmp_path / "branches.csv").read_text().splitlines()[0].split(",")
    assert header[:5] == ["branch", "q", "omega", "Omega", "alpha"]
    back = load_response(tmp_path)
    assert back.vary == "alpha"
    assert np.array_equal(back.branches[0].values, alpha_curve.branches[0].values)
    assert np.array_equal(back.branches[0].column("max"), alpha_curve.branches[0].column("max"))


def test_cli_curve_writes_and_reports(tmp_path, capsys):
    out = tmp_path / "o"
    code = main(["curve", "--vary", "alpha", "--from", "0.25", "--to", "0.35", "--omega",
                 "0.9", "--case", "fig14", "--out", str(out), "--quiet", "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["branches"][0]["alpha_range"] == [0.25, 0.35]
    assert (out / "frf.png").is_file() and (out / "branches.csv").is_file()


@pytest.mark.parametrize("argv, message", [
    (["--vary", "beta", "--from", "0", "--to", "1"], "unknown parameter 'beta'"),
    (["--vary", "alpha", "--from", "0.25", "--to", "-0.5"], "alpha = -0.5 is outside"),
    (["--vary", "b", "--from", "0.2", "--to", "0"], "b = 0 is outside"),
    (["--vary", "alpha", "--from", "0.2", "--to", "0.2"], "--from and --to must differ"),
])
def test_cli_curve_bad_input_one_line_exit_2(argv, message, tmp_path, capsys):
    out = tmp_path / "o"
    code = main(["curve", *argv, "--case", "fig14", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()  # nothing half-written
