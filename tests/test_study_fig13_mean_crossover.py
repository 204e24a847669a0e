"""Fig. 13 study: mean-point crossovers G, the primary peak and the sub-harmonic criterion."""

import pytest

from studies import fig13_mean_crossover as study
from studies import runner


def _run(tmp_path, quick: bool) -> dict:
    return runner.run_module(study, quick=quick, out=tmp_path)


def _check(n: dict, sim_tol: float) -> None:
    # alpha 0.25: delta_m never leaves the first stage (G at infinity, saved as "inf")
    assert n["alpha0.25_crossings"] == []
    assert n["alpha0.25_G"] == "inf"
    # alpha 0.15: one crossover of +b, near the paper's G = 1.2
    assert 1.05 < n["alpha0.15_G"] < 1.25
    for a in ("0.25", "0.15", "0"):
        assert 0.85 < n[f"alpha{a}_Omega_P1"] < 1.0
    # sub-harmonic (period-2) branches above the primary peak for alpha 0.25 and 0.15 only
    assert [n[f"alpha{a}_found"] for a in ("0.25", "0.15", "0")] == [True, True, False]
    assert 1.1 < n["alpha0.25_pd_window_lo"] < 1.2 and 1.7 < n["alpha0.25_pd_window_hi"] < 1.9
    # the criterion, evaluated with the measured G and Omega_P1
    assert n["alpha0.15_predicted"] is (n["alpha0.15_l"] >= n["alpha0.15_Omega_P1"])
    assert n["criterion_agrees"] == [n[f"alpha{a}_predicted"] == n[f"alpha{a}_found"]
                                     for a in ("0.25", "0.15", "0")]
    # simulation from the HBM orbits settles on them
    assert n["simulation_checks"] >= 3
    assert n["simulation_checks_same_period"] == n["simulation_checks"]
    assert n["simulation_max_error"] < sim_tol


def test_quick(tmp_path):
    s = _run(tmp_path, True)
    _check(s["numbers"], 2e-3)
    assert (tmp_path / "fig13_criterion.csv").exists()


@pytest.mark.slow
def test_full(tmp_path):
    n = _run(tmp_path, False)["numbers"]
    _check(n, 1e-3)
    assert n["simulation_checks"] >= 4
