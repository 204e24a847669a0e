"""Issue 13: results that are complete or say so, resources estimated before they are spent,
inputs checked at the door. Each case from the issue as a test (interrupts and output folders
are in tests/test_interrupts.py)."""

import json
import math

import numpy as np
import pytest

from clearance_hbm.cli import main
from clearance_hbm.frf import FRFOptions, frequency_response
from continuation.problem import ContinuationOptions
from formulation import cases
from formulation.chain import ClearanceSpring, Damper, Spring, Torque, TorsionalChain
from formulation.clearance import Clearance
from formulation.errors import InputError
from formulation.excitation import Excitation
from formulation.models import SdofModel
from formulation.residual import HBSettings


def _one_line(capsys, code, expected_code, text):
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith(("note:", "warning:"))]
    assert code == expected_code and len(lines) == 1 and text in lines[0], err
    return lines[0]


def test_curve_that_folds_back_to_its_start_is_completed_from_the_other_end():
    """Item 0: the start solution at Omega 0.3 lies on a part of the response that folds
    back to 0.3; the rest of the curve is reached from Omega 2.0."""
    model = SdofModel.normalised(0.03, 0.05, 0.26, 0.04, 0.025)
    r = frequency_response(model, 0.3, 2.0, HBSettings(12, 256),
                           FRFOptions(stability=False, branch_switching=False))
    roots = [b for b in r.branches if b.parent is None]
    assert len(roots) == 2 and r.status == "complete", r.status_reason
    assert roots[0].omega.max() < 0.31  # the folded-back start
    assert roots[1].omega.min() == pytest.approx(0.3) and roots[1].omega.max() == 2.0


@pytest.mark.parametrize("scale", [1e-6, 1e-4, 1e-2])
def test_linear_peak_resolved_whatever_the_response_size(scale):
    """Item 7: entirely inside the first stage (b = 10) the response is linear with stiffness
    alpha K; the curve's largest max is within 1 % of the closed-form peak at every scale."""
    zeta, alpha = 0.025, 0.25
    model = SdofModel.normalised(zeta, alpha, 10.0, 0.0, scale)
    r = frequency_response(model, 0.2, 1.6, HBSettings(4, 90), FRFOptions(stability=False))
    z1 = zeta / math.sqrt(alpha)  # damping ratio of the first stage
    peak = scale / alpha / (2.0 * z1 * math.sqrt(1.0 - z1 * z1))
    recorded = max(b.column("max").max() for b in r.branches)
    assert abs(recorded - peak) < 0.01 * peak, (recorded, peak)


def test_cut_branch_is_incomplete_exit_1(tmp_path, capsys):
    """Item 6: a branch cut by --max-points makes the result incomplete: exit 1, the summary's
    first line says so, the JSON carries the status."""
    out = tmp_path / "o"
    code = main(["frf", "--case", "case2", "--max-points", "30", "--no-branch-switching",
                 "--harmonics", "4", "--samples", "90", "--out", str(out), "--quiet"])
    text = capsys.readouterr().out
    assert code == 1 and text.startswith("INCOMPLETE:") and "max_points" in text
    meta = json.loads((out / "response.json").read_text())
    assert meta["status"] == "incomplete" and "max_points" in meta["status_reason"]


def test_no_periodic_solution_exit_1(tmp_path, capsys):
    """Item 10: no damping, linear, at resonance: no solve converges (exit 1, not 2)."""
    code = main(["frf", "--zeta", "0", "--alpha", "1", "--Fp", "0.03", "--omega-start", "1.0",
                 "--omega-end", "1.2", "--out", str(tmp_path / "o"), "--quiet"])
    _one_line(capsys, code, 1, "not converged")


@pytest.mark.parametrize("argv, text", [
    (["point", "--harmonics", "500", "--samples", "16384"], "need about"),
    (["point", "--samples", "100000000000000000000"], "need about"),
    (["point", "--Fm", "1e308"], "Fm"),
    (["point", "--Fp", "1e308"], "Fp"),
    (["point", "--omega", "1e308"], "omega"),
    (["point", "--zeta", "1e308"], "zeta"),
    (["point", "--zeta", "-inf"], "zeta"),
    (["point", "--set", "b=0"], "b"),
    (["simulate", "--omega", "1e-6"], "omega"),
    (["frf", "--omega-end", "1e308"], "omega"),
    (["frf", "--max-step", "1e-9"], "max-step"),
    (["validate", "--points", "0", "."], "--points"),
])
def test_bad_numbers_at_the_door(argv, text, capsys, tmp_path, monkeypatch):
    """Items 5, 6, 9, 14: one line, exit 2, the parameter named as the user wrote it."""
    monkeypatch.chdir(tmp_path)
    line = _one_line(capsys, main(argv + (["--out", "o"] if argv[0] == "frf" else [])), 2,
                     text)
    for internal in ("b_plus", "min_step", "per_branch", " C "):
        assert internal not in line, line


