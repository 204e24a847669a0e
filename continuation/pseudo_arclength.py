"""Pseudo-arc-length continuation of R(y) = 0 with adaptive steps, events and branch
switching (Section 3, Eq. 24): the package's one continuation algorithm.

Generic: the problem (:class:`continuation.problem.ContinuationProblem`) gives y -> (R, dR/dy)
with the exact augmented Jacobian (for the harmonic balance, CasADi's); nothing here knows what
the unknowns mean. The frequency response (the parameter is w), curves in a model parameter,
loci of bifurcations (the unknowns extended by a second parameter) and the excitation-amplitude
homotopy of a single-frequency solve all run on it. Work is done in scaled variables
z = y / scale so that coordinates of very different size count alike in the arc length.

Predictor: the unit tangent, the null vector of the augmented Jacobian J_z = dR/dy diag(scale)
(Eq. 24), oriented to keep the direction of the previous one, so the path turns at folds
without any special treatment. At the start it comes from a QR factorisation of J_z'; along the
branch from the bordered system [J_z; t_prev] t = [0; 1], the same null vector at the cost of one
LU (QR again if that system is singular). From the second step of a branch on, the prediction
is the cubic through the last two points with their tangents (Hermite, :func:`_hermite`),
extrapolated by the step and put back on the hyperplane a step h along the tangent: its error
is third order in h where the tangent's line's is second, so the corrector needs fewer chord
steps (measured, against the line: Fig. 14's curve without stability 1508 evaluations of R
alone and 385 with the Jacobian for 236 points against 1929 and 369 for 249; the 10-inertia
chain's 4073 and 1153 against 5104 and 1132). Across a corner of the path (below) the cubic
means nothing: where it strays from the line by more than a quarter of the step, and at the
retry after a step it predicted failed its corrector or moved too far (a turn of the tangent is
the path's, not the prediction's), the line predicts alone. An event's trial points between two
points start from the cubic through both, an interpolation. All of this only where the
corrector takes chord steps (the problem gives R alone): with Newton alone on the loci's
defining systems the cubic cost more evaluations (the fold locus of Case 2 in F_p: 481 for 124
points against 405 for 101). (An earlier try of the second-order term alone, 852de36, was
reverted in 6bbb3d2 without a stated reason.)
Corrector: Newton on the bordered system [R(z); t . (z - z_pred)] = 0 (pseudo-arc-length, the
hyperplane normal to the tangent), which passes folds where a fixed-parameter Newton cannot.
(The Moore-Penrose corrector of the former homotopy follower did the same job; on the homotopy
of every test case this one needs no more evaluations, so one corrector stays.) Where the
problem gives R alone (``residual``), the Newton iteration keeps the previous point's bordered
matrix, factorised already for its tangent, while it contracts fast (chord steps,
:func:`continuation.newton.chord_newton`; the last row turned from t_prev to t by
Sherman-Morrison, :class:`_Bordered`), and evaluates the Jacobian where the iterate is predicted
converged, so that the point's Jacobian is its own: on the 10-inertia chain at H 12 R alone
costs a fifth of R with its Jacobian, and a point then takes about 5 of the one and 1.1 of the
other with one LU, against 3.15 of the latter and 3 LUs (measured).

Step control: a step is rejected and retried shorter when the corrector fails, when it moved the
point far from the prediction, or when the tangent turned by more than ``max_angle``; an accepted
step is grown or shrunk so that the corrector needs about ``target_corrections`` iterations (or
``target_chord_steps`` chord steps) and the tangent turns by about half of ``max_angle``.
Narrow overhangs (folds close together in w) turn the tangent quickly, so the angle criterion
shortens the step there before the path can jump across. A point is recorded only when its
residual is within ``tol``.

Events: test functions evaluated at every point (the fold test, the parameter component of the
tangent, is built in); a sign change between two points is located by Brent's method along the
branch, every trial point corrected onto it. Branch switching (:func:`branch_from`) starts a
branch from a point and a direction, for example a special point and its critical eigenvector.
"""

