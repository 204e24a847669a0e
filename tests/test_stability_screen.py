"""The stability screen (continuation.screen): a cheap method at every point (Hill's exponents
followed from the previous point on one DOF, the orbit monodromy on several), Hill's full
eigenproblem where the cheap one cannot vouch for its verdict; the curve's special points and
verdicts are Hill's."""

import os
from types import SimpleNamespace

import numpy as np
import pytest

from clearance_hbm.frf import FRFOptions, frequency_response
from continuation.problem import ContinuationPoint
from continuation.screen import Screen, ScreenOptions
from formulation.cases import fig14
from formulation.model_io import load_model
from formulation.errors import InputError
from formulation.residual import HBSettings


def two_dof():
    return load_model(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                   "clearance_hbm", "examples", "two_dof.toml"))


def _result(top: float, method: str, crossings: int = 2, liouville: float = 0.0):
    return SimpleNamespace(max_abs=top, method=method, crossings=crossings,
                           liouville_error=liouville)


class _Fake:
    """Cheap and exact results read off a table per point index."""

    def __init__(self, cheap, exact):
        self.cheap, self.exact, self.calls = cheap, exact, []

    def screen(self, options=ScreenOptions(), retired=False, exact_methods=("exact",),
               errors=None):
        self.asked = []  # the points whose cheap error estimate was asked for

        def error(cp, data):
            self.asked.append(int(cp.y[0]))
            return errors[int(cp.y[0])]

        return Screen(lambda cp: self.cheap[int(cp.y[0])],
                      lambda cp: self.calls.append(int(cp.y[0])) or self.exact[int(cp.y[0])],
                      lambda d: d.method in exact_methods, options, lambda d: d.crossings,
                      lambda d: d.liouville_error <= 0.01, retired=retired,
                      error=None if errors is None else error)


def _cp(i: int) -> ContinuationPoint:
    return ContinuationPoint(np.array([float(i)]), np.zeros(1), 0, 0.0, 0.0)


def test_screen_runs_the_exact_method_only_where_it_must():
    cheap = [_result(0.5, "cheap"), _result(0.51, "cheap"),   # first: exact; then cheap
             _result(0.992, "cheap"),                         # near 1: exact
             _result(0.97, "cheap"), _result(0.7, "cheap"),   # 0.97 far enough; 0.7 drifted
             _result(0.7, "cheap", crossings=4),              # contacts changed
             _result(0.7, "cheap", crossings=4)]
    exact = [_result(c.max_abs + 1e-3, "exact", c.crossings) for c in cheap]
    fake = _Fake(cheap, exact)
    s = fake.screen()
    got = [s(_cp(i)).method for i in range(len(cheap))]
    assert got == ["exact", "cheap", "exact", "cheap", "exact", "exact", "cheap"]
    assert s.reasons == {"first": 1, "near 1": 1, "drift": 1, "signature": 1}
    assert (s.cheap_count, s.exact_count) == (7, 4)


def test_a_re_check_that_the_cheap_results_own_estimate_passes_needs_no_exact_method():
    """Where a drift or signature check is due, the cheap result's error estimate e is asked
    for (only there) and passes the check where max |mu| is farther from 1 than margin + 3 e:
    the drift to 0.7 (e 1e-3) and the contacts' change at point 5 (e 1e-4); the first check,
    the point next to 1 (0.992: e not asked) and the contacts' change where e is too large for
    the distance (0.2 at 0.7) take the exact method."""
    cheap = [_result(0.5, "cheap"), _result(0.51, "cheap"), _result(0.7, "cheap"),
             _result(0.7, "cheap", crossings=4), _result(0.992, "cheap", crossings=4),
             _result(0.7, "cheap", crossings=6)]
    exact = [_result(c.max_abs + 1e-3, "exact", c.crossings) for c in cheap]
    fake = _Fake(cheap, exact)
    s = fake.screen(errors=[1e-4, 1e-4, 1e-3, 0.2, 1e-4, 1e-4])
    got = [s(_cp(i)).method for i in range(len(cheap))]
    assert got == ["exact", "cheap", "cheap", "exact", "exact", "cheap"]
    assert fake.calls == [0, 3, 4] and fake.asked == [2, 3, 5]
    assert s.vouched == 2 and s.reasons == {"first": 1, "signature": 1, "near 1": 1}
    # without estimates every due check takes the exact method
    fake = _Fake(cheap, exact)
    s = fake.screen()
    assert [s(_cp(i)).method for i in range(len(cheap))] == ["exact", "cheap"] + ["exact"] * 4