def test_hill_refused_with_an_estimate_on_a_200_inertia_chain():
    """Item 4: a 200-inertia chain's Hill problem is refused before anything is built, with
    the size and the estimated time per point."""
    n = 200
    conns = [ClearanceSpring(0, 1, 1.0, Clearance.symmetric(0.25, 0.1)),
             ClearanceSpring(100, 101, 1.0, Clearance.symmetric(0.25, 0.1))]
    conns += [Spring(i, i + 1, 1.0) for i in range(n - 1) if i not in (0, 100)]
    conns += [Damper(i, i + 1, 0.05) for i in range(n - 1)]
    chain = TorsionalChain(inertias=(1.0,) * n, connections=tuple(conns),
                           torques=(Torque(0, Excitation.single(0.05, 0.01)),
                                    Torque(n - 1, Excitation(-0.05))))
    with pytest.raises(InputError, match="eigenproblem at every point"):
        frequency_response(chain, 0.3, 1.2)


@pytest.mark.parametrize("call, text", [
    (lambda: frequency_response("case2", 0.2, 1.6), "model"),
    (lambda: frequency_response(cases.case2(), 0.2, 1.6, settings={}), "settings"),
    (lambda: frequency_response(cases.case2(), 0.2, 1.6, settings=4), "settings"),
    (lambda: FRFOptions(point=None), "point"),
    (lambda: FRFOptions(stability="no"), "stability"),
    (lambda: FRFOptions(continuation=ContinuationOptions(), branch_switching=1), "branch"),
    (lambda: SdofModel(I="1", C=0.05, K=1.0, clearance=Clearance.symmetric(0.25, 0.1)), "I"),
    (lambda: Excitation(0.05, [1, 2]), "harmonics"),
])
def test_python_api_types_checked_at_the_door(call, text):
    """Item 12: wrong types raise InputError naming the argument, not AttributeError deep
    inside; numpy scalars are numbers."""
    with pytest.raises(InputError, match=text):
        call()


def test_numpy_scalars_accepted():
    assert HBSettings(np.int64(12)).harmonics == 12
    from clearance_hbm.point import solve_point

    assert solve_point(cases.case2(), np.float64(0.6), HBSettings(np.int64(4), 90)).converged
    assert solve_point(cases.case2(), np.int64(1), HBSettings(4, 90)).converged


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    from clearance_hbm.results_io import save_response

    d = tmp_path_factory.mktemp("saved")
    r = frequency_response(cases.case2(), 0.6, 0.8, HBSettings(4, 90),
                           FRFOptions(branch_switching=False))
    save_response(r, d)
    return d


@pytest.mark.parametrize("column, value, text", [
    ("c1", "nan", "column c1"), ("c1", "inf", "column c1"), ("s1", "1e300", "column s1"),
    ("omega", "-0.5", "column omega"), ("omega", "0", "column omega"),
    ("residual", "1.0", "above the tolerance"),
])
def test_load_checks_every_row(saved, tmp_path, column, value, text, capsys):
    """Item 11: a corrupted cell anywhere (the last row here, which validate's sample would
    not reach) is refused on load with its row and column; validate exits 2."""
    import csv
    import shutil

    from clearance_hbm.results_io import load_response

    d = tmp_path / "r"
    shutil.copytree(saved, d)
    rows = list(csv.reader((d / "branches.csv").open()))
    rows[-1][rows[0].index(column)] = value
    with (d / "branches.csv").open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    with pytest.raises(InputError, match=text) as info:
        load_response(d)
    assert f"row {len(rows)}" in str(info.value)
    _one_line(capsys, main(["validate", str(d), "--points", "100"]), 2, text)


@pytest.mark.parametrize("value", [float("nan"), 0.0, -1.0])
def test_load_checks_the_reference_frequency(saved, tmp_path, value):
    import shutil

    from clearance_hbm.results_io import load_response

    d = tmp_path / "r"
    shutil.copytree(saved, d)
    meta = json.loads((d / "response.json").read_text())
    meta["reference_frequency"] = value
    (d / "response.json").write_text(json.dumps(meta))
    with pytest.raises(InputError, match="reference_frequency"):
        load_response(d)


def test_open_clearance_without_preload(tmp_path, capsys):
    """Item 8: alpha 0, no mean torque (gear rattle at zero load): point and frf work."""
    flags = ["--alpha", "0", "--Fm", "0", "--Fp", "0.03", "--zeta", "0.025", "--b", "0.1745"]
    assert main(["point", *flags, "--omega", "0.2"]) == 0
    assert main(["frf", *flags, "--omega-start", "0.2", "--omega-end", "0.3", "--out",
                 str(tmp_path / "o"), "--quiet", "--no-branch-switching"]) == 0
    capsys.readouterr()


