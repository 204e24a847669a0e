"""Study fig14-15 (Figs. 14-15, Table 4): crossover frequency H and super-harmonic peaks."""

from __future__ import annotations

import math

import pytest

from studies import fig14_15_crossover_h as study
from studies import runner


def test_h_formula_against_exact_cases() -> None:
    # undamped, the one-regime H is Eq. (29) with f = the mean point's stage stiffness
    Fm, Fp, alpha, b = 0.06, 0.01, 0.25, 0.1745
    d = Fm - alpha * b
    assert study.h_one_regime(Fm, Fp, alpha, b, 0.0, 2) == pytest.approx(math.sqrt(1 - Fp / d))
    d1 = b - 0.0035 / alpha
    assert study.h_one_regime(0.0035, 0.04, alpha, b, 0.0, 1) == pytest.approx(
        math.sqrt(alpha - 0.04 / d1))
    # Fig. 14 as stated: the mean point is nearer to b than F_p/K, so no crossover exists
    assert math.isnan(study.h_one_regime(0.05, 0.01, alpha, b, 0.025, 2))
    assert math.isnan(study.h_literal(0.05, 0.01, alpha, b, 2))
    for H in study.TABLE4_H:
        assert study.h_one_regime(study.fm_for_h(H), Fp, alpha, b, 0.025, 2) == pytest.approx(H)


@pytest.fixture(scope="module")
def summary(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("fig14_15")
    return runner.run_module(study, quick=True, out=out)


def test_hbm1_crossover_matches_the_one_regime_formula(summary: dict) -> None:
    n = summary["numbers"]
    for H in study.TABLE4_H:
        # below H the n_max = 1 orbit is linear, so root finding must land on the formula
        assert n[f"row{H}_H_hbm1"] == pytest.approx(H, abs=1e-6)
    assert n["fig14_stated_H_hbm1"] is None  # NaN: impacts at every frequency
    assert n["fig15_H_hbm1"] == pytest.approx(n["fig15_H_one_regime"], abs=1e-6)
    assert n["fig15_H_literal"] > 0.5  # the printed reading puts H above Omega_P = 0.5


def test_superharmonic_peak_appears_only_below_h(summary: dict) -> None:
    n = summary["numbers"]
    # H = 0.36 < 0.5: a softened Omega_P/2 peak (the paper: 0.51 down to 0.40)
    assert n["row0.36_peak2"] is not None and 0.38 < n["row0.36_peak2"] < 0.5
    assert n["row0.36_peak3"] is None
    # H = 0.56 > 0.5: the orbit is linear at Omega_P/2, no peak
    assert n["row0.56_peak2"] is None
    assert n["table4_prediction_agrees"] == "6/6"


def test_superharmonic_peak_against_simulation(summary: dict) -> None:
    n = summary["numbers"]
    assert n["simulation_checked"] >= 1
    assert n["simulation_max_error"] < 1e-3


@pytest.mark.slow
def test_full_table4(tmp_path) -> None:
    s = runner.run_module(study, quick=False, out=tmp_path)
    n = s["numbers"]
    assert n["row0.21_peak4"] is not None and n["row0.23_peak4"] is None
    assert n["table4_paper_agrees"] == "12/12"
    assert n["fig15_peak2"] is not None and 0.25 < n["fig15_peak2"] < 0.34  # stiffening
    assert n["simulation_max_error"] < 1e-3
