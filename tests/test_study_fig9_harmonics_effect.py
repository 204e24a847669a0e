"""Fig. 9 study: n_max 1 vs 12 in the super-harmonic regime, and HBM vs simulation sweeps,
including the period-2 points inside the period-doubling interval ("C")."""

import numpy as np
import pytest

from formulation import cases
from studies import fig9_harmonics_effect as study
from studies import runner
from studies.sweeps import hbm_curve


def _run(tmp_path, quick):
    return runner.run_module(study, quick=quick, out=tmp_path)


def test_db_difference_of_identical_curves_is_zero():
    curve = hbm_curve(cases.case2(0.25), 0.45, 0.5, harmonics=1, stability=False)
    Om, db = study.db_difference(curve, curve, "rms")
    assert Om.size > 3 and np.max(np.abs(db)) < 1e-9


def test_fig9_quick(tmp_path):
    n = _run(tmp_path, quick=True)["numbers"]
    # n_max = 12 sees a super-harmonic peak that n_max = 1 misses by several dB
    assert n["db_rms_largest"] > 3.0
    assert 0.33 < n["db_rms_largest_Omega"] < 0.37
    assert n["db_p2p_largest"] > n["db_rms_largest"] - 1.0
    # two period doublings bound the interval where the tau_p solution is unstable
    pd = n["period_doublings_nmax12"]
    assert len(pd) == 2 and 0.38 < pd[0] < pd[1] < 0.48
    # simulation agrees with the HBM solved at its frequency and period
    assert n["max_error_period1"] < 1e-3
    assert n["max_error_longer_periods"] < 1e-3
    odd = n["sweep_points_not_period1"]
    assert odd and all(p == 2 for _, _, p in odd)
    consistent, total = n["not_period1_where_hbm_unstable"]
    assert consistent == total == len(odd)
    # ... and there it is far from the (unstable) tau_p HBM solution
    assert n["mismatch_C"] > 1e-2 and n["mismatch_D"] is None


@pytest.mark.slow
def test_fig9_full(tmp_path):
    n = _run(tmp_path, quick=False)["numbers"]
    assert n["db_rms_largest"] > 3.0 and n["db_rms_largest_Omega"] < 0.5
    assert n["max_error_period1"] < 1e-3
    assert n["max_error_longer_periods"] < 1e-3
    consistent, total = n["not_period1_where_hbm_unstable"]
    assert total >= 2 and consistent == total
    assert n["mismatch_C"] > 1e-2 and n["mismatch_D"] > 1e-2
    assert len(n["period2_branches"]) >= 2
