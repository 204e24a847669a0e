"""Frequency-response curves (clearance_hbm/frf.py) against independent methods: the closed-form
response of the linear oscillator (alpha = 1), shooting from sampled branch points
(clearance_hbm/validate.py), and time integration from rest; plus the located special points of
the paper's cases (all sdof with I = K = 1, so omega = Omega).

The three nonlinear curves are computed once per module (about 2.5 s each).
"""

import dataclasses
import math
import os

import numpy as np
import pytest

from clearance_hbm.branch import FOLD, PERIOD_DOUBLING, BranchPoint
from clearance_hbm.frf import FRFOptions, frequency_response
from clearance_hbm.point import solve_point
from clearance_hbm.results_io import load_response, save_response
from clearance_hbm.validate import format_table, sample_points, validate_response
from continuation.pseudo_arclength import ContinuationOptions
from formulation import fourier
from formulation.cases import case2, fig12, fig14
from formulation.errors import InputError
from formulation.model_io import load_model
from formulation.models import SdofModel
from formulation.residual import HBSettings
from simulation import simulate
from simulation.shooting import shoot

EXAMPLES = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                        "clearance_hbm", "examples")


class Recorder(list):
    """The progress callback: keeps every Progress it is given."""

    def __call__(self, p):
        self.append(p)


def computed(model, start, end, settings=HBSettings()):
    rec = Recorder()
    response = frequency_response(model, start, end, settings, progress=rec)
    return response, rec


@pytest.fixture(scope="module")
def case2_curve():
    return computed(case2(), 0.2, 1.6)


@pytest.fixture(scope="module")
def fig12_curve():
    return computed(fig12(), 1.0, 1.8)


@pytest.fixture(scope="module")
def fig14_curve():
    return computed(fig14(), 0.2, 1.5)


def specials(branch, kind):
    return [sp for sp in branch.special if sp.kind == kind]


def children(response, parent_index, sp):
    """Branches switched from ``sp`` (a special point of branch ``parent_index``)."""
    parent = response.branch(parent_index)
    origin = parent.special.index(sp)
    return [b for b in response.branches if b.parent == parent_index and b.origin == origin]


def check_doublings_handled(response, branch):
    """Every period doubling of ``branch`` is switched (a q-doubled child starts there) or
    marked as reached from another doubling, where a switched branch came back."""
    for sp in specials(branch, PERIOD_DOUBLING):
        kids = children(response, branch.index, sp)
        if kids:
            assert len(kids) == 1
            kid = kids[0]
            # it starts a switch step away along the critical eigenvector, where w has moved
            # by O(step^2) (measured up to 1.6e-3 on Fig. 14)
            assert kid.q == 2 * branch.q and abs(kid.points[0].omega - sp.omega) < 5e-3
        else:
            assert "reached from another doubling" in sp.detail, sp.detail
            assert any(b.parent == branch.index and b.rejoin is not None
                       and b.rejoin[0] - 1e-3 <= sp.omega <= b.rejoin[1] + 1e-3
                       for b in response.branches)


# -- linear oscillator: closed form -------------------------------------------------------------
def test_linear_curve_equals_closed_form():
    zeta, b, Fm, Fp = 0.05, 0.2, 0.05, 0.03
    model = SdofModel.normalised(zeta, 1.0, b, Fm, Fp)
    response = frequency_response(model, 0.2, 2.0)
    assert len(response.branches) == 1 and not response.special_points
    br = response.branches[0]
    w = br.omega
    assert w[0] == 0.2 and w[-1] == 2.0 and np.all(np.diff(w) > 0) and len(br) > 20
    # I d'' + C d' + K d = Fm + Fp sin(w t): d = Fm/K + |X| sin(w t - phi)
    I, C, K = model.I, model.C, model.K
    amp = Fp / np.hypot(K - w**2 * I, C * w)
    mean = Fm / K
    assert np.abs(br.column("mean") - mean).max() < 1e-9
    assert np.abs(br.column("max") - (mean + amp)).max() < 1e-9
    assert np.abs(br.column("min") - (mean - amp)).max() < 1e-9
    # harmonic balance of the first harmonic, D = K - w^2 I:
    # D c1 + C w s1 = 0, D s1 - C w c1 = Fp
    D = K - w**2 * I
    den = D**2 + (C * w) ** 2
    c1 = np.array([p.coefficients[0, 1] for p in br.points])
    s1 = np.array([p.coefficients[0, 2] for p in br.points])
    assert np.abs(c1 + Fp * C * w / den).max() < 1e-9
    assert np.abs(s1 - Fp * D / den).max() < 1e-9
    higher = np.array([np.abs(p.coefficients[0, 3:]).max() for p in br.points])
    assert higher.max() < 1e-9
    assert np.all(br.stable == 1)