def test_drift_checks_spread_out_while_the_cheap_method_is_the_exact_one():
    """max |mu| falling by 0.03 a point from 0.9: where every check finds the cheap result
    equal to the exact one (a tracker following the exact method's eigenvalues), the drift
    that calls the next check doubles from 0.1 to 0.4; where the checks differ by 1e-3 (a
    different method that agrees), it stays 0.1."""
    tops = [0.9 - 0.03 * i for i in range(24)]

    def checks(offset):
        cheap = [_result(t, "cheap") for t in tops]
        fake = _Fake(cheap, [_result(t + offset, "exact") for t in tops])
        s = fake.screen()
        for i in range(len(tops)):
            s(_cp(i))
        return fake.calls

    # each check agrees to rounding, the first too: beyond 0.2 after it (point 7), then
    # beyond 0.4 (point 21)
    assert checks(0.0) == [0, 7, 21]
    assert checks(1e-3) == [0, 4, 8, 12, 16, 20]
    with pytest.raises(InputError):
        ScreenOptions(drift=0.2, max_drift=0.1)


def test_screen_turns_off_where_the_methods_disagree():
    cheap = [_result(0.5, "cheap")] * 4
    exact = [_result(0.8, "exact"), _result(0.5005, "exact"), _result(0.5, "exact"),
             _result(0.5, "exact")]
    cheap = [_result(0.5, "cheap")] * 8
    exact = [_result(0.8, "exact")] * 4 + [_result(0.5, "exact")] * 4
    s = _Fake(cheap, exact).screen()
    got = [s(_cp(i)).method for i in range(8)]
    # the checks disagree by 0.3 at points 0 and 2 (point 1 exact alone, no cheap try), so
    # points 3-5 are exact alone; point 6's check agrees, point 7 is cheap
    assert got == ["exact"] * 7 + ["cheap"]
    assert s.cheap_count == 4 and s.reasons == {"first": 1, "disagreement": 6}


def test_an_inconsistent_exact_result_leaves_the_cheap_one_standing():
    cheap = [_result(0.5, "cheap")] * 3
    exact = [_result(0.05, "exact", liouville=3.0)] * 3
    s = _Fake(cheap, exact).screen()
    assert [s(_cp(i)).method for i in range(3)] == ["cheap"] * 3
    assert s.unreliable == 1 and s.exact_count == 1


def test_exact_reuses_exact_data():
    fake = _Fake([_result(0.5, "cheap")], [_result(0.5, "exact")])
    s = fake.screen()
    cp = _cp(0)
    cp.data = _result(0.4, "exact")
    assert s.exact(cp) is cp.data and fake.calls == []
    cp.data = _result(0.4, "cheap")
    assert s.exact(cp).method == "exact" and fake.calls == [0]


def test_a_cheap_result_that_is_exact_itself_stands_without_a_check():
    """Where the cheap result is exact itself (the orbit monodromy of an orbit without
    contacts), it stands, at points and at events, without the exact method; the next point
    where it is not exact is checked as a first one, even with the signature of the last
    check."""
    cheap = [_result(0.5, "cheap"), _result(0.5, "linear", crossings=0),
             _result(0.5, "linear", crossings=0), _result(0.52, "cheap"),
             _result(0.52, "cheap")]
    exact = [_result(c.max_abs, "exact", c.crossings) for c in cheap]
    fake = _Fake(cheap, exact)
    s = fake.screen(exact_methods=("exact", "linear"))
    got = [s(_cp(i)).method for i in range(len(cheap))]
    assert got == ["exact", "linear", "linear", "exact", "cheap"]
    assert fake.calls == [0, 3] and s.reasons == {"first": 2}
    assert (s.consistent, s.unreliable) == (2, 0)  # exact cheap results are not counted
    cp = _cp(1)
    cp.data = cheap[1]
    assert s.exact(cp) is cheap[1] and fake.calls == [0, 3]


