"""The studies' shared machinery (registry, runner, command line, sweeps) and the Figs. 6-7
study; each other study has its own test file."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import studies
from clearance_hbm.cli import main as cli_main
from formulation import cases
from formulation.models import SdofModel
from studies import fig6_7_backlash, runner
from studies.curves import curve_gap
from studies.sweeps import concat, hbm_at_sweep, hbm_curve, samples_for, simulation_sweep


def quick(module, tmp_path):
    return runner.run_module(module, quick=True, out=tmp_path)


# -- registry and command line ---------------------------------------------------------------
@pytest.mark.parametrize("name", list(studies.STUDIES))
def test_every_registered_study_is_a_complete_module(name):
    m = studies.load(name)
    assert m.NAME == name
    assert m.TITLE and m.__doc__ and callable(m.run) and callable(m.main)


def test_unknown_study_is_one_line_error_exit_2(capsys):
    assert cli_main(["study", "fig99"]) == 2
    err = capsys.readouterr().err
    assert "unknown study 'fig99'" in err and "fig8" in err and "Traceback" not in err


def test_study_list_names_every_study(capsys):
    assert cli_main(["study", "list"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in studies.STUDIES)


def test_study_help_exits_0(capsys):
    assert fig6_7_backlash.main(["--help"]) == 0
    assert "--quick" in capsys.readouterr().out


# -- runner --------------------------------------------------------------------------------
def test_runner_writes_csv_and_summary_nan_as_empty_inf_as_inf(tmp_path):
    def run(study):
        study.report("x", np.float64(1.5))
        study.report("bad", float("nan"))
        study.report("v", np.array([1, 2]))
        study.report("G", float("inf"))
        study.write_csv("t.csv", {"a": [1.0, float("inf"), float("nan")], "b": ["u", "v", "w"]})
        study.note("a note")

    s = runner.run_study(run, "t", "T", runner.StudyOptions(out=tmp_path, quiet=True))
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk == s
    assert s["numbers"] == {"x": 1.5, "bad": None, "v": [1, 2], "G": "inf"}
    assert s["notes"] == ["a note"]
    assert (tmp_path / "t.csv").read_text().splitlines() == ["a,b", "1.0,u", "inf,v", ",w"]


def test_runner_refuses_ragged_columns(tmp_path):
    study = runner.Study("t", "T", runner.StudyOptions(out=tmp_path, quiet=True))
    with pytest.raises(ValueError, match="unequal length"):
        study.write_csv("t.csv", {"a": [1, 2], "b": [1]})


def test_concat_pads_missing_columns():
    t = concat({"a": [1], "b": [2]}, {"a": [3], "c": [4]})
    assert t == {"a": [1, 3], "b": [2, None], "c": [None, 4]}


def test_samples_for_harmonics():
    assert samples_for(12) == 256 and samples_for(24) == 512 and samples_for(1) == 64
    assert all(samples_for(h) >= 10 * (2 * h + 1) for h in range(1, 40))


# -- sweeps against the exact linear solution --------------------------------------------------
def test_sweep_of_linear_model_is_the_closed_form():
    """alpha = 1: delta = F_m + F_p |G| sin(...), |G| = 1 / |1 - W^2 + 2 i zeta W|."""
    zeta, Fm, Fp = 0.05, 0.1, 0.02
    model = SdofModel.normalised(zeta=zeta, alpha=1.0, b=0.1, Fm=Fm, Fp=Fp)
    W = np.array([0.5, 0.9, 1.3])
    sweep = simulation_sweep(model, W, "NSU")
    amp = Fp / np.abs(1 - W ** 2 + 2j * zeta * W)
    assert np.all(sweep.period == 1)
    np.testing.assert_allclose(sweep["max"], Fm + amp, atol=1e-8)
    np.testing.assert_allclose(sweep["min"], Fm - amp, atol=1e-8)
    np.testing.assert_allclose(sweep["rms"], amp / math.sqrt(2), atol=1e-8)
    ref = hbm_at_sweep(model, sweep, 4)
    np.testing.assert_allclose(ref["max"], Fm + amp, atol=1e-9)


def test_curve_gap_measures_distance_to_the_linear_curve():
    zeta, Fm, Fp = 0.05, 0.1, 0.02
    model = SdofModel.normalised(zeta=zeta, alpha=1.0, b=0.1, Fm=Fm, Fp=Fp)
    curve = hbm_curve(model, 0.5, 1.5, harmonics=2, stability=False, switching=False)
    W = 1.0
    exact = Fm + Fp / abs(1 - W ** 2 + 2j * zeta * W)
    assert curve_gap(curve, W, exact) < 1e-3 * exact
    assert abs(curve_gap(curve, W, exact + 0.05) - 0.05) < 1e-3
    assert curve_gap(curve, 2.0, exact) == math.inf


def test_sweep_refuses_bad_frequencies():
    from formulation.errors import InputError

    with pytest.raises(InputError):
        simulation_sweep(cases.case1(), [0.5, -1.0], "NSU")


# -- Figs. 6 and 7 -----------------------------------------------------------------------------
def test_fig6_7_quick(tmp_path):
    s = quick(fig6_7_backlash, tmp_path)
    n = s["numbers"]
    # HBM n_max = 12 against simulation at every sweep point (independent check)
    assert n["case1_max_error_hbm12_vs_simulation"] < 1e-4
    assert n["case2_max_error_hbm12_vs_simulation"] < 1e-4
    # Case 1 single-sided and softening below 1; Case 2 double-sided, hardened peak near 0.83
    assert not n["case1_double_sided_nmax12"] and 0.85 < n["case1_peak_Omega_nmax12"] < 1.0
    assert n["case2_double_sided_nmax12"] and 0.78 < n["case2_peak_Omega_nmax12"] < 0.88
    # every simulated point lies on the drawn curve (no branch missed by the continuation)
    assert n["case1_max_gap_simulation_to_curve"] < 2e-3
    assert n["case2_max_gap_simulation_to_curve"] < 2e-3
    assert s["parameters"]["Case 1"]["inferred"] and s["parameters"]["Case 2"]["inferred"]
    for f in ("case1.png", "case2.png", "case1_hbm.csv", "case2_simulation.csv"):
        assert (tmp_path / f).stat().st_size > 0


@pytest.mark.slow
def test_fig6_7_full(tmp_path):
    s = runner.run_module(fig6_7_backlash, out=tmp_path)
    n = s["numbers"]
    assert n["case1_max_error_hbm12_vs_simulation"] < 1e-3
    assert n["case2_max_error_hbm12_vs_simulation"] < 1e-3


def test_quiet_study_prints_nothing(tmp_path, capsys):
    from studies import fig13_mean_crossover

    assert cli_main(["study", "fig13", "--quick", "--quiet", "--out", str(tmp_path)]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""
    assert json.loads((tmp_path / "summary.json").read_text())["study"] == \
        fig13_mean_crossover.NAME


def test_unwritable_output_folder_is_one_line_error(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert cli_main(["study", "fig8", "--quick", "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err
    assert "cannot create the output folder" in err and "Traceback" not in err


def test_extreme_of_the_linear_curve_is_its_resonance_peak():
    from studies.curves import extreme

    zeta, Fm, Fp = 0.05, 0.1, 0.02
    model = SdofModel.normalised(zeta=zeta, alpha=1.0, b=0.1, Fm=Fm, Fp=Fp)
    curve = hbm_curve(model, 0.5, 1.5, harmonics=2, stability=False, switching=False)
    Om, top = extreme(curve, "max")
    _, bottom = extreme(curve, "min", lowest=True)
    peak = Fp / (2 * zeta * math.sqrt(1 - zeta ** 2))
    assert abs(Om - math.sqrt(1 - 2 * zeta ** 2)) < 0.02
    assert abs(top - (Fm + peak)) < 1e-3 * peak and abs(bottom - (Fm - peak)) < 1e-3 * peak
    assert extreme(curve, "max", q=2) == (pytest.approx(math.nan, nan_ok=True), -math.inf)


def test_values_at_reads_stability_on_omegas_side_of_a_located_doubling():
    """Halfway between Case 2's doubling near Omega 0.463 and the middle of the segment it
    was located on, the stability that values_at reads is shooting's there (the nearer end of
    the segment lies on the doubling's other side)."""
    from clearance_hbm.branch import PERIOD_DOUBLING
    from clearance_hbm.point import solve_point
    from formulation.residual import HBSettings
    from simulation.shooting import shoot
    from studies.curves import values_at

    model = cases.case2(0.25)
    curve = hbm_curve(model, 0.44, 0.48, harmonics=12, switching=False)
    b, w = curve.branches[0], curve.reference_frequency
    pd = next(s for s in b.special if s.kind == PERIOD_DOUBLING)
    x0, x1, at = b.omega[pd.index] / w, b.omega[pd.index + 1] / w, pd.omega / w
    Om = 0.5 * (at + 0.5 * (x0 + x1))
    (value, flag), = values_at(curve, Om, "max")
    near = pd.index if abs(Om - x0) < abs(Om - x1) else pd.index + 1
    assert (Om - at) * (b.omega[near] / w - at) < 0  # the nearer end is across the doubling
    sol = solve_point(model, Om * w, HBSettings(12, 256), initial=b.points[near].coefficients)
    shot = shoot(model, Om * w, sol.state(0.0), 1)
    assert sol.converged and shot.converged and abs(shot.max_multiplier - 1.0) > 1e-3
    assert flag == int(shot.stable)
