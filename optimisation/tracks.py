"""Features of the response followed from design to design by Newton, with their exact
derivatives in the design variables: the inner evaluations of the optimisation.

A track belongs to one load case and one branch period q and follows one of:

- the highest value of a measure on a stretch of a branch inside a band (:class:`BandTrack`):
  an interior peak, on the peak system of :class:`clearance_hbm.peaks.PeakSystem`
  (R = 0, grad_z J = R_z' lambda / s), or, when the peak has moved out of the band, the value
  at the band edge it left by (a point at fixed w on the branch; while the measure rises
  towards the edge the edge is the stretch's maximum). The two switch into each other where
  the peak crosses the edge, so the tracked value is continuous in the design;
- a measure at one frequency on one branch (:class:`PointTrack`);
- the static torque margin of a clearance's mean point to a stage boundary
  (:class:`StaticTrack`).

Derivatives (P = dp/dmu, :meth:`optimisation.problem.DesignProblem.directions`):

    peak:   dJ*/dmu = L_p P with L = J - lambda' R / s      (the adjoint of the peak system)
    point:  dJ/dmu  = (J_p - nu' R_p) P,   R_a' nu = J_a     (the adjoint at fixed w)
    static: dm/dmu  = (m_p - nu' G_p) P,   G_x' nu = m_x     (G(x, p) = 0 the statics)

and the unknowns' own derivatives dx/dmu = -F_x^-1 F_p P predict the next design's solution
(a first-order step), from which Newton starts. A Newton that fails from the prediction is
retried from the previous solution, then in 2 and 4 substeps of the design change; a
solution that jumps (moves more than a quarter of the coefficients' size away from the
prediction: another coexisting solution) is refused like a failure. A peak is kept only while
it is a strict maximum along the branch, t' (d2L/dz2) t < 0 for the branch tangent t (R_z t =
0). Where Newton lands on a minimum instead, the peak has split in two (max -> max, min, max):
both are looked for either side along the branch and the higher continues the track. Where
the feature cannot be solved (a peak merged with its neighbouring minimum, or Newton fails)
a maximum reports the nearest solved value, frozen, with zero gradient; a point at a fixed
frequency (where a fold has taken the branch's crossing away) is dropped; the next full
response decides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np

from clearance_hbm.peaks import PeakSystem
from continuation.newton import newton
from formulation.equations import column, symbols
from formulation.initial_guess import mean_point
from formulation.measures import Measure, parse_measure
from formulation.residual import HBSettings, build_residual, residual_key

from .problem import DesignProblem

PEAK, LOW_EDGE, HIGH_EDGE, POINT, STATIC = "peak", "low_edge", "high_edge", "point", "static"
NEWTON_TOL = 1e-10
NEWTON_ITERATIONS = 12  # from a first-order prediction Newton takes 2-5
JUMP = 0.25  # largest accepted distance from the prediction, relative to the coefficients


@dataclass
class State:
    """A track's solution at one design: unknowns ``x`` ([a, w, lambda] of a peak, a of a
    point, the statics' x), what it is (``mode``), the value and its gradient dJ/dmu, and
    dx/dmu for the next prediction."""

    mu: np.ndarray
    x: np.ndarray
    mode: str
    omega: float
    value: float
    grad: np.ndarray
    dx: np.ndarray
    slope: float = math.nan  # dJ/dw along the branch at a point (at fixed w)
    detail: str = ""
    frozen: bool = False  # not solved here: the nearest solved state's value, no gradient


_MEASURE_DERIVATIVES: dict[tuple, ca.Function] = {}


def measure_derivatives(measure: Measure, key: tuple) -> ca.Function:
    """(a, w, p) -> J, dJ/da, dJ/dw, dJ/dp of a measure, exact (cached by structure)."""
    k = (key, measure.name)
    if k not in _MEASURE_DERIVATIVES:
        a = ca.MX.sym("a", measure.nvar)
        w = ca.MX.sym("w")
        p = ca.MX.sym("p", measure.parameter_values.size)
        J = measure.parametric(a, w, p)
        _MEASURE_DERIVATIVES[k] = ca.Function(
            "measure_derivatives", [a, w, p],
            [J, ca.jacobian(J, a), ca.jacobian(J, w), ca.jacobian(J, p)])
    return _MEASURE_DERIVATIVES[k]


class Track:
    """Common machinery: the load case's residual and measure at one discretisation, the
    memory of solved states, prediction, retries and substeps."""

    kind = ""
    #: where the feature cannot be solved: keep the nearest solved value (a maximum: the row
    #: must not vanish from the NLP) or drop the row (a value at a fixed frequency: a lower
    #: bound of the maximum, or a constraint on a solution that no longer exists there)
    freeze = True

    def __init__(self, problem: DesignProblem, case: int, settings: HBSettings,
                 measure: str | None) -> None:
        self.problem, self.case, self.settings = problem, case, settings
        model = problem.case_model(case)
        self.P = problem.directions(case)
        self.memory: list[State] = []
        self.failures: list[np.ndarray] = []
        self.state: State | None = None
        self.info: dict = {}
        if measure is not None:
            self.hb = build_residual(model, settings)
            self.nvar = self.hb.nvar
            self.measure = parse_measure(measure, model, settings)
            self.J = measure_derivatives(self.measure, residual_key(model, settings))
            self.s = self.hb.residual_scale(self.hb.parameter_vector(model))

    # -- design to design ----------------------------------------------------------------------
    def evaluate(self, mu: np.ndarray) -> State | None:
        """The state at design ``mu``. Where the feature cannot be solved (it has vanished,
        or Newton fails) the state of a maximum is ``frozen``: the nearest solved design's
        value with a zero gradient, so that the NLP neither loses the row nor follows a false
        slope; a point at a fixed frequency is dropped (None; see :attr:`freeze`). The next
        full response decides."""
        mu = np.asarray(mu, float)
        for st in self.memory:
            if np.array_equal(st.mu, mu):
                self.state = st
                return st
        if not self.memory:
            return None
        distance = lambda m: float(np.sum(self._scaled(m - mu) ** 2))  # noqa: E731
        base = min(self.memory, key=lambda st: distance(st.mu))
        if self.failures and min(distance(m) for m in self.failures) < distance(base.mu):
            # nearer to where it was lost than to where it was solved
            self.state = self._frozen(base, mu) if self.freeze else None
            return self.state
        out = self._safe(base, mu)
        for n in (2, 4):
            if out is not None:
                break
            st: State | None = base
            for k in range(1, n + 1):
                st = self._safe(st, base.mu + (mu - base.mu) * k / n)
                if st is None:
                    break
            out = st
        if out is not None:
            self._remember(out)
        else:
            self.failures.append(mu.copy())
            out = self._frozen(base, mu) if self.freeze else None
        self.state = out
        return out

    @staticmethod
    def _frozen(base: State, mu: np.ndarray) -> State:
        return State(mu.copy(), base.x, base.mode, base.omega, base.value,
                     np.zeros_like(base.grad), np.zeros_like(base.dx), base.slope,
                     "not solved here (vanished or Newton failed): value frozen", True)

    def _scaled(self, dmu: np.ndarray) -> np.ndarray:
        return dmu / (self.problem.upper - self.problem.lower)

    def _remember(self, st: State) -> None:
        self.memory.append(st)
        if len(self.memory) > 64:
            self.memory.pop(0)

    def _safe(self, base: State, mu: np.ndarray) -> State | None:
        try:
            return self._advance(base, mu)
        except np.linalg.LinAlgError:  # a singular Jacobian at the solution (a fold there)
            return None

    def _advance(self, base: State, mu: np.ndarray) -> State | None:
        raise NotImplementedError

    def start(self, state: State) -> None:
        self.memory = [state]
        self.state = state

    # -- points at fixed frequency ---------------------------------------------------------------
    def _point_solve(self, a0: np.ndarray, w: float, p: np.ndarray,
                     iterations: int = NEWTON_ITERATIONS) -> np.ndarray | None:
        RJ, s = self.hb.RJ, self.s

        def fun(a: np.ndarray):
            r, Ja, _ = RJ(a, w, p)
            return np.asarray(r, float).ravel() / s, np.asarray(Ja, float) / s
        it = newton(fun, a0, NEWTON_TOL, iterations)
        return it.x if it.converged else None

    def _point_state(self, a: np.ndarray, w: float, mu: np.ndarray, p: np.ndarray,
                     mode: str) -> State:
        R, Ra, Rw, Rp = (np.asarray(v, float) for v in self.hb.RJp(a, w, p))
        J, Ja, Jw, Jp = (np.asarray(v, float) for v in self.J(a, w, p))
        Ja, Jp = Ja.ravel(), Jp.ravel()
        nu = np.linalg.solve(Ra.T, Ja)
        grad = (Jp - nu @ Rp) @ self.P
        dx = -np.linalg.solve(Ra, Rp @ self.P)
        slope = float(Ja @ -np.linalg.solve(Ra, Rw.ravel()) + Jw.item())
        return State(mu.copy(), a.copy(), mode, float(w), J.item(), grad, dx, slope)

    def _jumped(self, x: np.ndarray, pred: np.ndarray) -> bool:
        n = self.nvar
        size = max(float(np.max(np.abs(pred[:n]))), 1e-12)
        return float(np.max(np.abs(x[:n] - pred[:n]))) > JUMP * size


class PointTrack(Track):
    """A measure at the fixed frequency ``omega`` on one branch (a constraint at a frequency:
    one track per branch crossing)."""

    kind = POINT
    freeze = False

    def __init__(self, problem: DesignProblem, case: int, settings: HBSettings, measure: str,
                 omega: float, a0: np.ndarray, mu: np.ndarray) -> None:
        super().__init__(problem, case, settings, measure)
        self.omega = float(omega)
        p = problem.p_at(case, mu)
        a = self._point_solve(np.asarray(a0, float).ravel(), self.omega, p, 30)
        try:
            if a is not None:
                self.start(self._point_state(a, self.omega, np.asarray(mu, float), p, POINT))
        except np.linalg.LinAlgError:
            pass  # a fold exactly at omega: not tracked

    def _advance(self, base: State, mu: np.ndarray) -> State | None:
        p = self.problem.p_at(self.case, mu)
        pred = base.x + base.dx @ (mu - base.mu)
        for a0 in (pred, base.x):
            a = self._point_solve(a0, self.omega, p)
            if a is not None and not self._jumped(a, pred):
                return self._point_state(a, self.omega, mu, p, POINT)
        return None


class BandTrack(Track):
    """The highest value of a measure on one stretch of a branch inside ``band``: a peak, or a
    band edge while the peak is outside (see the module docstring)."""

    kind = PEAK

    def __init__(self, problem: DesignProblem, case: int, settings: HBSettings, measure: str,
                 band: tuple[float, float], mu: np.ndarray, *, peak: np.ndarray | None = None,
                 edge: tuple[str, np.ndarray] | None = None) -> None:
        super().__init__(problem, case, settings, measure)
        model = problem.case_model(case)
        self.system = PeakSystem(model, settings, self.measure)
        self.band = band
        mu = np.asarray(mu, float)
        p = problem.p_at(case, mu)
        st = None
        try:
            if peak is not None:  # coefficients and w of a located peak
                x = self._peak_solve(self._peak_start(peak[:-1], float(peak[-1]), p), p, 30)
                st = None if x is None else self._peak_state(x, mu, p)
            elif edge is not None:
                mode, a0 = edge
                w = band[0] if mode == LOW_EDGE else band[1]
                a = self._point_solve(np.asarray(a0, float), w, p, 30)
                st = None if a is None else self._point_state(a, w, mu, p, mode)
        except np.linalg.LinAlgError:
            st = None
        if st is not None:
            self.start(st)

    # -- the peak system at a given p --------------------------------------------------------------
    def _peak_start(self, a: np.ndarray, w: float, p: np.ndarray) -> np.ndarray:
        """[a, w, lambda] with lambda from least squares of R_z' lambda / s = grad_z J."""
        _, Ra, Rw = self.hb.RJ(a, w, p)
        A = np.hstack([np.asarray(Ra, float), np.asarray(Rw, float)]) / self.s
        _, Ja, Jw, _ = self.J(a, w, p)
        g = np.append(np.asarray(Ja, float).ravel(), float(Jw))
        lam = np.linalg.lstsq(A.T, g, rcond=None)[0]
        return np.concatenate([np.asarray(a, float).ravel(), [w], lam])

    def _peak_solve(self, x0: np.ndarray, p: np.ndarray,
                    iterations: int = NEWTON_ITERATIONS) -> np.ndarray | None:
        it = newton(lambda x: self.system.evaluate(x, p), x0, NEWTON_TOL, iterations)
        return it.x if it.converged else None

    def _peak_state(self, x: np.ndarray, mu: np.ndarray, p: np.ndarray) -> State | None:
        """The state of a solution of the peak system, or None unless it is a strict maximum
        along the branch."""
        n = self.nvar
        _, Fx = self.system.evaluate(x, p)
        Rz, Hz = Fx[:n, : n + 1], Fx[n:, : n + 1]
        t = np.linalg.svd(Rz)[2][-1]  # the branch tangent: R_z t = 0
        curvature = float(t @ Hz @ t)
        if not curvature < 0.0:
            return None
        Fp, Lp = self.system.parameter_derivative(x, p)
        J = float(self.J(x[:n], x[n], p)[0])
        return State(mu.copy(), x.copy(), PEAK, float(x[n]), J, Lp @ self.P,
                     -np.linalg.solve(Fx, Fp @ self.P),
                     detail=f"curvature along the branch {curvature:.6g}")

    def _split(self, x: np.ndarray, mu: np.ndarray, p: np.ndarray) -> State | None:
        """Newton from the peak went to a minimum along the branch: the peak has split into
        two maxima either side of it (max -> max, min, max). Look for them along the branch
        tangent, a growing share of w either side; the higher one continues the track (the
        stretch's maximum stays continuous, its lower neighbour waits for the next full
        response)."""
        n, (lo, hi) = self.nvar, self.band
        _, Fx = self.system.evaluate(x, p)
        t = np.linalg.svd(Fx[:n, : n + 1])[2][-1]
        w = float(x[n])
        if abs(t[n]) < 1e-12:
            return None
        found: list[State] = []
        for share in (0.005, 0.01, 0.02, 0.04):
            for side in (1.0, -1.0):
                dw = side * share * w
                z = x[: n + 1] + t * (dw / t[n])
                y = self._peak_solve(self._peak_start(z[:n], float(z[n]), p), p)
                if y is None or not lo <= y[n] <= hi or side * (y[n] - w) < 0.2 * share * w:
                    continue
                st = self._peak_state(y, mu, p)
                if st is not None:
                    found.append(st)
            if found:
                break
        return max(found, key=lambda st: st.value) if found else None

    # -- design to design ----------------------------------------------------------------------
    def _advance(self, base: State, mu: np.ndarray) -> State | None:
        p = self.problem.p_at(self.case, mu)
        pred = base.x + base.dx @ (mu - base.mu)
        if base.mode == PEAK:
            return self._from_peak(base, pred, mu, p)
        return self._from_edge(base, pred, mu, p)

    def _from_peak(self, base: State, pred: np.ndarray, mu: np.ndarray,
                   p: np.ndarray) -> State | None:
        n, (lo, hi) = self.nvar, self.band
        for x0 in (pred, base.x):
            x = self._peak_solve(x0, p)
            if x is not None and not self._jumped(x, pred):
                break
        else:
            return None
        w = float(x[n])
        if lo <= w <= hi:
            return self._peak_state(x, mu, p) or self._split(x, mu, p)
        # the peak has left the band: its stretch's maximum is now at the edge it crossed
        mode, edge = (HIGH_EDGE, hi) if w > hi else (LOW_EDGE, lo)
        a = self._point_solve(x[:n], edge, p)
        if a is None or self._jumped(a, x):
            return None
        st = self._point_state(a, edge, mu, p, mode)
        rising = st.slope >= 0.0 if mode == HIGH_EDGE else st.slope <= 0.0
        return st if rising else None

    def _from_edge(self, base: State, pred: np.ndarray, mu: np.ndarray,
                   p: np.ndarray) -> State | None:
        lo, hi = self.band
        edge = hi if base.mode == HIGH_EDGE else lo
        for a0 in (pred, base.x):
            a = self._point_solve(a0, edge, p)
            if a is not None and not self._jumped(a, pred):
                break
        else:
            return None
        st = self._point_state(a, edge, mu, p, base.mode)
        inward = st.slope < 0.0 if base.mode == HIGH_EDGE else st.slope > 0.0
        if not inward:
            return st
        # the measure now falls towards the edge: a peak has come into the band near it
        x = self._peak_solve(self._peak_start(a, edge, p), p)
        if x is not None and lo <= x[self.nvar] <= hi and not self._jumped(x, st.x):
            peak = self._peak_state(x, mu, p)
            if peak is not None:
                return peak
        st.detail += "; a peak inside the band near this edge was not located"
        return st