def test_an_event_is_decided_by_the_cheap_result_where_the_exact_one_fails_its_check():
    """At the ends of a sign change the exact method runs; where it misses its consistency
    check (Liouville's product) the cheap result decides instead, and that starts a quiet run
    (2 points) within which the other end and the event's trial points (no data yet) take the
    cheap result without the exact method; once the run is over the exact method is tried
    again at the next event."""
    cheap = [_result(0.9, "cheap"), _result(1.1, "cheap"), _result(1.05, "cheap")]
    exact = [_result(0.8, "exact", liouville=0.3), _result(0.85, "exact", liouville=0.3),
             _result(1.04, "exact")]
    fake = _Fake(cheap, exact)
    s = fake.screen()
    ends = [_cp(0), _cp(1)]
    for cp, c in zip(ends, cheap):
        cp.data = c
    assert [s.exact(cp).max_abs for cp in ends] == [0.9, 1.1]  # the cheap results stand
    assert fake.calls == [0] and s.unreliable == 1
    trial = _cp(2)
    assert s.exact(trial).method == "cheap" and fake.calls == [0]
    for _ in range(2):  # the branch goes on through the quiet run
        assert s(_cp(0)).method == "cheap"
    assert s.exact(_cp(2)).method == "exact" and fake.calls == [0, 2]


def test_a_change_from_an_exact_end_to_a_cheap_one_is_located_on_exact_trials():
    """Where the exact result holds its check at the first end of a sign change but not at the
    second (which starts a quiet run), the ends keep their own results and the trial points
    try the exact method first, taking the cheap result only where it fails its check; those
    trials are not counted as checks, and the next point ends it (the quiet run goes on)."""
    cheap = [_result(0.99, "cheap"), _result(0.9, "cheap"), _result(0.95, "cheap"),
             _result(0.93, "cheap"), _result(0.9, "cheap")]
    exact = [_result(1.02, "exact"), _result(0.85, "exact", liouville=0.3),
             _result(0.999, "exact"), _result(0.97, "exact", liouville=0.3),
             _result(0.9, "exact")]
    fake = _Fake(cheap, exact)
    s = fake.screen()
    a, b = _cp(0), _cp(1)
    a.data, b.data = exact[0], cheap[1]
    data_a, data_b = s.ends(a, b)
    assert (data_a.max_abs, data_b.max_abs) == (1.02, 0.9)  # Hill at a, the cheap one at b
    assert fake.calls == [1] and (s.consistent, s.unreliable) == (0, 1)
    assert s.exact(_cp(2)).method == "exact"  # holds: the exact trial
    assert s.exact(_cp(3)).method == "cheap"  # fails: the cheap one
    assert fake.calls == [1, 2, 3] and (s.consistent, s.unreliable) == (0, 1)
    assert s(_cp(4)).method == "cheap"  # a point of the quiet run
    assert s.exact(_cp(4)).method == "cheap" and fake.calls == [1, 2, 3]
    # both ends exact, or the first cheap: trials as before (here within the quiet run)
    a.data, b.data = cheap[0], cheap[1]
    assert [d.method for d in s.ends(a, b)] == ["cheap", "cheap"]
    assert s.exact(_cp(2)).method == "cheap" and fake.calls == [1, 2, 3]


def test_the_exact_method_is_retired_where_it_fails_its_check_more_often_than_not():
    """After ``retire`` exact results on a branch, more of them failing their consistency check
    than holding it, the exact method is not tried again on the branch: not at checks, not at
    events; a screen can start retired (a branch switched from a retired one)."""
    n = 40
    cheap = [_result(0.5 + 0.2 * (i % 2), "cheap") for i in range(n)]  # drift at every point
    good = [_result(c.max_abs + 1e-3, "exact") for c in cheap]  # agrees with the cheap one
    bad = _result(0.05, "exact", liouville=3.0)
    exact = [good[0]] + [bad] * (n - 1)
    fake = _Fake(cheap, exact)
    s = fake.screen(ScreenOptions(retire=3, max_quiet=1))
    got = [s(_cp(i)).method for i in range(n)]
    # checks at 0 (holds), 1 (fails; a quiet point, then no drift at 3), 4 (fails: 2 of 3
    # failed, retired)
    assert fake.calls == [0, 1, 4] and s.retired
    assert got == ["exact"] + ["cheap"] * (n - 1)
    cp = _cp(5)
    cp.data = cheap[5]
    assert s.exact(cp) is cheap[5] and s.exact(_cp(6)).method == "cheap"
    assert fake.calls == [0, 1, 4]
    # a majority that holds keeps it: 1 failure in 3
    fake = _Fake(cheap, [good[0], bad] + good[2:])
    s = fake.screen(ScreenOptions(retire=3, max_quiet=1))
    for i in range(n):
        s(_cp(i))
    assert not s.retired and len(fake.calls) > 10
    fake = _Fake(cheap, exact)
    s = fake.screen(retired=True)
    assert [s(_cp(i)).method for i in range(n)] == ["cheap"] * n and fake.calls == []
    with pytest.raises(InputError, match="retire"):
        ScreenOptions(retire=0)


