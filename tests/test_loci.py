"""Loci of folds and period doublings in two parameters (clearance_hbm.loci, ``clearance-hbm
locus``), checked against independent computations: folds located on separate frequency
responses at the locus's parameter values, frequency responses on both sides of a cusp, and
shooting's monodromy on period-doubling loci."""

import json

import numpy as np
import pytest

from clearance_hbm.cli import main
from clearance_hbm.frf import FRFOptions, frequency_response
from clearance_hbm.loci import locus, save_loci
from clearance_hbm.point import solve_point
from formulation import cases
from formulation.residual import HBSettings
from simulation.shooting import shoot


@pytest.fixture(scope="module")
def fold_loci():
    """Case 2's primary resonance (folds at Omega 0.754 and 0.874 at F_p = 0.03) continued in
    F_p down to 0.005: one locus through both folds, with a cusp."""
    return locus(cases.case2(), "fold", "Fp", 0.005, 0.03, 0.6, 1.0)


@pytest.fixture(scope="module")
def pd_loci():
    """Fig. 12's case (doublings at Omega 1.115 and 1.732 at alpha = 0.25) in alpha to 0."""
    return locus(cases.get_case("fig12"), "period-doubling", "alpha", 0.0, 0.25, 1.0, 2.6)


def _folds(model, lo=0.6, hi=1.0):
    r = frequency_response(model, lo, hi, options=FRFOptions(stability=False))
    return sorted(sp.omega for sp in r.special_points if sp.kind == "fold")


def test_fold_locus_equals_folds_of_independent_responses(fold_loci):
    assert len(fold_loci.loci) == 1 and len(fold_loci.skipped) == 1  # both folds, one locus
    lc = fold_loci.loci[0]
    assert lc.success
    for fp in (0.012, 0.02, 0.025):
        on_locus = sorted(p.omega for p in lc.at(fp))
        model = cases.case2().with_parameters(Tp=fp)
        independent = _folds(model)
        assert len(on_locus) == 2 and len(independent) == 2, (fp, on_locus, independent)
        assert np.max(np.abs(np.array(on_locus) - independent)) < 1e-6, (on_locus, independent)


def test_cusp_reported_and_folds_on_each_side(fold_loci):
    cusps = [e for e in fold_loci.events if e.kind == "cusp"]
    assert len(cusps) == 1
    fp = cusps[0].parameter
    assert 0.005 < fp < 0.012
    assert len(_folds(cases.case2().with_parameters(Tp=fp * 1.1))) == 2
    assert len(_folds(cases.case2().with_parameters(Tp=fp * 0.9))) == 0