@pytest.mark.parametrize("text, name", [
    ('model = "sdof"\nharmonic = 5\n', "harmonic"),
    ('model = "chain"\ninertias = [1.0, 1.0]\nclearance = 5\n', "clearance"),
    ('model = "chain"\ninertias = [1.0, 1.0]\nclearance = [1, 2]\n', "clearance"),
    ('model = "chain"\ninertias = [1.0, 1.0]\ninertia_names = 5\n', "inertia_names"),
    ('model = "chain"\ninertias = [1.0, 1.0]\ninertia_names = "ab"\n', "inertia_names"),
])
def test_toml_types_checked(text, name, tmp_path, capsys):
    """Item 9 and 14: one line, exit 2, the key named (no letters of a string as names)."""
    f = tmp_path / "m.toml"
    f.write_text(text)
    _one_line(capsys, main(["point", str(f)]), 2, name)


def test_messages_name_elements_as_their_parameters(tmp_path, capsys):
    """Item 14: an unnamed element is called by the default name its parameters get."""
    f = tmp_path / "m.toml"
    f.write_text('model = "chain"\ninertias = [1.0, 1.0]\n[[spring]]\nbetween = [0, 1]\n'
                 'k = -1.0\n')
    line = _one_line(capsys, main(["point", str(f)]), 2, "k must be > 0")
    assert "spring  k" not in line


def test_no_clearance_no_nonsmooth_warning(recwarn):
    from formulation.chain import Spring
    from formulation.residual import build_residual

    chain = TorsionalChain(inertias=(1.0, 1.0), connections=(Spring(0, 1, 1.0),),
                           torques=(Torque(0, Excitation.single(0.0, 0.1)),))
    build_residual(chain, HBSettings(4, 20))
    assert not [w for w in recwarn if "nonsmooth" in str(w.message)]


def test_dense_jacobian_refused_with_an_estimate():
    """Item 4 without stability: a 200-inertia chain at H 12 (4975 unknowns)."""
    n = 200
    conns = [ClearanceSpring(0, 1, 1.0, Clearance.symmetric(0.25, 0.1))]
    conns += [Spring(i, i + 1, 1.0) for i in range(1, n - 1)]
    chain = TorsionalChain(inertias=(1.0,) * n, connections=tuple(conns),
                           torques=(Torque(0, Excitation.single(0.05, 0.01)),))
    with pytest.raises(InputError, match="dense .* Jacobian .* s per point"):
        frequency_response(chain, 0.3, 1.2, options=FRFOptions(stability=False))


@pytest.mark.parametrize("call, text", [
    (lambda: __import__("formulation.model_io", fromlist=["x"]).model_from_dict(None), "table"),
    (lambda: __import__("clearance_hbm.results_io", fromlist=["x"]).save_response(None, "x"),
     "FrequencyResponse"),
    (lambda: __import__("clearance_hbm.validate", fromlist=["x"]).validate_response(None),
     "FrequencyResponse"),
    (lambda: __import__("clearance_hbm.point", fromlist=["x"]).solve_point(
        cases.case2(), 0.6, initial="abc"), "initial"),
    (lambda: __import__("clearance_hbm.point", fromlist=["x"]).solve_point(
        "case2", 0.6), "model"),
    (lambda: __import__("clearance_hbm.point", fromlist=["x"]).solve_point(
        cases.case2(), 0.6, options=None), "options"),
])
def test_more_api_doors(call, text):
    with pytest.raises(InputError, match=text):
        call()


def test_point_initial_file_and_broken_pipe(tmp_path):
    """Issue 15, items 5 and 6: --initial picks a solution from a file; a closed stdout
    (| head) is not an error."""
    import subprocess
    import sys

    code = "import sys; from clearance_hbm.entry import main; sys.exit(main())"
    out = subprocess.run([sys.executable, "-c", code, "point", "--case", "case2", "--omega",
                          "0.8", "--json"], capture_output=True, text=True, check=True).stdout
    (tmp_path / "p.json").write_text(out)
    again = subprocess.run([sys.executable, "-c", code, "point", "--case", "case2", "--omega",
                            "0.8", "--json", "--initial", str(tmp_path / "p.json")],
                           capture_output=True, text=True, check=True).stdout
    a, b = json.loads(out), json.loads(again)
    assert np.allclose(a["coefficients"], b["coefficients"], atol=1e-10)
    assert b["iterations"] <= 2
    head = subprocess.run(f"{sys.executable} -c '{code}' point --case case2 --json | head -1",
                          shell=True, capture_output=True, text=True)
    assert "Error" not in head.stderr and "Traceback" not in head.stderr, head.stderr