def test_a_branch_switched_where_hill_is_retired_and_fails_at_the_doubling_starts_without_it(
        monkeypatch):
    """With every Hill set read as failing Liouville's check (the tolerance made negative),
    the primary branch retires Hill and the period-2 branch switched from it starts without
    it; with the check as it is, the period-2 branch runs Hill's full eigenproblem."""
    import clearance_hbm.frf as frf

    screens = []
    made = frf.Screen.__init__

    def record(self, *args, **kwargs):
        made(self, *args, **kwargs)
        screens.append(self)

    monkeypatch.setattr(frf.Screen, "__init__", record)
    model = fig14()
    w = model.reference_frequency()

    def run():
        screens.clear()
        r = frequency_response(model, 0.28 * w, 0.33 * w, HBSettings(12, 256), FRFOptions())
        assert [b.q for b in r.branches] == [1, 2]
        return screens[:]

    normal = run()
    assert not any(s.retired for s in normal) and normal[1].exact_count > 0
    monkeypatch.setattr(frf, "LIOUVILLE_TOL", -1.0)
    failing = run()
    # on one DOF the cheap method follows Hill's exponents: retired, the full eigenproblem
    # runs only where that fails (to start from, and where a step is too long to follow),
    # never for drift or next to |mu| = 1, as it does where Hill holds
    assert failing[0].retired and failing[1].retired
    assert set(failing[1].reasons) == {"cheap failed"}
    assert 1 <= failing[1].exact_count == failing[1].reasons["cheap failed"]
    assert set(normal[1].reasons) > {"cheap failed"}
    assert normal[1].exact_count > failing[1].exact_count


def test_screen_options_are_checked():
    with pytest.raises(InputError):
        ScreenOptions(margin=0.0)
    with pytest.raises(InputError, match="max_quiet"):
        ScreenOptions(max_quiet=0)
    with pytest.raises(InputError):
        FRFOptions(stability_screen=1)


@pytest.mark.parametrize("model, lo, hi, H, tol", [
    (fig14(), 0.6, 0.8, 24, 1e-8),      # one DOF: Hill's exponents followed
    (two_dof(), 0.5, 0.8, 12, 0.02)])   # two DOF (companion 100): the orbit monodromy