class StaticTrack(Track):
    """The torque margin of a clearance's static mean point to the boundary of a stage:

        first:            min(K_e alpha b_plus - T_e, T_e + K_e alpha b_minus)
        second_positive:  T_e - K_e alpha b_plus
        second_negative:  -T_e - K_e alpha b_minus

    with T_e = K_e f_s(u_e) the clearance's static torque at the mean point x_m (the minimum of
    the statics' convex potential, :func:`formulation.initial_guess.mean_point`). >= 0 means
    the mean point is in the stage (K_e f_s(+-b) = +-K_e alpha b: the stage boundary in torque).
    """

    kind = STATIC

    def __init__(self, problem: DesignProblem, case: int, clearance: int, stage: str,
                 mu: np.ndarray) -> None:
        super().__init__(problem, case, problem.settings, None)
        model = problem.case_model(case)
        p, named = symbols(model)
        eq = model.equations(named)
        n = eq.ndof
        x = ca.MX.sym("x", n)
        G = ca.mtimes(eq.K, x) - column(eq.mean_load, n)
        for c in eq.couplings:
            u = ca.dot(column(c.selector, n), x)
            G = G + column(c.direction, n) * c.stiffness * c.clearance.force(
                u, c.alpha, c.b_plus, c.b_minus)
        c = eq.couplings[clearance]
        u = ca.dot(column(c.selector, n), x)
        T = c.stiffness * c.clearance.force(u, c.alpha, c.b_plus, c.b_minus)
        side = c.clearance.one_sided
        if stage == "first":
            margins = ([c.stiffness * c.alpha * c.b_plus - T] if side != "minus" else []) + \
                      ([T + c.stiffness * c.alpha * c.b_minus] if side != "plus" else [])
        elif stage == "second_positive":
            margins = [T - c.stiffness * c.alpha * c.b_plus]
        else:
            margins = [-T - c.stiffness * c.alpha * c.b_minus]
        m = ca.vertcat(*margins)
        self.f = ca.Function("static_margin", [x, p],
                             [G, ca.jacobian(G, x), ca.jacobian(G, p), m, ca.jacobian(m, x),
                              ca.jacobian(m, p), T, u])
        self.clearance, self.stage = clearance, stage
        st = self._solve(np.asarray(mu, float))
        if st is not None:
            self.start(st)

    def _solve(self, mu: np.ndarray) -> State | None:
        model = self.problem.model_at(self.case, mu)
        x = np.asarray(mean_point(model)[0], float)
        p = self.problem.p_at(self.case, mu)
        G, Gx, Gp, m, mx, mp, T, u = (np.asarray(v, float) for v in self.f(x, p))
        k = int(np.argmin(m.ravel()))
        nu = np.linalg.lstsq(Gx.T, mx[k], rcond=None)[0]  # G_x is singular for alpha = 0
        grad = (mp[k] - nu @ Gp) @ self.P
        return State(mu.copy(), x, STATIC, math.nan, float(m.ravel()[k]), grad,
                     np.zeros((x.size, mu.size)),
                     detail=f"mean point {u.item():.6g}, static torque {T.item():.6g}")

    def _advance(self, base: State, mu: np.ndarray) -> State | None:
        return self._solve(mu)


def values_and_gradients(tracks: Sequence[Track], mu: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every track at ``mu``: values, gradients (rows) and which ones exist there."""
    n = np.asarray(mu).size
    v, D, ok = np.zeros(len(tracks)), np.zeros((len(tracks), n)), np.zeros(len(tracks), bool)
    for i, t in enumerate(tracks):
        st = t.evaluate(mu)
        if st is not None:
            v[i], D[i], ok[i] = st.value, st.grad, True
    return v, D, ok
