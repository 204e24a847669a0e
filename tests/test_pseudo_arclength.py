"""The generic pseudo-arclength driver (continuation/pseudo_arclength.py) on analytic curves
whose folds, ends and shape are known in closed form; nothing here has a clearance."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from continuation.problem import (BAD_START, MAX_POINTS, MIN_STEP, REACHED_BOUND, STOPPED, Event,
                                  NotACrossing, Stop)
from continuation.pseudo_arclength import (ContinuationOptions, ContinuationProblem,
                                           PseudoArclength, branch_from, continuation,
                                           fold_event)
from formulation.errors import InputError

FOLD_A = 1.0 / math.sqrt(3.0)
FOLD_W = 2.0 / (3.0 * math.sqrt(3.0))


def s_curve(k: float = 1.0):
    """R(a, w) = A^3 - A - (w - 1) with A = k a: an S in the (w, a) plane with folds at
    A = +-1/sqrt(3), w = 1 -+ 2/(3 sqrt 3). k rescales the unknown only."""
    def evaluate(y):
        A, w = k * y[0], y[1]
        return np.array([A**3 - A - (w - 1.0)]), np.array([[k * (3.0 * A * A - 1.0), -1.0]])
    return evaluate


def s_residual(y, k: float = 1.0) -> float:
    A = k * y[0]
    return abs(A**3 - A - (y[1] - 1.0))


def real_roots(w: float) -> np.ndarray:
    r = np.roots([1.0, 0.0, -1.0, -(w - 1.0)])
    return np.sort(r[np.abs(r.imag) < 1e-12].real)


def problem(evaluate, w_min, w_max, scale=(1.0, 1.0)):
    return ContinuationProblem(evaluate, np.array(scale, float), bounds={-1: (w_min, w_max)},
                               names={-1: "w"})


def run(evaluate, y0, w_min, w_max, scale=(1.0, 1.0), options=ContinuationOptions(), **kw):
    cont = PseudoArclength(problem(evaluate, w_min, w_max, scale), options)
    return cont, list(cont.follow(np.array(y0, float), **kw))


def sign_changes(values) -> list[int]:
    """Indices i with a sign change between values[i] and values[i+1]."""
    v = np.asarray(values)
    return [i for i in range(v.size - 1) if v[i] * v[i + 1] < 0]


def test_s_curve_passes_both_folds_and_locates_them():
    a0 = real_roots(0.5)[0]  # the only solution at w = 0.5, on the lower branch
    cont, pts = run(s_curve(), [a0, 0.5], 0.5, 1.5)
    w = np.array([p.y[-1] for p in pts])
    a = np.array([p.y[0] for p in pts])
    assert cont.message == "reached w = 1.5"
    assert w[-1] == 1.5 and abs(a[-1] - real_roots(1.5)[-1]) < 1e-10  # the upper branch
    tol = ContinuationOptions().tol
    assert all(s_residual(p.y) <= tol and p.residual <= tol for p in pts)
    # w goes up, back down, and up again: exactly two turns
    tw = [p.tangent[-1] for p in pts]
    folds = sign_changes(tw)
    assert len(folds) == 2
    dw = np.sign(np.diff(w))
    assert dw[0] > 0 and dw[-1] > 0 and np.any(dw < 0)
    assert np.count_nonzero(np.diff(dw) != 0) == 2
    # every tangent is a unit null vector of the Jacobian
    for p in pts:
        _, J = s_curve()(p.y)
        assert abs(np.linalg.norm(p.tangent) - 1.0) < 1e-12 and abs(J @ p.tangent)[0] < 1e-8
    expected = [(-FOLD_A, 1.0 + FOLD_W), (FOLD_A, 1.0 - FOLD_W)]
    for i, (a_f, w_f) in zip(folds, expected):
        found = cont.locate(pts[i], pts[i + 1], lambda pt: float(pt.tangent[-1]), tw[i], tw[i + 1])
        assert found is not None
        assert abs(found.y[0] - a_f) < 1e-8 and abs(found.y[-1] - w_f) < 1e-8, (found.y, a_f, w_f)
        assert s_residual(found.y) <= tol


def test_locate_refuses_an_interval_without_a_sign_change():
    a0 = real_roots(0.5)[0]
    cont, pts = run(s_curve(), [a0, 0.5], 0.5, 1.5)
    g = lambda pt: float(pt.tangent[-1])
    assert cont.locate(pts[0], pts[1], g, g(pts[0]), g(pts[1])) is None


def _line(y):
    """R(a, w) = a - w: the straight line a = w."""
    return np.array([y[0] - y[1]]), np.array([[1.0, -1.0]])


@pytest.mark.parametrize("root", [0.31, 0.5, 0.77])
def test_locate_a_jump_stops_near_it_and_a_steep_root_to_xtol(root):
    """A test that jumps at w = root is recognised as a jump (far fewer trials than bisecting
    down to xtol) and the point returned is at the jump to 1e-4 of the step; a continuous test
    with a slope 300 times its mean near the root is still located to xtol."""
    cont = PseudoArclength(problem(_line, 0.0, 1.0))
    pts = list(cont.follow(np.array([0.0, 0.0])))
    b = next(p for p in pts if p.y[1] > root)
    a = max((p for p in pts if p.y[1] < root), key=lambda p: p.y[1])
    calls = []

    def jump(pt):
        calls.append(pt)
        return 1.0 if pt.y[1] < root else -2.0

    found = cont.locate(a, b, jump, jump(a), jump(b))
    span = b.y[1] - a.y[1]
    assert found is not None and abs(found.y[1] - root) <= 1e-4 * span * math.sqrt(2)
    assert len(calls) - 2 <= 22

    def steep(pt):  # tanh: slope 300 / span at the root, mean slope about 2 / span
        return -math.tanh(300.0 * (pt.y[1] - root) / span)

    found = cont.locate(a, b, steep, steep(a), steep(b))
    assert abs(found.y[1] - root) < 1e-8


def test_a_problem_that_cannot_be_evaluated_ends_the_branch_as_a_result():
    """An evaluation that raises LinAlgError (a defining system whose bordered matrix is lost)
    counts as a failed correction: the step shrinks and the branch ends with a status and a
    message, not an exception from inside the corrector."""
    def evaluate(y):
        if y[1] > 1.2:
            raise np.linalg.LinAlgError("bordered matrix is singular")
        return s_curve()(y)

    a0 = real_roots(0.5)[0]
    cont, pts = run(evaluate, [a0, 0.5], 0.5, 1.5)
    assert pts and all(p.y[1] <= 1.2 for p in pts)
    assert cont.status == MIN_STEP and "step" in cont.message


def test_runs_downwards_with_direction_minus_one():
    a0 = real_roots(1.5)[-1]  # upper branch at w = 1.5
    cont, pts = run(s_curve(), [a0, 1.5], 0.5, 1.5, direction=-1.0)
    w = np.array([p.y[-1] for p in pts])
    assert cont.message == "reached w = 0.5" and w[-1] == 0.5
    assert abs(pts[-1].y[0] - real_roots(0.5)[0]) < 1e-10
    assert np.diff(w)[0] < 0 and len(sign_changes([p.tangent[-1] for p in pts])) == 2
    assert np.all((w >= 0.5) & (w <= 1.5))


def test_bounds_are_respected_and_landed_on():
    """From the lower branch at w = 0.9 going up, w rises monotonically towards the fold at
    1.385 > 1.2, so the run lands on w = 1.2 still on the lower branch."""
    a0 = real_roots(0.9)[0]
    cont, pts = run(s_curve(), [a0, 0.9], 0.8, 1.2)
    w = np.array([p.y[-1] for p in pts])
    assert cont.message == "reached w = 1.2" and w[-1] == 1.2
    assert np.all((w >= 0.8) & (w <= 1.2)) and np.all(np.diff(w) > 0)
    assert abs(pts[-1].y[0] - real_roots(1.2)[0]) < 1e-10
    with pytest.raises(InputError, match="lower < upper bound for w"):
        problem(s_curve(), 1.0, 1.0)
    # a start that is not a solution is a result to read, not an exception
    bad = continuation(problem(s_curve(), 0.5, 1.5), np.array([a0 + 0.1, 0.9]))
    assert bad.status == BAD_START and "not a solution" in bad.message and not bad.success
    assert bad.points == []


def circle(y):
    a, w = y
    return np.array([a * a + (w - 1.0) ** 2 - 0.25]), np.array([[2.0 * a, 2.0 * (w - 1.0)]])


def test_closed_curve_stops_on_max_points():
    options = ContinuationOptions(max_points=150)
    cont, pts = run(circle, [0.5, 1.0], 0.2, 1.8, options=options)
    assert len(pts) == 150 and "max_points" in cont.message
    assert all(abs(circle(p.y)[0][0]) <= options.tol for p in pts)
    # it went round: w passed both extremes 0.5 and 1.5
    w = np.array([p.y[-1] for p in pts])
    assert w.max() > 1.5 - 1e-3 and w.min() < 0.5 + 1e-3


def test_closed_curve_leaves_through_a_bound():
    """With the lower bound inside the circle's w range, the run goes over the top (w = 1.5)
    and comes back down to land on w = 0.7 on the other half."""
    cont, pts = run(circle, [0.5, 1.0], 0.7, 1.8)
    assert cont.message == "reached w = 0.7"
    end = pts[-1].y
    assert end[1] == 0.7 and abs(end[0] + math.sqrt(0.25 - 0.09)) < 1e-10  # the a < 0 half
    assert all(abs(circle(p.y)[0][0]) <= ContinuationOptions().tol for p in pts)


@pytest.mark.parametrize("kwargs, message", [
    ({"min_step": 0.1, "step": 0.01}, "min_step <= step <= max_step"),
    ({"max_step": 0.001}, "min_step <= step <= max_step"),
    ({"growth": 1.0}, "growth must be > 1"),
    ({"growth": 0.5}, "growth must be > 1"),
    ({"tol": -1e-10}, "tol must be > 0"),
    ({"tol": 0.0}, "tol must be > 0"),
    ({"max_points": 1}, "max_points"),
    ({"max_angle": float("nan")}, "max_angle"),
])
def test_bad_options_raise_input_error(kwargs, message):
    with pytest.raises(InputError, match=message):
        ContinuationOptions(**kwargs)


@pytest.mark.parametrize("scale", [[0.0, 1.0], [1.0, -1.0], [np.inf, 1.0]])
def test_bad_scales_raise_input_error(scale):
    with pytest.raises(InputError, match="scales"):
        ContinuationProblem(s_curve(), np.array(scale))


def test_scaling_makes_the_path_independent_of_units():
    """a -> 1e4 a (a of size 1e-4) with the scale vector [1e-4, 1]: the same path, point for
    point (without the scale the run does not pass the first fold: measured, it stops there
    with the step at its minimum)."""
    a0 = real_roots(0.5)[0]
    ref_cont, ref = run(s_curve(), [a0, 0.5], 0.5, 1.5)
    k = 1e4
    cont, pts = run(s_curve(k), [a0 / k, 0.5], 0.5, 1.5, scale=(1.0 / k, 1.0))
    assert cont.message == ref_cont.message == "reached w = 1.5"
    assert abs(len(pts) - len(ref)) <= 3, (len(pts), len(ref))
    assert all(s_residual(p.y, k) <= ContinuationOptions().tol for p in pts)
    if len(pts) == len(ref):
        assert np.allclose([p.y[0] * k for p in pts], [p.y[0] for p in ref], atol=1e-8)


@settings(max_examples=20, deadline=None, derandomize=True)
@given(shift=st.floats(-2.0, 2.0), stretch=st.floats(0.2, 5.0))
def test_every_point_is_on_the_curve_property(shift, stretch):
    """R(a, w) = (a - shift)^3 - (a - shift) - stretch (w - 1) from the lower branch: the run
    ends on the upper bound on the upper branch, every point a solution."""
    def evaluate(y):
        A = y[0] - shift
        return (np.array([A**3 - A - stretch * (y[1] - 1.0)]),
                np.array([[3.0 * A * A - 1.0, -stretch]]))
    w_lo = 1.0 - 2.0 * FOLD_W / stretch
    w_hi = 1.0 + 2.0 * FOLD_W / stretch
    a0 = real_roots(1.0 + stretch * (w_lo - 1.0))[0] + shift
    cont, pts = run(evaluate, [a0, w_lo], w_lo, w_hi)
    assert cont.message == f"reached w = {w_hi:.8g}"
    end = real_roots(1.0 + stretch * (w_hi - 1.0))[-1] + shift
    assert abs(pts[-1].y[0] - end) < 1e-9
    assert all(abs(evaluate(p.y)[0][0]) <= ContinuationOptions().tol for p in pts)
    assert len(sign_changes([p.tangent[-1] for p in pts])) == 2


def test_run_locates_folds_as_events_and_reports_a_result():
    """The driver: the built-in fold event located on both folds of the S, as results."""
    a0 = real_roots(0.5)[0]
    res = continuation(problem(s_curve(), 0.5, 1.5), np.array([a0, 0.5]))
    assert res.status == REACHED_BOUND and res.success and res.bound == (1, 1.5)
    pb = problem(s_curve(), 0.5, 1.5)
    res = continuation(pb, np.array([a0, 0.5]), events=[fold_event(pb)])
    assert [e.name for e in res.events] == ["fold", "fold"]
    expected = [(-FOLD_A, 1.0 + FOLD_W), (FOLD_A, 1.0 - FOLD_W)]
    for ev, (a_f, w_f) in zip(res.events, expected):
        assert ev.located and abs(ev.point.y[0] - a_f) < 1e-8 and abs(ev.point.y[1] - w_f) < 1e-8
        assert res.points[ev.index].y[1] <= w_f + 1e-12 or res.points[ev.index].y[1] >= w_f - 1e-12


def test_monitor_events_confirm_and_stop():
    """A user test function on monitored data (a crossing of a = 0), a confirm that drops
    it, and a stop condition that ends the branch (status STOPPED, last point dropped, and
    then no event located on the segment to it)."""
    a0 = real_roots(0.5)[0]
    pb = problem(s_curve(), 0.5, 1.5)
    crossing = Event("a=0", lambda pt: pt.data, uses_data=True)
    res = continuation(pb, np.array([a0, 0.5]), monitor=lambda pt: float(pt.y[0]),
                       events=[crossing])
    assert len(res.events) == 1 and abs(res.events[0].point.y[0]) < 1e-8
    assert abs(res.events[0].point.y[1] - 1.0) < 1e-8  # a = 0 lies at w = 1 on the S
    dropped = Event("a=0", lambda pt: pt.data, confirm=lambda pt: (None, True))
    res = continuation(pb, np.array([a0, 0.5]), monitor=lambda pt: float(pt.y[0]),
                       events=[dropped])
    assert res.events == [] and res.unconfirmed == {"a=0": 1}
    res = continuation(pb, np.array([a0, 0.5]),
                       stop=lambda r: Stop("past a = -0.5", drop=True)
                       if r.points[-1].y[0] > -0.5 else None)
    assert res.status == STOPPED and res.message == "past a = -0.5"
    assert all(p.y[0] <= -0.5 for p in res.points)
    # an event on the segment to a dropped point is not located; on a kept one it is
    for drop in (True, False):
        def past_zero(r, drop=drop):
            return Stop("past a = 0", drop=drop) if r.points[-1].y[0] > 0 else None

        res = continuation(pb, np.array([a0, 0.5]), monitor=lambda pt: float(pt.y[0]),
                           events=[crossing], stop=past_zero)
        assert res.status == STOPPED and (res.points[-1].y[0] > 0) == (not drop)
        assert len(res.events) == (0 if drop else 1)
    assert abs(res.events[0].point.y[0]) < 1e-8


def test_a_locator_that_rules_out_a_crossing_leaves_the_sign_change_unlocated():
    """Event.locator raising NotACrossing: no trial point is corrected or monitored, nothing
    is reported, and the change counts as unconfirmed; a locator returning None locates it
    with the event's own test as before."""
    a0 = real_roots(0.5)[0]
    pb = problem(s_curve(), 0.5, 1.5)
    calls = []

    def monitor(pt):
        calls.append(pt)
        return float(pt.y[0])

    def refuse(a, b):
        raise NotACrossing

    res = continuation(pb, np.array([a0, 0.5]), monitor=monitor,
                       events=[Event("a=0", lambda pt: pt.data, locator=refuse)])
    assert res.events == [] and res.unconfirmed == {"a=0": 1}
    assert len(calls) == len(res.points)  # the recorded points only
    res = continuation(pb, np.array([a0, 0.5]), monitor=lambda pt: float(pt.y[0]),
                       events=[Event("a=0", lambda pt: pt.data, locator=lambda a, b: None)])
    assert len(res.events) == 1 and abs(res.events[0].point.y[0]) < 1e-8