def test_period_doubling_locus_closes_and_has_multiplier_minus_one(pd_loci):
    """The two doublings lie on one locus that turns at the alpha where the sub-harmonic
    region closes; shooting at three of its points finds a multiplier at -1."""
    assert len(pd_loci.loci) == 1
    lc = pd_loci.loci[0]
    ends = [e for e in pd_loci.events if e.kind == "doubling_interval_end"]
    assert len(ends) == 1 and 0.05 < ends[0].parameter < 0.2
    alphas = [p.parameter for p in lc.points]
    end = ends[0].parameter
    assert end <= min(alphas) + 1e-12  # the locus's extreme
    # where the doublings meet: a frequency response of its own (no locus) finds the two
    # 5e-5 above that alpha and none 5e-5 below
    for shift, count in ((5e-5, 2), (-5e-5, 0)):
        model = cases.get_case("fig12").with_parameters(alpha=end + shift)
        r = frequency_response(model, 1.3, 1.5, options=FRFOptions(branch_switching=False))
        assert sum(sp.kind == "period_doubling" for sp in r.special_points) == count, shift
    pick = [lc.points[i] for i in (len(lc.points) // 5, len(lc.points) // 2,
                                   4 * len(lc.points) // 5)]
    for pt in pick:
        model = cases.get_case("fig12").with_parameters(alpha=pt.parameter)
        sol = solve_point(model, pt.omega, HBSettings(12, 256), initial=pt.coefficients.ravel())
        r = shoot(model, pt.omega, sol.state(0.0))
        assert r.converged
        assert np.min(np.abs(r.multipliers + 1.0)) < 1e-3, (pt.parameter, pt.omega,
                                                              r.multipliers)


def test_saved_loci(pd_loci, tmp_path):
    files = save_loci(pd_loci, tmp_path)
    assert [f.name for f in files] == ["loci.csv", "loci.json", "loci.png"]
    header = (tmp_path / "loci.csv").read_text().splitlines()[0].split(",")
    assert header[:8] == ["locus", "kind", "omega", "Omega", "alpha", "max", "min", "mean"]
    meta = json.loads((tmp_path / "loci.json").read_text())
    assert {e["kind"] for e in meta["codimension_two"]} >= {"doubling_interval_end"}


@pytest.mark.parametrize("argv, message", [
    (["fold", "--case", "fig14", "--set", "alpha=1", "--vary", "Fp", "--from", "0.005",
      "--to", "0.02", "--omega-start", "0.6", "--omega-end", "1.2"], "no fold point"),
    (["fold", "--case", "fig14", "--vary", "beta", "--from", "0", "--to", "1"],
     "unknown parameter 'beta'"),
    (["fold", "--case", "fig14", "--vary", "alpha", "--from", "-0.1", "--to", "0.3"],
     "alpha = -0.1 is outside"),
    (["period-doubling", "--case", "fig14", "--vary", "b", "--from", "0", "--to", "0.3"],
     "b = 0 is outside"),
    (["neimark-sacker", "--case", "fig14", "--vary", "alpha", "--from", "0.1", "--to", "0.3"],
     "ndof >= 2"),
    (["fold", "--case", "fig14", "--vary", "alpha", "--from", "0.3", "--to", "0.5"],
     "must hold the model's own value"),
])
def test_locus_bad_input_one_line_exit_2(argv, message, tmp_path, capsys):
    out = tmp_path / "o"
    code = main(["locus", *argv, "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and message in err, err
    assert len([ln for ln in err.strip().splitlines() if not ln.startswith("note:")]) == 1
    assert not out.exists()


def test_peak_locus_equals_peaks_of_independent_responses():
    """Case 2's primary p2p peak continued in b: at b = 0.15 and 0.22 the locus equals the peak
    located on an independent frequency response there."""
    from clearance_hbm.peaks import find_peaks

    res = locus(cases.case2(), "peak", "b", 0.12, 0.25, 0.6, 1.0, measure="p2p")
    assert len(res.loci) == 1 and res.loci[0].success
    lc = res.loci[0]
    for b in (0.15, 0.22):
        on = lc.at(b)
        assert len(on) == 1
        model = cases.case2().with_parameters(b=b)
        independent = [p for p in find_peaks(frequency_response(model, 0.6, 1.0), "p2p")
                       if p.order == "primary"]
        assert len(independent) == 1
        p = independent[0]
        assert abs(on[0].omega - p.omega) < 1e-6
        from formulation.measures import parse_measure

        value = parse_measure("p2p", model, HBSettings()).value(on[0].coefficients.ravel(),
                                                                 on[0].omega)
        assert abs(value - p.value) < 1e-6 * p.value


def test_neimark_sacker_locus_end_to_end_on_a_chain(tmp_path, capsys):
    """`clearance-hbm locus neimark-sacker` on the clutch-and-gear chain in the clutch
    damper's c (0.058-0.07, Omega 0.80-0.84): exit 0, both loci written; at c = 0.065 each
    locus (solved there on its defining system) is at a Neimark-Sacker point that an
    independent frequency response at c = 0.065 locates, to 1e-6 in Omega."""
    import csv

    from formulation.model_io import load_model

    chain = "clearance_hbm/examples/clutch_and_gear.toml"
    out = tmp_path / "ns"
    code = main(["locus", "neimark-sacker", chain, "--vary", "clutch_damping.c", "--from",
                 "0.058", "--to", "0.07", "--omega-start", "0.80", "--omega-end", "0.84",
                 "--out", str(out), "--quiet"])
    assert code == 0, capsys.readouterr().err
    with open(out / "loci.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["locus"] for r in rows} == {"0", "1"}
    model = load_model(chain)
    wr = model.reference_frequency()
    res = locus(model, "neimark-sacker", "clutch_damping.c", 0.058, 0.07, 0.80 * wr, 0.84 * wr)
    other = frequency_response(model.with_parameters(**{"clutch_damping.c": 0.065}),
                               0.80 * wr, 0.84 * wr, options=FRFOptions(branch_switching=False))
    located = np.array([sp.omega for sp in other.special_points if sp.kind == "neimark_sacker"])
    assert located.size == 2
    for lc in res.loci:
        (on,) = lc.at(0.065)
        assert np.abs(located - on.omega).min() < 1e-6 * wr, (on.omega, located)