# -- Case 2 (Figs. 7-9): primary resonance, super-harmonic overhang, period doublings ------------
def test_case2_period_one_branch(case2_curve):
    response, _ = case2_curve
    b0 = response.branches[0]
    assert b0.q == 1 and b0.parent is None
    w = b0.omega
    assert w[0] == 0.2 and w[-1] == 1.6
    assert np.any(np.diff(w) < 0)  # multi-valued: the curve turns back
    flags = set(b0.stable.tolist())
    assert flags == {0, 1}  # stable and unstable points
    folds = [sp.omega for sp in specials(b0, FOLD)]
    assert all("located" in sp.detail for sp in specials(b0, FOLD))
    # the primary resonance's overhang, measured 0.7539 and 0.8744
    assert any(0.7 <= f <= 0.8 for f in folds) and any(0.85 <= f <= 0.9 for f in folds)
    # a fold pair in the super-harmonic region (measured 0.2379 and 0.2424)
    assert len([f for f in folds if f < 0.5]) >= 2
    doublings = [sp.omega for sp in specials(b0, PERIOD_DOUBLING)]
    for expected in (0.408, 0.463, 1.243):
        assert any(abs(d - expected) < 0.01 for d in doublings), (expected, doublings)
    # at a located doubling one multiplier is -1
    for sp in specials(b0, PERIOD_DOUBLING):
        assert np.min(np.abs(sp.multipliers + 1.0)) < 1e-6


def test_a_switched_branch_is_back_on_its_parent_where_its_odd_part_turns_or_vanishes():
    """frf's stop on a period-doubled branch: back on the parent where consecutive odd parts
    are anti-parallel (the steps crossed the pitchfork) or the odd part has vanished against
    its largest on the branch (the steps crept towards it, halving, without turning:
    clutch_and_gear's branch 2 with a curved predictor ran on to the smallest step); an odd
    part that shrinks but keeps its direction and size is not."""
    from clearance_hbm.frf import VANISHED, _back_on_parent
    v = np.array([0.6, -0.8, 0.0])  # unit norm
    assert _back_on_parent(-0.5 * v, v, 1.0)
    assert not _back_on_parent(0.5 * v, v, 1.0)
    assert _back_on_parent(0.1 * VANISHED * v, 0.2 * VANISHED * v, 1.0)
    assert not _back_on_parent(10 * VANISHED * v, 20 * VANISHED * v, 1.0)


def test_case2_doublings_are_switched(case2_curve):
    response, _ = case2_curve
    b0 = response.branches[0]
    check_doublings_handled(response, b0)
    high = [sp for sp in specials(b0, PERIOD_DOUBLING) if abs(sp.omega - 1.243) < 0.01]
    assert len(high) == 1
    kids = children(response, 0, high[0])
    assert len(kids) == 1 and kids[0].q == 2
    assert kids[0].omega.max() == 1.6 and kids[0].points[-1].omega == 1.6
    # a switched period-2 branch carries genuine sub-harmonic content away from its start
    mid = len(kids[0]) // 2
    assert kids[0].solution(mid).subharmonic_content() > 1e-3


@pytest.fixture(scope="module")
def case2_validation(case2_curve):
    response, _ = case2_curve
    return validate_response(response, per_branch=6)


