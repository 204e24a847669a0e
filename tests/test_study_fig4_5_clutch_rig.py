"""The clutch-rig study (Figs. 4-5): NS, 3-dof HBM and sdof HBM of theta3'' side by side."""

from __future__ import annotations

import math

import pytest

from studies import fig4_5_clutch_rig as study_module
from studies import runner

I1, I2, I3 = 3.43e-3, 1.37e-4, 2.0e-3


def _run(tmp_path, quick: bool) -> dict:
    summary = runner.run_module(study_module, quick=quick, out=tmp_path)
    return summary["numbers"]


@pytest.fixture(scope="module")
def quick(tmp_path_factory) -> dict:
    return _run(tmp_path_factory.mktemp("fig4_5"), quick=True)


def test_three_methods_agree_with_simulation_and_exact_linear(quick):
    # at Table 1's values the clutch stays in its first stage: linear, so NS, the 3-dof HBM and
    # the exact complex-amplitude solution must coincide to integration accuracy
    assert quick["clutch_stays_in_first_stage"] is True
    assert quick["delta_max"] < quick["b"] and quick["delta_min"] > -quick["b"]
    assert abs(quick["rel_diff_hbm_full_vs_ns"]) < 1e-6
    assert abs(quick["rel_diff_ns_vs_exact"]) < 1e-6
    assert quick["max_waveform_diff_hbm_full_vs_ns"] < 1e-6
    # the two routes to theta3'' (I3 balance; rigid body + S r'') agree on the simulated orbit
    assert quick["max_route_diff_ns"] < 1e-6
    # lumping I2 + I3 behind the spline costs a little, not nothing
    assert 1e-5 < abs(quick["rel_diff_sdof_vs_ns"]) < 1e-2
    assert quick["higher_harmonic_share"] < 1e-8
    assert abs(quick["rel_diff_full_H"]) < 1e-8


def test_natural_frequencies_and_table1_reading(quick):
    i_red = I1 * (I2 + I3) / (I1 + I2 + I3)
    f1, f2 = quick["f_sdof_hz"]
    assert f1 == pytest.approx(math.sqrt(250.0 / i_red) / (2 * math.pi), rel=1e-9)
    assert f2 == pytest.approx(math.sqrt(1500.0 / i_red) / (2 * math.pi), rel=1e-9)
    # the 3-dof chain's lowest mode lies just below the reduced model's (spline compliance)
    assert 0.98 * f1 < quick["f_3dof_first_stage_hz"][0] < f1
    assert 0.95 * f2 < quick["f_3dof_second_stage_hz"][0] < f2
    assert quick["Omega_ours"] == pytest.approx(15.0 / quick["f_3dof_second_stage_hz"][0])
    assert quick["Omega_paper"] == pytest.approx(15.0 / 45.8)
    # no reading of Table 1 tried gives 45.8 Hz within 5 %
    assert abs(quick["closest_reading_hz"] / 45.8 - 1.0) > 0.05


def test_transition_threshold_consistent_with_linear_response(quick):
    # linear first stage: delta = mean + A sin(...), so max reaches b at T_p (b - mean) / A
    mean = 0.5 * (quick["delta_max"] + quick["delta_min"])  # exact for a pure sinusoid
    amp = 0.5 * (quick["delta_max"] - quick["delta_min"])
    assert quick["Tp_to_reach_transition"] == pytest.approx(1.1 * (quick["b"] - mean) / amp,
                                                            rel=1e-6)
    # off resonance, the assumed damping hardly matters
    assert quick["zeta_spread"] < 1e-3


@pytest.mark.slow
def test_full_version(tmp_path):
    full = _run(tmp_path, quick=False)
    assert abs(full["rel_diff_hbm_full_vs_ns"]) < 1e-6
    assert all(abs(n / h - 1.0) < 1e-6 for n, h in zip(full["p2p_ns_by_zeta"],
                                                      full["p2p_hbm_3dof_by_zeta"]))
    # supplementary case across the transitions: the clutch does leave its first stage, and
    # the HBM with many harmonics approaches the simulation
    lo, hi = full["beyond_delta_range"]
    assert hi > full["b"]
    assert abs(full["beyond_rel_diff_full_nmax48"]) < 0.01
    assert abs(full["beyond_rel_diff_sdof_nmax48"]) < 0.02
    assert abs(full["beyond_rel_diff_full_nmax12"]) < 0.1
    # the 3-dof HBM's deficit is what truncating the simulated signal to n_max harmonics gives
    for H in (12, 48):
        assert full[f"beyond_rel_diff_full_nmax{H}"] == pytest.approx(
            full[f"beyond_ns_truncated_nmax{H}"], abs=2e-3)
    assert abs(full["beyond_ns_truncated_nmax160"]) < 1e-3