def test_bounds_on_another_coordinate_and_the_lens():
    """The continued parameter is a (index 0), w is bounded too: the run ends where w leaves
    [0.5, 1.2], landing on it with a free; the fold event is the tangent's a-component."""
    a0 = real_roots(0.5)[0]
    pb = ContinuationProblem(s_curve(), np.ones(2), parameter=0,
                             bounds={0: (-3.0, 3.0), 1: (0.5, 1.2)}, names={0: "a", 1: "w"})
    res = continuation(pb, np.array([a0, 0.5]), events=[fold_event(pb)])
    assert res.status == REACHED_BOUND and res.message == "reached w = 1.2"
    assert res.points[-1].y[1] == 1.2 and abs(res.points[-1].y[0] - real_roots(1.2)[0]) < 1e-10
    assert np.all(np.diff([p.y[0] for p in res.points]) > 0)  # a rises: no turn in a
    assert res.events == []


def test_branch_from_a_point_along_a_direction():
    """Two lines crossing at (0, 0): R = a (a - w). From the crossing along (1, 1) the corrector
    lands on the line a = w; along (0, 1) on a = 0."""
    def evaluate(y):
        a, w = y
        return np.array([a * (a - w)]), np.array([[2 * a - w, -a]])
    engine = PseudoArclength(ContinuationProblem(evaluate, np.ones(2), bounds={1: (-1, 1)}))
    y1, t = branch_from(engine, np.zeros(2), np.array([1.0, 1.0]), 0.1)
    assert abs(y1[0] - y1[1]) < 1e-10 and y1[0] > 0 and abs(np.linalg.norm(t) - 1) < 1e-15
    y2, _ = branch_from(engine, np.zeros(2), np.array([0.0, 1.0]), 0.1)
    assert abs(y2[0]) < 1e-10 and y2[1] > 0
    res = engine.run(y1, tangent=t)
    assert res.status == REACHED_BOUND and res.points[-1].y[1] == 1.0
    assert all(abs(p.y[0] - p.y[1]) < 1e-9 for p in res.points)