def test_validation_at_a_fold_point_checks_a_neighbour(case2_curve):
    """At Case 2's fold at Omega 0.23785 (H 12), taken as a point of its branch, shooting at
    that fixed frequency finds no orbit (the ODE's fold lies a truncation error away):
    validate checks the neighbour off the fold instead and says so; a fold point where
    shooting converges is checked itself (the overhang's recorded turn near Omega 0.24237,
    1.7e-4 to 1.1e-3 off by truncation, the nearer the fold the more, the README's FAIL: the
    same orbit solved at H 24 is within 1e-4 of shooting's). The neighbour's difference is the
    truncation's too (2.3e-4 at 2.8e-5 from the fold in Omega, 6e-5 at 6.2e-5): the same
    orbit at H 24 is within 1e-4 of shooting's."""
    response, _ = case2_curve
    b0 = response.branches[0]
    w = b0.omega / response.reference_frequency
    sp = min((s for s in b0.special if s.kind == FOLD),
             key=lambda s: abs(s.omega / response.reference_frequency - 0.23785))
    # the located fold between its branch points, a point of a copy of the branch
    fold = sp.index + 1
    at_fold = dataclasses.replace(b0, points=b0.points[:fold] + [BranchPoint(
        sp.omega, sp.coefficients, sp.multipliers, bool(np.abs(sp.multipliers).max() < 1.0))]
        + b0.points[fold:])
    folded = dataclasses.replace(response, branches=[at_fold] + response.branches[1:])
    row = validate_response(folded, points=[(0, fold)])[0]
    assert row.converged and row.index in (fold - 1, fold + 1)
    assert f"point {fold} at a fold" in row.message
    assert _h24_against_shooting(response.model, folded.branches[0].points[row.index]) < 1e-4
    assert "next to the fold point" in format_table(
        validate_response(folded, points=[(0, fold)]), 1e-4)
    turns = [i for i in range(1, w.size - 1) if (w[i] - w[i - 1]) * (w[i + 1] - w[i]) < 0]
    overhang = min(turns, key=lambda i: abs(w[i] - 0.24237))
    row = validate_response(response, points=[(0, overhang)])[0]
    assert row.converged and row.index == overhang and row.message == ""
    assert row.error > 1e-4  # the README's FAIL
    assert _h24_against_shooting(response.model, response.branches[0].points[overhang]) < 1e-4


def _h24_against_shooting(model, pt: BranchPoint) -> float:
    """The orbit of a point solved at H 24 from its coefficients, against shooting from it:
    the largest difference of max, min and mean."""
    finer = solve_point(model, pt.omega, HBSettings(24, 512),
                        initial=fourier.pad(pt.coefficients, 24))
    shot = shoot(model, finer.omega, finer.state(0.0), 1)
    assert finer.converged and shot.converged
    a, b = finer.summary(), shot.summary
    return max(abs(a.max - b.max), abs(a.min - b.min), abs(a.mean - b.mean))


def test_case2_stability_agrees_with_shooting(case2_validation):
    rows = case2_validation
    assert len(rows) >= 12 and all(r.converged for r in rows)
    assert {r.q for r in rows} == {1, 2}
    checked = [r for r in rows if not r.near_critical]
    assert len(checked) >= 8
    assert {r.hill_stable for r in checked} == {True, False}
    bad = [(r.Omega, r.hill_max_multiplier, r.monodromy_max_multiplier) for r in checked
           if not r.stability_agrees]
    assert not bad
    # the multipliers themselves agree too (different discretisations: H = 12 vs the ODE)
    for r in checked:
        assert abs(r.hill_max_multiplier - r.monodromy_max_multiplier) < 2e-2 * max(
            1.0, r.monodromy_max_multiplier)
    # both methods computed afresh give shooting's verdict at every counted point
    for method in ("hill", "orbit"):
        assert all(r.agrees(method) for r in checked), method
    assert "disagrees with shooting's verdict at 0 of" in format_table(rows, 1e-4)


def test_validate_reports_the_orbits_accuracy_where_its_estimate_says_resolved(
        case2_validation):
    """Where the orbit monodromy's estimated uncertainty (formulation.monodromy) is at most
    1e-3, its largest |mu| is within 1e-3 of shooting's; the overhang point near Omega 0.24
    (off by 1.4e-2 at H 12) is estimated above 1e-3 and marked; the table's last line says so."""
    rows = case2_validation
    resolved = [r for r in rows if r.orbit_uncertainty is not None and
                r.orbit_uncertainty <= 1e-3]
    assert len(resolved) >= 8
    assert all(r.orbit_difference <= 1e-3 for r in resolved)
    rough = [r for r in rows if r.orbit_uncertainty is not None and r.orbit_uncertainty > 1e-3]
    assert any(abs(r.Omega - 0.2424) < 2e-3 and r.orbit_difference > 1e-3 for r in rough)
    table = format_table(rows, 1e-4)
    assert f"or better at {len(resolved)} of {len(rows)} point(s), and off by more than 0.001 " \
           "at 0 of them" in table
    assert sum("~  " in line for line in table.splitlines()) == len(rough)


