"""Fig. 10 study: HBM vs simulation time histories at "C" (Omega 0.44) and "D" (Omega 1.41)."""

import numpy as np
import pytest

from studies import fig10_time_histories as study_module
from studies import runner


def _run(tmp_path, quick=True):
    return runner.run_module(study_module, quick=quick, out=tmp_path)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("fig10"))


def test_period_one_hbm_is_unstable_by_a_period_doubling_at_both_points(quick):
    n = quick["numbers"]
    for tag in ("C", "D"):
        assert n[f"{tag}_hbm1_stable"] is False
        mu = np.array(n[f"{tag}_hbm1_multipliers"])
        assert mu.min() < -1.0  # a real multiplier beyond -1: the period-doubling kind
        # Hill's multipliers of the truncated series against the time-domain monodromy
        assert n[f"{tag}_hill_vs_shooting_multiplier"] < 1e-3
        assert np.allclose(sorted(mu), sorted(n[f"{tag}_shooting_multipliers"]), atol=1e-3)
        assert n[f"{tag}_hbm1_vs_shooting_max"] < 1e-4


def test_subharmonic_point_D_matches_simulation(quick):
    n = quick["numbers"]
    assert n["D_sim_period_from_rest"] == 2
    assert n["D_sim_period_from_hbm"] == 2
    for k in ("max", "min", "mean"):
        assert n[f"D_error_{k}"] < 1e-5
    assert n["D_error_time_history"] < 1e-5
    # the period-1 HBM is a different (unstable) orbit, far from the simulated one
    assert n["D_hbm1_vs_sim_time_history"] > 0.05
    assert max(n["D_hbm2_multipliers_abs"]) < 1.0
    assert np.allclose(n["D_hbm2_multipliers_abs"], n["D_sim_multipliers_abs"], atol=1e-3)


def test_point_C_simulation_and_period_q_hbm(quick):
    n = quick["numbers"]
    q = n["C_sim_period_from_rest"]
    assert q in range(0, 9)
    if q >= 2:
        assert n[f"C_hbm{q}_multipliers_abs"] is not None
        assert n["C_error_time_history"] < 1e-4
        assert n["C_error_max"] < 5e-5
    pds = n["C_period_doublings_Omega"]
    assert any(0.40 < v < 0.42 for v in pds) and any(0.45 < v < 0.47 for v in pds)
    assert any("inferred" in note for note in quick["notes"])


@pytest.mark.slow
def test_full_version(tmp_path):
    s = _run(tmp_path, quick=False)
    n = s["numbers"]
    assert n["C_scan_points"] == 66
    assert 2 in n["C_scan_periods_found"]
    assert n["D_error_time_history"] < 1e-5