def test_screened_curve_has_hills_special_points_and_verdicts(model, lo, hi, H, tol):
    """The same points, the same special points (located with Hill at every trial point) and
    the same verdict as Hill's full eigenproblem at every point away from |mu| = 1, with the
    full eigenproblem at a minority of the points; the multipliers stored at the screened
    points are the followed ones (Hill's to rounding) or the orbit monodromy's."""
    w = model.reference_frequency()
    runs = {scr: frequency_response(model, lo * w, hi * w, HBSettings(H, 256 * H // 12),
                                    FRFOptions(branch_switching=False, stability_screen=scr))
            for scr in (False, True)}
    hill, screened = runs[False].branches[0], runs[True].branches[0]
    assert len(hill) == len(screened)
    assert np.array_equal(hill.omega, screened.omega)
    mu_h = np.array([np.abs(p.multipliers).max() for p in hill.points])
    mu_s = np.array([np.abs(p.multipliers).max() for p in screened.points])
    away = np.abs(mu_h - 1) > 0.02
    assert away.sum() > 0.8 * len(hill)
    assert np.array_equal(hill.stable[away], screened.stable[away])
    assert np.max(np.abs(mu_h - mu_s)) < tol
    sp_h = [(s.kind, s.omega) for s in runs[False].special_points]
    sp_s = [(s.kind, s.omega) for s in runs[True].special_points]
    assert [k for k, _ in sp_h] == [k for k, _ in sp_s] and len(sp_h) >= 2
    assert np.allclose([w for _, w in sp_h], [w for _, w in sp_s], rtol=0, atol=1e-9)
    # Hill's own multipliers at the special points
    for a, b in zip(runs[False].special_points, runs[True].special_points):
        assert np.allclose(np.abs(a.multipliers), np.abs(b.multipliers), atol=1e-9)
    # the screen spared Hill at most points (branch evaluations count Hill's too)
    assert screened.evaluations < hill.evaluations - 0.5 * len(hill)


def test_engine_locates_a_screened_event_on_the_exact_values():
    """On the line R(y) = y0 - y1, with a cheap monitor whose test value is off by 0.01 from
    the exact one: the event is found from the cheap values, both ends are given the exact
    data, and the zero located is the exact one's (y1 = 0.5), every trial point exact."""
    from continuation.problem import Event
    from continuation.pseudo_arclength import (ContinuationOptions, ContinuationProblem,
                                               PseudoArclength)

    def evaluate(y):
        return np.array([y[0] - y[1]]), np.array([[1.0, -1.0]])

    engine = PseudoArclength(ContinuationProblem(evaluate, np.ones(2), bounds={-1: (0.0, 1.0)}),
                             ContinuationOptions(step=0.05, max_step=0.05))
    cheap = lambda cp: SimpleNamespace(g=cp.y[1] - 0.49, method="cheap")
    exact = lambda cp: cp.data if getattr(cp.data, "method", "") == "exact" else \
        SimpleNamespace(g=cp.y[1] - 0.5, method="exact")
    ev = Event("zero", lambda cp: cp.data.g)
    res = engine.run(np.zeros(2), monitor=cheap, exact=exact, events=[ev])
    assert len(res.events) == 1
    found = res.events[0]
    assert abs(found.point.y[1] - 0.5) < 1e-9 and found.point.data.method == "exact"
    i = found.index
    assert res.points[i].data.method == res.points[i + 1].data.method == "exact"
    assert sum(p.data.method == "cheap" for p in res.points) >= len(res.points) - 3


def test_inconsistent_checks_back_off():
    """After a check whose exact result fails its consistency check, the cheap result stands
    without checks for 2, then 4 points (every point here would otherwise be checked)."""
    cheap = [_result(0.5 + 0.2 * (i % 2), "cheap") for i in range(10)]  # drift at every point
    exact = [_result(0.05, "exact", liouville=3.0)] * 10
    fake = _Fake(cheap, exact)
    s = fake.screen()
    assert [s(_cp(i)).method for i in range(10)] == ["cheap"] * 10
    assert fake.calls == [0, 3, 8] and s.unreliable == 3
    fake = _Fake(cheap, exact)  # the runs without checks stop doubling at max_quiet
    s = fake.screen(ScreenOptions(max_quiet=2))
    for i in range(10):
        s(_cp(i))
    assert fake.calls == [0, 3, 6, 9]


@pytest.mark.parametrize("case, lo, hi", [("fig14", 0.25, 0.5), ("clutch_and_gear", 0.78, 0.86)])
def test_crossing_exponent_locates_the_same_special_points_with_fewer_eigenproblems(
        case, lo, hi, monkeypatch):
    """Period doublings and Neimark-Sacker points located on the one followed Hill exponent
    (the events' locator) are those located with Hill's full eigenproblem at every trial point,
    to 1e-9 in Omega, with fewer full eigenproblems."""
    import clearance_hbm.frf as frf
    from formulation import cases

    model = load_model(os.path.join(os.path.dirname(__file__), "..", "clearance_hbm", "examples",
                                    "clutch_and_gear.toml")) if case == "clutch_and_gear" \
        else cases.get_case(case)
    wr = model.reference_frequency()
    calls = {"hill": 0}
    original = frf.floquet

    def counted(*args, **kwargs):
        calls["hill"] += 1
        return original(*args, **kwargs)

    monkeypatch.setattr(frf, "floquet", counted)
    options = FRFOptions(branch_switching=False)
    located = frequency_response(model, lo * wr, hi * wr, options=options)
    with_locator = calls["hill"]
    monkeypatch.setattr(frf._Tracer, "critical_locator",
                        lambda self, kind: (lambda a, b: None))
    calls["hill"] = 0
    full = frequency_response(model, lo * wr, hi * wr, options=options)
    kinds = {"period_doubling", "neimark_sacker"}
    mine = [(s.kind, s.omega) for s in located.special_points if s.kind in kinds]
    theirs = [(s.kind, s.omega) for s in full.special_points if s.kind in kinds]
    assert mine and [k for k, _ in mine] == [k for k, _ in theirs]
    assert max(abs(x - y) for (_, x), (_, y) in zip(mine, theirs)) < 1e-9 * wr
    assert with_locator < calls["hill"], (with_locator, calls["hill"])


def test_a_chain_orbit_without_contacts_takes_its_closed_form_monodromy_without_hill():
    """On the 10-inertia chain below its first contact (Omega 0.2-0.25 at H 12) every orbit
    is the linear system's: the stored multipliers are the eigenvalues of expm(A T) of the
    linear system (closed form), and Hill's eigenproblem never runs."""
    from scipy.linalg import expm

    import clearance_hbm.frf as frf
    from benchmarks.bench_foundation import ten_dof_chain
    from formulation.equations import numeric_equations

    model = ten_dof_chain(0.1)
    w = model.reference_frequency()
    calls = []
    original = frf._Tracer.hill_floquet

    def counted(self, y, jacobian=None):
        calls.append(1)
        return original(self, y, jacobian)

    frf._Tracer.hill_floquet = counted
    try:
        r = frequency_response(model, 0.2 * w, 0.25 * w, HBSettings(12, 256), FRFOptions())
    finally:
        frf._Tracer.hill_floquet = original
    assert calls == [] and len(r.branches) == 1 and len(r.branches[0].points) >= 5
    eq = numeric_equations(model)
    n = model.ndof
    Minv = np.linalg.inv(eq.M)
    for pt in r.branches[0].points:
        # every clearance stays on one side of its transitions: its slope there throughout
        K = eq.K + sum(cp.clearance.slope(np.array([cp.selector @ pt.coefficients[:, 0]]))[0]
                       * np.outer(cp.direction * cp.stiffness, cp.selector)
                       for cp in eq.couplings)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ eq.C]])
        closed = np.linalg.eigvals(expm(A * 2.0 * np.pi / pt.omega))
        gap = np.abs(pt.multipliers[:, None] - closed[None, :])
        assert pt.multipliers.size == closed.size == 2 * n
        assert max(gap.min(axis=0).max(), gap.min(axis=1).max()) < 1e-10


