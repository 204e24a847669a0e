"""Fig. 8 study: the period doubling and the period-2 branch (quick), the whole curve (slow),
checked against time simulation and the linear closed form against simulation of alpha = 1."""

import math

import numpy as np
import pytest

from formulation import cases
from studies import fig8_linear_nonlinear as study
from studies import runner


def _run(tmp_path, quick):
    return runner.run_module(study, quick=quick, out=tmp_path)


def test_linear_rms_closed_form_at_resonance_and_statics():
    model = cases.case2(0.25)
    # at w = w_r the stiffness and inertia cancel: amplitude T_p / (C w)
    assert study.linear_rms(model, np.array(1.0)) == pytest.approx(0.03 / (0.05 * math.sqrt(2)))
    # quasi-static limit: amplitude T_p / K
    assert study.linear_rms(model, np.array(1e-6)) == pytest.approx(0.03 / math.sqrt(2), rel=1e-9)


def test_fig8_quick(tmp_path):
    s = _run(tmp_path, quick=True)
    n = s["numbers"]
    (pd,) = n["period_doublings"]
    assert 1.2 < pd < 1.3
    (branch,) = n["period2_branches"]
    assert abs(branch["from"] - pd) < 0.01 and branch["to"] == pytest.approx(1.6)
    assert 1.3 < n["subharmonic_peak_Omega"] < 1.5
    # the period-2 peak is periodic in simulation too, and agrees with it
    assert n["check_periods_match"]
    assert n["check_max_error"] < 1e-3
    assert n["linear_closed_form_error"] < 1e-6
    assert (tmp_path / "fig8.png").stat().st_size > 10_000


@pytest.mark.slow
def test_fig8_full(tmp_path):
    s = _run(tmp_path, quick=False)
    n = s["numbers"]
    assert 0.7 < n["fundamental_peak_Omega"] < 1.0
    assert n["fundamental_peak_rms"] > study.linear_rms(cases.case2(0.25), np.array(0.9))
    assert len(n["superharmonic_peaks"]) >= 1
    assert all(o < 0.4 for o, _ in n["superharmonic_peaks"])
    assert len(n["period_doublings"]) >= 2
    assert any(b["rejoins_parent"] for b in n["period2_branches"])
    assert n["share_nonlinear_above_linear_below_0.9"] > 0.9
    assert n["check_periods_match"] and len(n["check_Omegas"]) >= 3
    assert n["check_max_error"] < 1e-3
