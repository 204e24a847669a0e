"""Fig. 11 study: relative amplitudes (dB) of harmonics 2-4, Cases 1 and 2."""

import numpy as np
import pytest

from studies import fig11_harmonic_db as study_module
from studies import runner


def _run(tmp_path, quick=True):
    return runner.run_module(study_module, quick=quick, out=tmp_path)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("fig11"))


def test_db_against_simulated_fourier_analysis(quick):
    n = quick["numbers"]
    # Case 2 at 0.7 and Case 1 at 0.98 impact (harmonics well above the floor): HBM n_max = 12
    # and the Fourier analysis of the simulated steady state agree to a small fraction of a dB
    assert n["case2_sim_check_points"] == 1
    assert n["case2_sim_check_max_dB_error"] < 0.05
    assert n["case1_sim_check_points"] == 1
    assert n["case1_sim_check_max_dB_error"] < 0.05


def test_primary_regime_first_three_harmonics_dominate_in_case2(quick):
    n = quick["numbers"]
    assert n["case2_primary_first3_energy_min"] > 0.99
    assert n["case2_primary_max_dB_above3"] < n["case2_primary_max_dB3"]
    assert -40.0 < n["case2_primary_max_dB2"] < 0.0


def test_more_harmonics_converge_delta_max(quick):
    n = quick["numbers"]
    for tag in ("case1", "case2"):
        e = [n[f"{tag}_primary_delta_max_error_nmax{k}"] for k in (2, 3, 4)]
        assert e[2] < e[0]  # n_max = 4 is closer to n_max = 12 than n_max = 2
        assert e[0] > 1e-5  # two harmonics are visibly not enough
    # Case 1 (inferred, F_p 0.0035) is linear until it reaches the upper transition near
    # resonance: no higher harmonics below Omega 0.9
    assert 0.9 < n["case1_lowest_Omega_with_harmonics"] < 1.0


def test_db_floor_clips_noise():
    d = study_module.db(np.array([1e-30, 0.1, 1.0]), 1.0)
    assert d[0] == study_module.DB_FLOOR and np.isclose(d[1], -20.0) and d[2] == 0.0


@pytest.mark.slow
def test_full_version(tmp_path):
    n = _run(tmp_path, quick=False)["numbers"]
    assert n["case2_super_max_dB2"] > -20.0 and n["case2_super_max_dB3"] > -20.0
    assert n["case2_sim_check_max_dB_error"] < 0.5