def test_validate_reports_both_methods_where_hill_is_wrong():
    """clutch_and_gear.toml at Omega 0.30819 (issue 12): shooting's largest |mu| is 1.024;
    Hill's full eigenproblem at H 12 says stable (0.032, its set off Liouville's product),
    the orbit monodromy says 1.024. The curve stores the orbit monodromy's verdict (the screen
    keeps it where Hill fails its check) and passes; validate shows and counts Hill's miss."""
    model = load_model(os.path.join(EXAMPLES, "clutch_and_gear.toml"))
    w_r = model.reference_frequency()
    # the curve's last point lands on its end, at that frequency whatever the steps
    r = frequency_response(model, 0.3 * w_r, 0.30819 * w_r, HBSettings(12, 256),
                           FRFOptions(branch_switching=False))
    i = len(r.branches[0]) - 1
    row = validate_response(r, points=[(0, i)])[0]
    assert row.converged and not row.near_critical and not row.monodromy_stable
    assert row.hill_full_stable and row.hill_liouville_error > 0.01 and not row.agrees("hill")
    assert row.agrees("orbit") and abs(row.orbit_max_multiplier - 1.0243) < 1e-3
    assert row.passes(1e-4) and row.hill_stable is False
    table = format_table([row], 1e-4)
    assert "Hill's full eigenproblem disagrees with shooting's verdict at 1 of 1" in table
    assert "orbit monodromy disagrees with shooting's verdict at 0 of 1" in table


def test_case2_accuracy_away_from_critical_points(case2_validation):
    """max/min/mean within 1e-4 of shooting's on the period-1 branch and 2e-4 on the period-2
    ones at H = 12 for Omega >= 0.3, at the sampled points whose largest multiplier is not
    within 0.02 of the unit circle (see the next test). Shot at every such point of the curve
    (validate_response on all of them, on 2969f46): at most 8.0e-5 on the period-1 branch
    (227 points), 1.65e-4 on the first period-2 branch (Omega 0.40852, next to the doubling
    at 0.40822 where it starts; 1.03e-4 at its last point, 0.463, next to the one where it
    returns) and 2.0e-6 on the second; 1e-4 everywhere held only at the sample."""
    rows = [r for r in case2_validation if r.Omega >= 0.3 and not r.near_critical]
    assert len(rows) >= 8
    errors = [(round(r.Omega, 5), r.q, r.error) for r in rows
              if r.error > (1e-4 if r.q == 1 else 2e-4)]
    assert not errors


@pytest.mark.xfail(strict=True, reason="measured at H = 12, per_branch = 6: two sampled points "
                   "of the q = 2 branch from Omega 0.408 miss 1e-4, both near critical: "
                   "Omega 0.40824 (next to the doubling, |mu| 0.999) error 4.8e-4, Omega 0.45396 "
                   "(next to a fold, |mu| 1.030) error 1.1e-4; at H = 24 both are within 6e-5")
def test_case2_accuracy_at_every_sampled_point_above_0_3(case2_validation):
    rows = [r for r in case2_validation if r.Omega >= 0.3]
    errors = [(round(r.Omega, 5), r.q, r.error) for r in rows if r.error > 1e-4]
    assert not errors, errors


@pytest.mark.slow
def test_case2_accuracy_at_h24():
    """At H = 24, N = 512 every sampled point is within 1e-4 of shooting, the super-harmonic
    overhang near Omega 0.24 included (its H = 12 error, 1.7e-4 to 3.6e-4, is truncation)."""
    response = frequency_response(case2(), 0.2, 1.6, HBSettings(24, 512))
    rows = validate_response(response, per_branch=12)
    assert len(rows) >= 30 and all(r.converged for r in rows)
    assert [(round(r.Omega, 5), r.error) for r in rows if r.error > 1e-4] == []
    assert all(r.stability_agrees for r in rows if not r.near_critical)


