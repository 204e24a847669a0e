"""Fig. 12 study: the HBM's period doublings and period-2 branch in region E against simulation."""

import pytest

from studies import fig12_unstable_parts as study
from studies import runner


def _run(tmp_path, quick: bool) -> dict:
    return runner.run_module(study, quick=quick, out=tmp_path)


def test_quick_region_e(tmp_path):
    s = _run(tmp_path, True)
    n = s["numbers"]
    # the period-1 branch loses stability to period 2 at two period doublings above Omega 1
    pds = n["period_doublings_period1"]
    assert len(pds) == 2
    assert 1.10 < pds[0] < 1.13 and 1.72 < pds[1] < 1.75
    folds = [p["Omega"] for p in n["special_points"] if p["kind"] == "fold" and p["q"] == 2]
    assert len(folds) == 2 and all(1.3 < f < 1.4 for f in folds)
    # every simulated point in the window is a period-2 orbit, matched by the period-2 HBM
    assert len(n["period2_points"]) == 3
    assert n["max_error_period2"] < 1e-4
    assert n["max_error_region_E"] < 1e-4
    # the unstable period-1 stretch between the doublings is never reached by a simulation
    assert n["unstable_parts_reached"] == 0
    lo, hi = n["unstable_Omega_not_reached"][0]
    assert lo == pytest.approx(pds[0], abs=1e-3) and hi == pytest.approx(pds[1], abs=1e-3)
    assert (tmp_path / "fig12.png").exists()


@pytest.mark.slow
def test_full(tmp_path):
    n = _run(tmp_path, False)["numbers"]
    assert n["max_error_period1"] < 1e-3
    assert n["max_error_period2"] < 1e-3
    assert n["unstable_parts_reached"] == 0
    assert any(1.0 < lo and hi < 1.8 for lo, hi in n["unstable_Omega_not_reached"])
    assert 1.3 < n["subharmonic_peak_Omega"] < 1.4
