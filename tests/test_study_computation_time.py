"""Computation-time study: both methods timed in one run, and the ratio is made of those times.
No performance figure is asserted (the machine is shared)."""

import pytest

from studies import computation_time as study
from studies import runner


def _run(tmp_path, quick):
    return runner.run_module(study, quick=quick, out=tmp_path)


def _consistent(n):
    assert n["hbm_full_s"] > 0 and n["hbm_period1_s"] > 0
    assert n["nsu_s"] > 0 and n["nsd_s"] > 0
    assert n["ns_s"] == pytest.approx(n["nsu_s"] + n["nsd_s"])
    assert n["ratio_ns_over_hbm"] == pytest.approx(n["ns_s"] / n["hbm_full_s"])
    assert n["hbm_s_per_point"] == pytest.approx(n["hbm_full_s"] / n["hbm_full_points"])
    frequencies = n["sweep_grid"]["frequencies"]
    assert n["ns_s_per_frequency"] == pytest.approx(n["ns_s"] / (2 * frequencies))
    assert n["hbm_full_points"] >= n["hbm_period1_points"] > 0
    assert n["paper_ratio"] == pytest.approx(3460 / 350)


def test_timing_quick(tmp_path):
    n = _run(tmp_path, quick=True)["numbers"]
    _consistent(n)
    assert n["sweep_grid"]["frequencies"] == 2
    assert n["ns_periods_integrated"] >= 2


@pytest.mark.slow
def test_timing_full(tmp_path):
    n = _run(tmp_path, quick=False)["numbers"]
    _consistent(n)
    assert n["sweep_grid"]["step"] == pytest.approx(0.01)
    # the full run reaches the period-2 branches, and the sweeps find period-2 motion
    assert any(q == 2 for q, _ in n["hbm_full_branches"])
    assert 2 in n["sweep_periods_found"]["NSU"]