@pytest.mark.slow
def test_a_branch_back_on_its_parent_has_no_fold_at_the_pitchfork():
    """The 10-inertia chain's period-2 branch (H 12) returns to its parent at the doubling at
    Omega 0.7731315. With a first step of 0.0101 its path crept through the pitchfork's
    neighbourhood, Omega turning back 2.6e-6 before the doubling, and that turn was located as
    a fold of the branch (frf.VERTEX leaves such a turn out: without it, 2 folds here). The
    branch's one fold is its own at Omega 0.77395, whatever the first step."""
    from benchmarks.bench_foundation import ten_dof_chain

    model = ten_dof_chain(0.1)
    w = model.reference_frequency()
    for step in (0.01, 0.0101):
        r = frequency_response(model, 0.2 * w, 1.0 * w, HBSettings(12, 256),
                               FRFOptions(continuation=ContinuationOptions(step=step)))
        kids = [b for b in r.branches if b.q == 2]
        assert len(kids) == 1 and "returned to the period-1 branch" in kids[0].message
        folds = [sp.omega / w for sp in kids[0].special if sp.kind == FOLD]
        assert len(folds) == 1 and abs(folds[0] - 0.77395156) < 1e-6, (step, folds)


# -- Fig. 12: period doubling and the period-2 branch against time integration -----------------
def test_fig12_period_doubling_and_period_two_branch(fig12_curve):
    response, _ = fig12_curve
    b0 = response.branches[0]
    pds = [sp for sp in specials(b0, PERIOD_DOUBLING) if 1.1 <= sp.omega <= 1.25]
    assert len(pds) == 1, [sp.omega for sp in specials(b0, PERIOD_DOUBLING)]  # measured 1.1153
    kids = children(response, 0, pds[0])
    assert len(kids) == 1
    kid = kids[0]
    assert kid.q == 2 and kid.omega.min() <= 1.3 and kid.omega.max() >= 1.5
    check_doublings_handled(response, b0)


def test_fig12_period_two_points_match_time_integration(fig12_curve):
    """From rest, time integration settles on the period-2 orbit; its max/min agree with the
    branch's HBM summary. Points away from the branch's overhang (folds at 1.347 and 1.390,
    where two stable orbits coexist and rest may lead to either)."""
    response, _ = fig12_curve
    model = response.model
    kid = next(b for b in response.branches if b.q == 2 and b.parent == 0)
    folds = sorted(sp.omega for sp in specials(kid, FOLD))
    assert len(folds) == 2 and 1.3 < folds[0] < folds[1] < 1.45
    compared = 0
    for target in (1.31, 1.42, 1.48):
        ok = (kid.stable == 1) & (kid.omega >= 1.3) & (kid.omega <= 1.5) & (
            (kid.omega < folds[0] - 0.01) | (kid.omega > folds[1] + 0.01))
        i = int(np.argmin(np.where(ok, np.abs(kid.omega - target), np.inf)))
        assert ok[i]
        hbm = kid.solution(i).summary()
        sim = simulate(model, float(kid.omega[i]))
        assert sim.period == 2, (kid.omega[i], sim.message)
        err = max(abs(sim.summary.max - hbm.max), abs(sim.summary.min - hbm.min))
        assert err < 1e-4, (kid.omega[i], err)  # measured <= 3e-6
        compared += 1
    assert compared == 3


# -- Fig. 14: four fold pairs, two doubling pairs in the super-harmonic region ----------------
def test_fig14_folds_and_doublings(fig14_curve):
    response, _ = fig14_curve
    b0 = response.branches[0]
    assert len(b0) < 400, len(b0)  # measured 254
    folds = np.array([sp.omega for sp in specials(b0, FOLD)])
    for centre, tol in ((0.206, 0.002), (0.2685, 0.002), (0.375, 0.002), (0.69, 0.005)):
        near = folds[np.abs(folds - centre) < tol]
        assert near.size == 2, (centre, folds)
    doublings = np.array([sp.omega for sp in specials(b0, PERIOD_DOUBLING)])
    for expected in (0.294, 0.317, 0.435, 0.490):
        assert np.any(np.abs(doublings - expected) < 0.005), (expected, doublings)
    check_doublings_handled(response, b0)
    switched = [b for b in response.branches if b.parent == 0]
    assert len(switched) >= 2 and all(b.q == 2 for b in switched)
    # each switched branch in the super-harmonic region comes back at its partner doubling
    for b in switched:
        assert b.rejoin is not None and b.omega.max() < 0.55


# -- input errors ---------------------------------------------------------------------------------
@pytest.mark.parametrize("start, end, message", [
    (0.0, 1.0, "omega_start must be a finite number > 0"),
    (-1.0, 1.0, "omega_start must be a finite number > 0"),
    (0.5, -1.0, "omega_end must be a finite number > 0"),
    (float("nan"), 1.0, "omega_start must be a finite number > 0"),
    (0.6, 0.6, "omega_start and omega_end must differ"),
])
def test_bad_frequency_range(start, end, message):
    with pytest.raises(InputError, match=message):
        frequency_response(fig14(), start, end)