def test_max_points_status():
    res = continuation(problem(circle, 0.2, 1.8), np.array([0.5, 1.0]),
                       ContinuationOptions(max_points=40))
    assert res.status == MAX_POINTS and len(res.points) == 40 and not res.success


def test_hermite_cubic_reproduces_a_cubic_curve_inside_and_beyond():
    """The predictor's cubic through two points with their derivatives is exact for a cubic:
    inside the span (event trials) and beyond it (the next step's prediction)."""
    from continuation.pseudo_arclength import _hermite
    rng = np.random.default_rng(7)
    c = rng.normal(size=(4, 3))

    def p(s):
        return c[0] + c[1] * s + c[2] * s ** 2 + c[3] * s ** 3

    def dp(s):
        return c[1] + 2 * c[2] * s + 3 * c[3] * s ** 2

    span = 0.37
    for s in (0.0, 0.1, span, 0.5, 0.8):
        assert np.allclose(_hermite(p(0.0), dp(0.0), p(span), dp(span), span, s), p(s),
                           atol=1e-13)


def test_the_cubic_predictor_takes_fewer_chord_steps_than_the_tangent(monkeypatch):
    """The circle at the default steps, with chord steps (R alone): the same points on the
    curve, and fewer evaluations of R than with the tangent's line for predictor (the cubic
    replaced by it)."""
    import continuation.pseudo_arclength as pa

    def counted(straight: bool) -> tuple[int, list]:
        if straight:
            monkeypatch.setattr(pa, "_hermite", lambda z0, t0, z1, t1, span, s:
                                z1 + (s - span) * t1 if s > span else z0 + s * t0)
        pb = ContinuationProblem(circle, np.ones(2), bounds={-1: (0.2, 1.8)}, names={-1: "w"},
                                 residual=lambda y: circle(y)[0])
        cont = PseudoArclength(pb, ContinuationOptions(max_points=60))
        pts = list(cont.follow(np.array([0.5, 1.0])))
        assert all(abs(circle(q.y)[0][0]) <= ContinuationOptions().tol for q in pts)
        return cont.residual_evaluations, pts

    cubic, _ = counted(False)
    line, _ = counted(True)
    assert cubic < 0.8 * line, (cubic, line)