def test_only_an_exact_law_without_contacts_is_taken_as_exact():
    """The orbit monodromy of an orbit without crossings stands as exact only for exact
    clearances: a regularised law has no crossings anywhere and stays nonlinear (its
    monodromy a quadrature), so Hill keeps checking it."""
    from dataclasses import replace

    import clearance_hbm.frf as frf
    from benchmarks.bench_foundation import ten_dof_chain
    from clearance_hbm.point import solve_point

    exact = ten_dof_chain(0.1)
    smooth = replace(exact, connections=tuple(
        replace(c, clearance=replace(c.clearance, sharpness=60.0))
        if hasattr(c, "clearance") else c for c in exact.connections))
    got = []
    for model in (exact, smooth):
        w = 0.2 * model.reference_frequency()
        sol = solve_point(model, w, HBSettings(12, 256))
        m = frf.orbit_monodromy(model, w, sol.coefficients)
        got.append((m.crossings.size, m.method, frf._linear(frf.OrbitFloquet.of(m))))
    assert got == [(0, "piecewise-exact", True), (0, "magnus4", False)]


def _passed_checks(monkeypatch) -> list[float]:
    """The continued values (y[-1]) where the cheap result's own estimate passed a check."""
    import clearance_hbm.frf as frf

    passed = []
    vouched = frf.Screen._vouched

    def record(self, cp, cheap):
        ok = vouched(self, cp, cheap)
        if ok:
            passed.append(float(cp.y[-1]))
        return ok

    monkeypatch.setattr(frf.Screen, "_vouched", record)
    return passed


