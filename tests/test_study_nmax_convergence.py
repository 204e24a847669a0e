"""Study nmax: convergence of the primary and super-harmonic peaks with the number of harmonics."""

from __future__ import annotations

import pytest

from studies import nmax_convergence as study
from studies import runner


def test_smallest_nmax_needs_every_larger_one_to_pass() -> None:
    test = study.TOLERANCES["1e-3 rad"]
    assert study.smallest_nmax((1, 2, 4, 8), [1e-2, 5e-4, 2e-3, 0.0], 1.0, test) == 8
    assert study.smallest_nmax((1, 2, 4, 8), [1e-2, 5e-4, 2e-4, 0.0], 1.0, test) == 2


@pytest.fixture(scope="module")
def summary(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("nmax")
    return runner.run_module(study, quick=True, out=out)


def test_superharmonic_peak_needs_a_second_harmonic(summary: dict) -> None:
    n = summary["numbers"]
    assert 1 not in n["fig14_peak2_present"] and 2 in n["fig14_peak2_present"]


def test_error_against_simulation_falls_with_nmax(summary: dict) -> None:
    n = summary["numbers"]
    keys = [k for k in n if k.startswith("fig14_sim_error_")]
    assert len(keys) >= 2  # primary and Omega_P/2 peaks, both checked by simulation
    for k in keys:
        e = n[k]
        assert e["1"] > e["2"] > e["4"]
    primary = n["fig14_sim_error_primary"]
    assert primary["4"] < 1e-3 < primary["1"]


@pytest.mark.slow
def test_full_convergence(tmp_path) -> None:
    s = runner.run_module(study, quick=False, out=tmp_path)
    n = s["numbers"]
    for tag in ("case2", "fig14"):
        need = n[f"{tag}_primary_nmax_needed_1e-3rad"]
        assert need is not None and need <= 12
    sims = [v for k, v in n.items() if k.startswith("fig14_sim_error_")]
    assert sims and all(e["24"] < 1e-3 for e in sims)