def test_wrong_options_type():
    with pytest.raises(InputError, match="options must be an FRFOptions"):
        frequency_response(fig14(), 0.5, 0.6, options=ContinuationOptions())
    with pytest.raises(InputError, match="continuation must be a ContinuationOptions"):
        FRFOptions(continuation=FRFOptions())


def test_period_two_start_without_a_period_two_solution():
    with pytest.raises(InputError, match="no genuine period-2 solution") as info:
        frequency_response(fig14(), 1.0, 1.2, HBSettings(subharmonic=2))
    assert "start frequency 1" in str(info.value) and "\n" not in str(info.value)


# -- progress -------------------------------------------------------------------------------------
def check_progress(response, rec):
    assert rec and rec[-1].done and not any(p.done for p in rec[:-1])
    totals = [p.total_points for p in rec]
    assert totals[0] == 1
    assert all(b >= a for a, b in zip(totals, totals[1:])), totals
    assert totals[-1] == sum(len(b) for b in response.branches)


def test_progress_is_reported():
    rec = Recorder()
    response = frequency_response(fig14(), 0.5, 0.7, progress=rec)
    check_progress(response, rec)
    assert [p.total_points for p in rec[:-1]] == list(range(1, len(rec)))
    assert rec[-1].Omega == pytest.approx(0.7)


def test_progress_with_a_rejoining_branch(fig12_curve):
    response, rec = fig12_curve
    assert any(b.rejoin is not None for b in response.branches)
    check_progress(response, rec)


# -- save and load --------------------------------------------------------------------------------
def test_save_load_round_trip_of_a_computed_response(fig12_curve, tmp_path):
    response, _ = fig12_curve
    assert response.special_points and any(b.rejoin for b in response.branches)
    save_response(response, tmp_path)
    back = load_response(tmp_path)
    assert len(back.branches) == len(response.branches)
    for a, b in zip(response.branches, back.branches):
        assert (a.index, a.q, a.parent, a.origin, a.rejoin, a.message) == \
            (b.index, b.q, b.parent, b.origin, b.rejoin, b.message)
        assert a.settings == b.settings and len(a) == len(b)
        assert np.array_equal(a.omega, b.omega) and np.array_equal(a.stable, b.stable)
        for p, r in zip(a.points, b.points):
            assert np.array_equal(p.coefficients, r.coefficients)
            assert np.array_equal(p.multipliers, r.multipliers)
        assert len(a.special) == len(b.special)
        for s, t in zip(a.special, b.special):
            assert (s.kind, s.omega, s.branch, s.index, s.detail) == \
                (t.kind, t.omega, t.branch, t.index, t.detail)
            assert np.array_equal(s.coefficients, t.coefficients)
            assert np.array_equal(s.multipliers, t.multipliers)
    # what is derived from the loaded response is the same: validation samples the same points
    assert sample_points(back, 4) == sample_points(response, 4)
    assert math.isclose(back.reference_frequency, response.reference_frequency)


def test_stability_by_the_orbit_monodromy_and_both():
    """--stability monodromy|both on Fig. 14's primary resonance (with its overhang): the same
    folds and verdicts as Hill's method away from |mu| = 1, and 'both' finds no disagreement
    there (the independent check against shooting is tests/test_monodromy.py)."""
    from formulation.residual import HBSettings

    model = fig14()
    runs = {m: frequency_response(model, 0.6, 0.8, HBSettings(12, 256),
                                  FRFOptions(stability_method=m, branch_switching=False))
            for m in ("hill", "monodromy", "both")}
    hill = runs["hill"].branches[0]
    for m in ("monodromy", "both"):
        b = runs[m].branches[0]
        assert len(b) == len(hill)
        mu_h = np.array([np.abs(p.multipliers).max() for p in hill.points])
        mu_o = np.array([np.abs(p.multipliers).max() for p in b.points])
        away = (np.abs(mu_h - 1) > 0.02) & (np.abs(mu_o - 1) > 0.02)
        assert np.array_equal(hill.stable[away], b.stable[away])
        assert "disagree" not in b.message
        folds = [sp.omega for sp in runs[m].special_points if sp.kind == "fold"]
        assert np.allclose(folds, [sp.omega for sp in runs["hill"].special_points
                                   if sp.kind == "fold"], atol=1e-9)