def test_where_the_orbits_own_estimate_passes_a_check_the_verdict_is_shootings(monkeypatch):
    """clutch_and_gear.toml (three clearances' worth of contacts, H 12), Omega 0.55-0.75:
    where the orbit monodromy's estimate passed a drift or contact check instead of Hill's
    full eigenproblem (stable and unstable points, |mu| 0.7 to 3.4 on this stretch), the
    stored verdict is shooting's at every such point, and the stored max |mu| is within the
    screen's agreement (0.01) of shooting's: an estimate passes a check only when it is that
    small (measured 0.004 at most; with estimates up to 0.38 passing, on example 03 at H 32 the
    stored max |mu| was 0.2 off)."""
    from clearance_hbm.validate import validate_response

    passed = _passed_checks(monkeypatch)
    model = load_model(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(
        __file__))), "clearance_hbm", "examples", "clutch_and_gear.toml"))
    w = model.reference_frequency()
    r = frequency_response(model, 0.55 * w, 0.75 * w, HBSettings(12, 256),
                           FRFOptions(branch_switching=False))
    b = r.branches[0]
    assert len(passed) >= 5
    at = sorted({int(np.argmin(np.abs(b.omega - x))) for x in passed})
    rows = validate_response(r, points=[(0, i) for i in at])
    counted = [x for x in rows if x.converged and not x.near_critical]
    assert len(counted) >= 5 and {x.monodromy_stable for x in counted} == {True, False}
    got = [(x.Omega, x.hill_max_multiplier, x.monodromy_max_multiplier) for x in counted]
    assert all(x.stability_agrees for x in counted), got
    assert all(abs(x.hill_max_multiplier - x.monodromy_max_multiplier) <= 0.01
               for x in counted), got


def test_estimates_leave_the_checks_next_to_1_and_at_shallow_contacts_to_hill():
    """NLvib's example 03 at H 21 (a stiff one-sided stop), Omega 0.56712 down to 0.35445
    (0.8 to 0.5 rad/s): both Neimark-Sacker points are found (letting the orbit's estimate
    pass checks next to 1 and decide sign changes lost both: the two methods' changes lie
    apart), and over Omega 0.48-0.52, where the orbit monodromy's own verdict is wrong
    (shallow contacts), the stored verdict is shooting's: Hill's, followed from point to
    point there (frf._Tracer.hill_near). Without the full eigenproblem where a followed set
    misses Liouville's product, one did at 0.51876 (1.1 %, the full one 0.24 %), the screen
    took it for Hill failing, and the orbit's wrong |mu| 2.2 stood over 0.5161-0.5188."""
    from clearance_hbm.validate import validate_response
    from studies.nlvib_examples import EXAMPLE

    model = load_model(EXAMPLE)
    w = model.reference_frequency()
    r = frequency_response(model, 0.56712 * w, 0.35445 * w, HBSettings(21, 1024),
                           FRFOptions(branch_switching=False))
    b = r.branches[0]
    ns = sorted(s.omega for s in r.special_points if s.kind == "neimark_sacker")
    assert len(ns) == 2 and abs(ns[0] - 0.5819) < 1e-3 and 0.616 < ns[1] < 0.622
    shallow = [i for i in range(len(b)) if 0.48 < b.omega[i] / w < 0.52]
    followed = [i for i in shallow if 0.5166 < b.omega[i] / w < 0.5188]
    picks = sorted(set(shallow[::max(1, len(shallow) // 4)] + followed[::4]))
    rows = validate_response(r, points=[(0, i) for i in picks])
    counted = [x for x in rows if x.converged and not x.near_critical]
    assert len(counted) >= 3 and all(x.stability_agrees for x in counted)
    # the orbit monodromy alone is wrong there: what the screen must not let stand
    assert any(x.orbit_stable != x.monodromy_stable for x in counted)



def test_an_estimate_above_the_agreement_does_not_pass_a_check():
    """A drift check at max |mu| 0.5 with the cheap result's estimate 0.05: far enough from 1
    for the verdict (0.5 > margin + 3 e = 0.16), but the stored |mu| could be 0.05 off, more
    than the screen's agreement (0.01) lets a cheap result stand with: the exact method runs.
    With e 5e-3 the same check passes."""
    cheap = [_result(0.3, "cheap"), _result(0.5, "cheap")]
    exact = [_result(c.max_abs + 1e-3, "exact", c.crossings) for c in cheap]
    for e, method in ((0.05, "exact"), (5e-3, "cheap")):
        fake = _Fake(cheap, exact)
        s = fake.screen(errors=[e, e])
        assert [s(_cp(i)).method for i in range(2)] == ["exact", method], e
        assert s.vouched == (method == "cheap")
