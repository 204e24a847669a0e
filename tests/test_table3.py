"""The Table 3 identification study (studies/table3_identification.py): its feature scores
against independent computations (simulation for impact sidedness and the "C" regime, shooting
for the stability of the orbits the features read), the sweep path against the direct path,
and the quick version end to end."""

from __future__ import annotations

import csv
import math
import warnings

import numpy as np
import pytest

from formulation.solution import HBMSolution
from simulation.shooting import shoot
from simulation.timedomain import SimulationOptions, simulate
from studies import table3_identification as t3
from studies.runner import Study, StudyOptions, run_module

INFERRED2 = t3.INFERRED["case2"]
SIM = SimulationOptions(rtol=1e-10, atol=1e-12, steady_tol=1e-9, record_samples=512)


@pytest.fixture(scope="module")
def case2_curves():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return t3.curves("case2", INFERRED2, 12)


def test_feature_windows_and_penalties():
    f = t3.FEATURE["c2_peak_Omega"]
    assert f.matched(0.80) and f.matched(0.776) and not f.matched(0.83)
    assert f.penalty(0.80) == 0.0
    assert 0.0 < f.penalty(0.83) < f.penalty(0.9) <= 4.25
    assert f.matched(math.nan) is None and f.penalty(math.nan) == 4.25 >= f.penalty(5.0)
    yes = t3.FEATURE["c2_D_regime"]
    assert yes.matched(1) and not yes.matched(0) and yes.penalty(0) == 1.0
    assert t3.FEATURE["axes_amplitudes"].matched(1.0) is None
    # a simulation feature left uncomputed is not scored; computed, it counts
    values = {"c2_C_simulation": None}
    n0 = t3.score(values, ["case2"])[1]
    values["c2_C_simulation"] = 1
    assert t3.score(values, ["case2"])[1] == n0 + 1


def test_sidedness_against_simulation(case2_curves):
    """The impact sides at the primary peak (HBM) are those of the simulated orbit there."""
    r12 = case2_curves[12]
    for variant, params in (("case1", t3.INFERRED["case1"]), ("case2", INFERRED2)):
        r = r12 if variant == "case2" else t3.curves(variant, params, 12)[12]
        peak = t3._primary(r)
        hbm_sides = t3._peak_sides(r, peak)
        model = t3.model_of(variant, params)
        # the located peak's own verdict (not the nearest recorded point's, which lay past
        # the stability change at the peak when the steps fell so: the test was skipped)
        assert peak.stable, variant
        # from the located peak's own orbit: the nearest recorded point lies at another
        # frequency, and at this one its state can lie in the small orbit's basin (it did,
        # 2.6e-4 off in Omega next to the overhang's fold)
        orbit = HBMSolution(model, r.settings, peak.omega, peak.coefficients, True, 0, 0.0)
        sim = simulate(model, peak.omega, orbit.state(0.0), 0.0, SIM)
        assert sim.period == 1
        assert t3._sides(sim.summary.max, sim.summary.min) == hbm_sides
        assert hbm_sides == {"case1": 1, "case2": 2}[variant]


def test_stability_of_the_orbits_read_by_C_and_D_against_shooting(case2_curves):
    """Hill's verdict at the branch points next to Omega 0.44 and 1.41 (period 1 and 2) is
    the shooting monodromy's."""
    r12 = case2_curves[12]
    checked = 0
    for b in r12.branches:
        if b.q > 2:
            continue
        for Omega in (t3.C_OMEGA, t3.D_OMEGA):
            for i, j in t3._crossings(b, Omega):
                for k in (i, j):
                    mu_h = np.max(np.abs(b.points[k].multipliers))
                    if abs(mu_h - 1.0) < 0.05:
                        continue  # next to a bifurcation: not decisive
                    shot = shoot(b.model, b.points[k].omega, b.solution(k).state(0.0), b.q)
                    assert shot.converged
                    assert bool(np.max(np.abs(shot.multipliers)) < 1.0) == bool(b.stable[k])
                    checked += 1
    assert checked >= 4


@pytest.mark.slow
def test_C_regime_against_simulation(case2_curves):
    """The HBM reading of "C" agrees with simulation: at the inferred set the switched
    period-2 branch is stable at 0.44 (C_hbm 0) and simulation settles on period 2 there."""
    r12, r1 = case2_curves[12], case2_curves[1]
    v = t3.variant_values("case2", r12, r1)
    sim = t3.c_by_simulation(INFERRED2, r12)
    assert v["c2_C_hbm"] == 0
    assert set(sim["_C_simulation_periods"].values()) == {2}
    assert sim["c2_C_simulation"] == 0


def test_sweep_path_equals_direct_path(tmp_path):
    """Features read off the sweep engine's stored branches equal those of curves computed
    in process (quick settings, one parameter set)."""
    from clearance_hbm.sweep import Grid

    study = Study("t3", "t3", StudyOptions(quick=True, out=tmp_path, quiet=True))
    p = {"Fm": 0.06, "Fp": 0.02, "zeta": 0.02}
    grid = tuple(Grid(k, (p[k],)) for k in ("Fm", "Fp", "zeta"))
    (row,) = t3.sweep_values(study, "case1", "one", grid=grid, H=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        direct = t3.evaluate("case1", p, H=4)
    assert not row["failed"]
    for k, v in direct.items():
        w = row["values"][k]
        if isinstance(v, float) and math.isnan(v):
            assert math.isnan(w), k
        elif isinstance(v, (int, float)):
            assert w == pytest.approx(v, rel=1e-6, abs=1e-9), k


def test_quick_study(tmp_path):
    summary = run_module(t3, quick=True, out=tmp_path)
    with open(tmp_path / "features.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["feature"] for r in rows] == [f.key for f in t3.FEATURES]  # none dropped
    for r in rows:
        f = t3.FEATURE[r["feature"]]
        for label in ("inferred", "identified"):
            m = r[f"{label}_matched"]
            assert m in (("",) if not f.scored else ("True", "False"))
    n = summary["numbers"]
    for case in ("case1", "case2"):
        m, total = n[f"{case}_identified_matched"]
        assert 0 <= m <= total
        assert n[f"{case}_samples"] == t3.QUICK["sobol"][case]
    assert (tmp_path / "score_landscape.png").is_file()
    assert (tmp_path / "frf_identified_vs_inferred.png").is_file()
    # --check: the recorded identified sets, recomputed from scratch, give the recorded table
    again = run_module(t3, quick=True, out=tmp_path, check=True)["numbers"]
    assert again["check_reproduced"] is True and again["check_differing_features"] == []
    assert again["case2_identified"] == n["case2_identified"]