from __future__ import annotations

from typing import Any, Callable, Iterator, Sequence

import numpy as np
import scipy.linalg
import scipy.optimize

from .interrupts import checkpoint
from .newton import Factors, chord_newton, newton
from .problem import (BAD_START, MAX_POINTS, MIN_STEP, REACHED_BOUND, STOPPED,
                      ContinuationOptions, ContinuationPoint, ContinuationProblem,
                      ContinuationResult, Event, LocatedEvent, LocatorFailed, NotACrossing,
                      Stop)

__all__ = ["PseudoArclength", "continuation", "branch_from", "fold_event",
           "ContinuationOptions", "ContinuationPoint", "ContinuationProblem",
           "ContinuationResult", "Event", "LocatedEvent", "Stop"]

Monitor = Callable[[ContinuationPoint], Any]


class PseudoArclength:
    """The algorithm on one problem: build once, follow as many branches as needed."""

    def __init__(self, problem: ContinuationProblem,
                 options: ContinuationOptions = ContinuationOptions()) -> None:
        self.problem = problem
        self.scale = problem.scale
        self.options = options
        self.evaluations = 0
        self.residual_evaluations = 0  # of R alone (problem.residual), by chord steps
        self.message = ""
        self.status = ""
        self.bound: tuple[int, float] | None = None

    # -- building blocks --------------------------------------------------------------------
    def _eval(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.evaluations += 1
        try:
            r, J = self.problem.evaluate(z * self.scale)
        except np.linalg.LinAlgError:
            # the problem cannot be evaluated here (a defining system whose bordered matrix
            # is singular or not finite at a diverged iterate): a non-finite residual, which
            # fails the corrector and shortens the step, as any failed correction does
            n = self.problem.size
            return np.full(n - 1, np.nan), np.full((n - 1, n), np.nan)
        return np.asarray(r, dtype=float).ravel(), np.asarray(J, dtype=float) * self.scale

    def _residual(self, z: np.ndarray) -> np.ndarray:
        self.residual_evaluations += 1
        try:
            r = self.problem.residual(z * self.scale)
        except np.linalg.LinAlgError:  # as in _eval
            return np.full(self.problem.size - 1, np.nan)
        return np.asarray(r, dtype=float).ravel()

    @staticmethod
    def _null_vector(Jz: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
        return PseudoArclength._tangent(Jz, previous)[0]

    @staticmethod
    def _tangent(Jz: np.ndarray, previous: np.ndarray | None
                 ) -> tuple[np.ndarray, "_Bordered | None"]:
        """The unit null vector of Jz oriented along ``previous``, and the factors of
        [Jz; previous] where it came from them (the next corrector's chord matrix), else None."""
        if previous is not None:
            # [J; t_prev] t = [0; 1]: the null vector with t_prev . t = 1 > 0, one LU instead
            # of a full QR; QR only if the previous tangent is (nearly) normal to the new one
            chord = _Bordered.of(Jz, previous)
            if chord is not None:
                norm = float(np.linalg.norm(chord.u))
                if np.isfinite(norm) and 0.0 < norm < 1e8:
                    return chord.u / norm, chord
        Q, _ = scipy.linalg.qr(Jz.T, mode="full", check_finite=False)
        t = Q[:, -1]
        if previous is not None and t @ previous < 0:
            t = -t
        return t, None

    def tangent(self, y: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
        """Unit tangent (scaled) at a point, oriented along ``previous`` if given."""
        _, Jz = self._eval(np.asarray(y, float) / self.scale)
        return self._null_vector(Jz, previous)

    def correct(self, z_pred: np.ndarray, normal: np.ndarray, chord: "_Bordered | None" = None
                ) -> tuple[np.ndarray, int, float, np.ndarray] | None:
        """Newton on [R(z); normal . (z - z_pred)] = 0; (z, iterations, |R|, J_z) or None.
        With ``chord`` (the LU of a nearby point's bordered matrix) and the problem's
        ``residual``, chord steps on it (:func:`continuation.newton.chord_newton`)."""
        def bordered(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            r, Jz = self._eval(z)
            return np.append(r, normal @ (z - z_pred)), np.vstack([Jz, normal])

        # the hyperplane row is linear and holds from the start: |R| alone decides
        if chord is not None and self.problem.residual is not None:
            def residual(z: np.ndarray) -> np.ndarray:
                return np.append(self._residual(z), normal @ (z - z_pred))

            it = chord_newton(residual, bordered, z_pred, self.options.tol,
                              2 * self.options.max_corrections, chord, norm_rows=-1)
        else:
            it = newton(bordered, z_pred, self.options.tol, self.options.max_corrections,
                        norm_rows=-1)
        if not it.converged:
            return None
        return it.x, it.iterations, it.norm, it.jacobian[:-1]

    def correct_fixed(self, y: np.ndarray, index: int | None = None
                      ) -> tuple[np.ndarray, int, float] | None:
        """Newton in the other unknowns with coordinate ``index`` (default: the parameter) held
        at its value in ``y`` (the start and landing points); (y, iterations, |R|) or None."""
        j = self.problem.parameter if index is None else index % self.problem.size
        keep = np.arange(self.problem.size) != j
        z0 = np.asarray(y, float) / self.scale

        def fixed(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            z = z0.copy()
            z[keep] = x
            r, Jz = self._eval(z)
            return r, Jz[:, keep]

        it = newton(fixed, z0[keep], self.options.tol, self.options.max_corrections + 3,
                    lstsq=True)
        if not it.converged:
            return None
        z = z0.copy()
        z[keep] = it.x
        return z * self.scale, it.iterations, it.norm

    # -- one branch -------------------------------------------------------------------------
    def follow(self, y0: np.ndarray, direction: float = 1.0, tangent: np.ndarray | None = None,
               step: float | None = None) -> Iterator[ContinuationPoint]:
        """Yield the points of the branch through the solution ``y0`` until a coordinate leaves
        its bounds (the last point lands on the bound), the step falls below ``min_step``, or
        ``max_points`` are recorded; :attr:`status` and :attr:`message` then say which.

        The start tangent is oriented along ``tangent`` (scaled, e.g. a bifurcating direction) if
        given, else so that the parameter moves with the sign of ``direction``. The caller may
        stop the iteration at any point.
        """
        o, pb = self.options, self.problem
        jp = pb.parameter
        self.status, self.message, self.bound = "", "", None
        y0 = np.asarray(y0, dtype=float)
        r0, Jz0 = self._eval(y0 / self.scale)
        norm0 = float(np.max(np.abs(r0))) if r0.size else 0.0
        if not norm0 <= o.tol:
            self.status = BAD_START
            self.message = f"the start point is not a solution (|R| = {norm0:.3g} > tol {o.tol:g})"
            return
        if tangent is None:
            t = self._null_vector(Jz0, None)
            if t[jp] * direction < 0:
                t = -t
            chord = _Bordered.of(Jz0, t)
        else:
            t, chord = self._tangent(Jz0, np.asarray(tangent, float))
        z = y0 / self.scale
        s = 0.0
        count = 1
        yield ContinuationPoint(y0.copy(), t.copy(), 0, norm0, s, Jz0 / self.scale)
        h = o.step if step is None else float(step)
        behind: tuple[np.ndarray, np.ndarray, float] | None = None  # the last point, its chord
        cubic = True  # this step's next try may use the cubic (not after one it failed)
        box = {j: (lo / self.scale[j], hi / self.scale[j]) for j, (lo, hi) in pb.bounds.items()}
        while count < o.max_points:
            checkpoint()
            pred = z + h * t
            predicted = False
            if behind is not None and cubic and pb.residual is not None:
                z_b, t_b, a = behind
                guess = _hermite(z_b, t_b, z, t, a, a + h)
                # the hyperplane stays through z + h t, normal to t: the step is still h
                guess += (h - float(t @ (guess - z))) * t
                if float(np.linalg.norm(guess - pred)) <= 0.25 * h:
                    pred, predicted = guess, True
            solver = None if chord is None or pb.residual is None else chord.normal(t)
            trial = self.correct(pred, t, solver)
            reason = ""
            if trial is None:
                reason = "corrector failed"
            else:
                z_new, k, norm, Jz = trial
                t_new, chord_new = self._tangent(Jz, t)
                angle = float(np.arccos(np.clip(t @ t_new, -1.0, 1.0)))
                moved = float(np.linalg.norm(z_new - pred)) / h
                if angle > o.max_angle and h > o.corner_step:
                    reason = f"tangent turned {angle:.3g} rad"
                elif moved > o.max_displacement:
                    reason = f"corrector moved {moved:.3g} steps"
            if reason and predicted and not reason.startswith("tangent"):
                cubic = False  # the cubic's fault, perhaps (not the turn): the tangent, same h
                continue
            if reason:
                if h <= o.min_step:
                    self.status = MIN_STEP
                    self.message = f"step at its minimum {o.min_step:g} at {pb.name(jp)} = " \
                                   f"{z[jp] * self.scale[jp]:.8g} ({reason})"
                    return
                h = max(o.min_step, 0.5 * h)
                continue
            crossed = _first_crossing(z, z_new, box)
            if crossed is not None:  # crossed a bound: land on it and stop
                j, bound, frac = crossed
                guess = (z + frac * (z_new - z)) * self.scale
                guess[j] = bound * self.scale[j]
                landed = self.correct_fixed(guess, j)
                if landed is not None:
                    y_end, k_end, norm_end = landed
                    t_end = self.tangent(y_end, t)
                    s += float(np.linalg.norm(y_end / self.scale - z))
                    yield ContinuationPoint(y_end, t_end, k_end, norm_end, s)
                    self.status, self.bound = REACHED_BOUND, (j, bound * self.scale[j])
                    self.message = f"reached {pb.name(j)} = {bound * self.scale[j]:.8g}"
                    return
                if h <= o.min_step:
                    self.status = MIN_STEP
                    self.message = f"could not land on {pb.name(j)} = " \
                                   f"{bound * self.scale[j]:.8g}"
                    return
                h = max(o.min_step, 0.5 * h)
                continue
            a = float(np.linalg.norm(z_new - z))
            s += a
            behind, cubic = (z, t, a), True
            z, t, chord = z_new, t_new, chord_new
            count += 1
            yield ContinuationPoint(z * self.scale, t.copy(), k, norm, s, Jz / self.scale)
            target = o.target_corrections if solver is None else o.target_chord_steps
            factor = min(o.growth, np.sqrt(target / max(k, 1)),
                         0.5 * o.max_angle / max(angle, 1e-12))
            h = float(np.clip(h * max(factor, 0.5), o.min_step, o.max_step))
        self.status = MAX_POINTS
        self.message = f"stopped after {count} points (max_points)"

    def locate(self, a: ContinuationPoint, b: ContinuationPoint,
               test: Callable[[ContinuationPoint], float], g_a: float, g_b: float,
               xtol: float = 1e-9, max_iter: int = 30) -> ContinuationPoint | None:
        """The point between ``a`` and ``b`` where the continuous ``test`` changes sign (g_a,
        g_b its values there), by Brent's method (scipy.optimize.brentq) in the step length
        from ``a`` along its tangent, to a bracket of ``xtol``; every trial point is corrected
        onto the branch. Where a trial's corrector fails: the last trial point, or None if it
        was the first. Brent's inverse interpolation takes fewer trials than the Illinois
        regula falsi it replaced (Fig. 14's default curve: 137 against 179 for its 18 events,
        the special points within 4e-11 in Omega, measured).

        A test that jumps instead of passing through zero (Floquet multipliers whose selection
        changes between the two points) is recognised once the bracket is below 1e-4 of the
        step while |g| summed over its two ends is still above a tenth of |g_a| + |g_b| (for a
        continuous test that takes a slope a thousand times its mean over the step): the trial
        there is returned, for the event's ``confirm`` to reject, instead of bisecting down to
        ``xtol`` (such an event on the 10-inertia chain took 30 trials, each a Hill
        eigenproblem of 136 ms; a jump now takes 12-14, tests/test_pseudo_arclength.py)."""
        h_b = float(a.tangent @ ((b.y - a.y) / self.scale))
        if not h_b > 0 or not g_a * g_b < 0:
            return None
        za, zb = a.y / self.scale, b.y / self.scale
        span = float(np.linalg.norm(zb - za))
        # the chord matrix is an LU more: only where chord steps will use it
        chord = None if a.jacobian is None or self.problem.residual is None else \
            _Bordered.of(a.jacobian * self.scale, a.tangent)
        trials: dict[float, ContinuationPoint] = {}
        values: dict[float, float] = {0.0: g_a, h_b: g_b}
        last: list[ContinuationPoint] = []
        floor = 0.1 * (abs(g_a) + abs(g_b))

        def g(h: float) -> float:
            if h in values:
                return values[h]
            pred = za + h * a.tangent
            if self.problem.residual is not None:
                # the cubic through both ends, moved onto the hyperplane h along a's tangent
                pred = _hermite(za, a.tangent, zb, b.tangent, span, h * span / h_b)
                pred += (h - float(a.tangent @ (pred - za))) * a.tangent
            trial = self.correct(pred, a.tangent, chord)
            if trial is None:
                raise _TrialFailed
            z, k, norm, Jz = trial
            pt = ContinuationPoint(z * self.scale, self._null_vector(Jz, a.tangent), k, norm,
                                   a.arclength + h, Jz / self.scale)
            trials[h] = pt
            last[:] = [pt]
            values[h] = value = float(test(pt))
            hs = sorted(values)
            for lo, hi in zip(hs, hs[1:]):
                g_lo, g_hi = values[lo], values[hi]
                if g_lo * g_hi < 0 and hi - lo <= 1e-4 * h_b and \
                        abs(g_lo) + abs(g_hi) > floor:
                    raise _TrialFailed  # a jump: the last trial is at it
            return value

        try:
            h = scipy.optimize.brentq(g, 0.0, h_b, xtol=xtol, maxiter=max_iter,
                                      full_output=True, disp=False)[0]
        except _TrialFailed:
            return last[0] if last else None
        if h in trials:
            return trials[h]
        return last[0] if last else None

    # -- a branch with events ---------------------------------------------------------------
    def run(self, y0: np.ndarray, *, direction: float = 1.0, tangent: np.ndarray | None = None,
            step: float | None = None, monitor: Monitor | None = None,
            events: Sequence[Event] = (), stop: Callable[[ContinuationResult], Stop | None]
            | None = None, callback: Callable[[ContinuationResult], None] | None = None,
            exact: Monitor | None = None,
            ends: Callable[[ContinuationPoint, ContinuationPoint], tuple[Any, Any]] | None
            = None) -> ContinuationResult:
        """Follow one branch (as :meth:`follow`) and return it as a result.

        monitor : computed at every recorded point and at every trial point of an event that
            uses it, stored as ``point.data`` (e.g. Floquet multipliers).
        exact : where ``monitor`` is a screen (:mod:`continuation.screen`), the monitor that
            decides events: at a sign change of a test that uses the data, both points get
            ``exact``'s data (it returns a point's data if that is exact already) and the tests
            are read again; the change is located with ``exact`` at every trial point.
        ends : (a, b) -> the data of both ends of such a sign change, where reading each end by
            ``exact`` alone could leave them of two methods (Screen.ends); default ``exact`` at
            each.
        events : test functions; each sign change between consecutive points is located and
            confirmed (:class:`Event`), in the order given.
        stop : called with the result after each point, before the events of the segment to
            it are located; a :class:`Stop` ends the branch (status STOPPED), after those
            events, or without them where it drops the point (the segment leaves the branch:
            on a period-doubled branch's return to its parent, Fig. 14's default curve located
            two folds there that the stop then discarded: 32 of its 125 event trials).
        callback : called with the result after each point (progress).
        """
        result = ContinuationResult()
        evals0, residuals0 = self.evaluations, self.residual_evaluations
        previous: list[float] | None = None
        points = result.points
        for cp in self.follow(y0, direction, tangent, step):
            if monitor is not None:
                cp.data = monitor(cp)
            points.append(cp)
            if len(points) > 2:
                points[-3].jacobian = None  # only the last two are needed (memory on chains)
            values = [float(ev.test(cp)) for ev in events]
            halt = stop(result) if stop is not None else None
            if halt is not None and halt.drop:  # the segment leaves the branch: no events on it
                points.pop()
                result.status, result.message = STOPPED, halt.message
                break
            if previous is not None and exact is not None and \
                    any(ev.uses_data and g_a * g_b < 0
                        for ev, g_a, g_b in zip(events, previous, values)):
                if ends is not None:
                    points[-2].data, cp.data = ends(points[-2], cp)
                else:
                    for pt in points[-2:]:
                        pt.data = exact(pt)
                previous = [float(ev.test(points[-2])) for ev in events]
                values = [float(ev.test(cp)) for ev in events]
            if previous is not None:
                for ev, g_a, g_b in zip(events, previous, values):
                    if g_a * g_b < 0:
                        self._event(result, ev, points[-2], cp, g_a, g_b,
                                    monitor if exact is None else exact)
            previous = values
            if halt is not None:
                result.status, result.message = STOPPED, halt.message
                break
            if callback is not None:
                callback(result)
        else:
            result.status, result.message = self.status, self.message
            result.bound = self.bound
        result.evaluations = self.evaluations - evals0
        result.residual_evaluations = self.residual_evaluations - residuals0
        return result

    def _event(self, result: ContinuationResult, ev: Event, a: ContinuationPoint,
               b: ContinuationPoint, g_a: float, g_b: float, monitor: Monitor | None) -> None:
        def test(pt: ContinuationPoint) -> float:
            if ev.uses_data and monitor is not None:
                pt.data = monitor(pt)
            return float(ev.test(pt))

        found = None
        try:
            cheap = ev.locator(a, b) if ev.locator is not None else None
        except NotACrossing:
            result.unconfirmed[ev.name] = result.unconfirmed.get(ev.name, 0) + 1
            return
        if cheap is not None:
            try:
                found = self.locate(a, b, *cheap)
            except LocatorFailed:
                cheap = None
        if cheap is None:
            found = self.locate(a, b, test, g_a, g_b)
        located = found is not None
        if found is None:
            found = a if abs(g_a) < abs(g_b) else b
        if found.data is None and monitor is not None:
            found.data = monitor(found)
        detail = ""
        if ev.confirm is not None:
            verdict, count = ev.confirm(found)
            if verdict is None:
                if count:
                    result.unconfirmed[ev.name] = result.unconfirmed.get(ev.name, 0) + 1
                return
            detail = verdict
        result.events.append(LocatedEvent(ev.name, len(result.points) - 2, found, located,
                                          detail))


class _Bordered:
    """The LU factors of a bordered matrix [J; row] with u = [J; row]^-1 e_n, solving
    [J; normal] x = b for another last row (Sherman-Morrison: one product more per solve).
    The tangent's system [J; t_prev] t = e_n is one such, factorised already: the next step's
    corrector, normal to t = u / |u|, takes its chord steps on it (the last row t_prev instead
    of t would leave a part of the error of the size of the tangent's turn in each step)."""

    __slots__ = ("factors", "row", "u", "d", "c")

    def __init__(self, factors: Factors, row: np.ndarray, u: np.ndarray) -> None:
        self.factors, self.row, self.u = factors, row, u
        self.d: np.ndarray | None = None
        self.c = 1.0

    @classmethod
    def of(cls, J: np.ndarray, row: np.ndarray) -> "_Bordered | None":
        factors = Factors.of(np.vstack([J, row]))
        if factors is None:
            return None
        return cls(factors, row, factors.solve(np.append(np.zeros(J.shape[0]), 1.0)))

    def normal(self, n: np.ndarray) -> "_Bordered | None":
        """The same factors solving with the last row ``n`` (None where that is singular)."""
        d = n - self.row
        c = 1.0 + float(d @ self.u)
        if not abs(c) > 1e-8:
            return None
        out = _Bordered(self.factors, self.row, self.u)
        out.d, out.c = d, c
        return out

    def solve(self, b: np.ndarray) -> np.ndarray:
        y = self.factors.solve(b)
        if self.d is None:
            return y
        return y - self.u * (float(self.d @ y) / self.c)


class _TrialFailed(Exception):
    """A trial point of :meth:`PseudoArclength.locate` whose corrector did not converge, or
    at which the test is seen to jump."""


def _hermite(z0: np.ndarray, t0: np.ndarray, z1: np.ndarray, t1: np.ndarray, span: float,
             s: float) -> np.ndarray:
    """The cubic through z0 (at arc length 0) and z1 (at ``span``) with the unit tangents t0
    and t1 there, at arc length s (beyond ``span``: an extrapolation)."""
    u = s / span
    u2, u3 = u * u, u * u * u
    return (2 * u3 - 3 * u2 + 1) * z0 + ((u3 - 2 * u2 + u) * span) * t0 + \
        (3 * u2 - 2 * u3) * z1 + ((u3 - u2) * span) * t1


def _first_crossing(z: np.ndarray, z_new: np.ndarray,
                    box: dict[int, tuple[float, float]]) -> tuple[int, float, float] | None:
    """The first bound that the step z -> z_new crosses: (coordinate, bound, fraction)."""
    best = None
    for j, (lo, hi) in box.items():
        if lo <= z_new[j] <= hi:
            continue
        bound = lo if z_new[j] < lo else hi
        frac = (bound - z[j]) / (z_new[j] - z[j])
        if best is None or frac < best[2]:
            best = (j, bound, frac)
    return best


def fold_event(problem: ContinuationProblem, name: str = "fold") -> Event:
    """Turning points in the continued parameter: its tangent component changes sign."""
    j = problem.parameter
    return Event(name, lambda pt: float(pt.tangent[j]), uses_data=False)


def continuation(problem: ContinuationProblem, y0: np.ndarray,
                 options: ContinuationOptions = ContinuationOptions(), **kw: Any
                 ) -> ContinuationResult:
    """Follow the branch of ``problem`` through the solution ``y0``: the one-call form of
    :meth:`PseudoArclength.run` (same keywords)."""
    return PseudoArclength(problem, options).run(y0, **kw)


def branch_from(algorithm: PseudoArclength, y: np.ndarray, direction: np.ndarray,
                step: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Branch switching: the first point of a new branch from the point ``y`` (a special point
    of a result, possibly re-embedded by the caller) a scaled step along ``direction``
    (unscaled, e.g. the critical eigenvector), corrected on the hyperplane normal to it.
    Returns (y1, scaled unit direction) for :meth:`PseudoArclength.run`'s ``tangent``, or None
    if the corrector failed."""
    t = np.asarray(direction, dtype=float) / algorithm.scale
    t = t / np.linalg.norm(t)
    trial = algorithm.correct(np.asarray(y, float) / algorithm.scale + step * t, t)
    if trial is None:
        return None
    return trial[0] * algorithm.scale, t
