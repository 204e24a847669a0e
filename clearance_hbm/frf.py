"""Frequency-response curves: continuation of the harmonic balance in w with Hill stability,
located bifurcations and automatic switching onto period-doubled branches (Sections 3 and 5).

model -> residual Functions (formulation.residual) -> path following (continuation.
pseudo_arclength) with Floquet multipliers at every point (formulation.residual.hill and
continuation.floquet; Hill's full eigenproblem only where a cheaper method cannot vouch for its
verdict, continuation.screen) -> branch results (clearance_hbm.branch).

Special points are found from sign changes between successive points of three test functions and
then located by Brent's method along the branch (every trial corrected onto it; a period doubling
or Neimark-Sacker point on the one Hill exponent that crosses, followed from a bracketing point:
:meth:`_Tracer.critical_locator`):

- fold: the w-component of the tangent (a turning point of the curve);
- period doubling: prod_i (mu_i + 1), real because the multipliers come in conjugate pairs; it
  changes sign when one real multiplier passes -1;
- Neimark-Sacker: prod_(i<j) (mu_i mu_j - 1), zero when a complex pair sits on the unit circle
  (multi-DOF only: with one DOF mu_1 mu_2 = exp(-C/I T) < 1 always). It also vanishes for a
  real pair with mu_i mu_j = 1 (a neutral saddle), so a located zero is kept only if the pair is
  complex there.

At a period doubling of a period-q branch the period-2q branch is started from the bifurcation:
the period-q solution re-written in harmonics of w/(2q) (harmonic k becomes 2k, with 2H
harmonics and 2N samples so that it stays an exact solution), plus a step along the critical
eigenvector, the Hill eigenvector of the multiplier -1, whose motion e^(i nu t / 2) p(t) is
periodic with the doubled period and holds only the odd harmonics of w/(2q) (where Hill's set
there misses Liouville's product, its eigenvector is not to be trusted either, and the direction
is the null vector of the odd-harmonic block of the doubled system's Jacobian instead). That
direction is orthogonal to the period-q branch, so the corrector on the hyperplane a step away
along it can only land on the new branch. The new branch is followed until it leaves the
frequency range or returns to the period-q branch (its sub-harmonic content falls back towards
zero), which is where it meets the period-q branch at its other period doubling: that one is
then not switched again. Going the other way from the bifurcation (minus the eigenvector) gives
the same orbits shifted by q excitation periods, so it is not followed twice.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Callable

import numpy as np
from threadpoolctl import threadpool_limits

from continuation.floquet import FloquetResult, floquet
from continuation.hill_tracking import follow_eigenpair, track
from continuation.problem import (STOPPED, SUCCESS, ContinuationOptions, ContinuationPoint,
                                  ContinuationProblem, ContinuationResult, Event, LocatedEvent,
                                  LocatorFailed, NotACrossing, Stop)
from continuation.pseudo_arclength import PseudoArclength, branch_from, fold_event
from continuation.screen import Screen, ScreenOptions
from formulation import fourier
from formulation.equations import Model, numeric_equations
from formulation.errors import (ConvergenceError, InputError, check_int, check_positive,
                               is_real)
from formulation.monodromy import (MonodromyResult, OrbitMonodromy, one_blas_thread,
                                   orbit_monodromy)
from formulation.residual import HBSettings, buffered
from formulation.resources import check_memory

from .bifurcation_systems import odd_indices
from .branch import (FOLD, NEIMARK_SACKER, PERIOD_DOUBLING, Branch, BranchPoint,
                     FrequencyResponse, SpecialPoint)
from .point import PointOptions, solve_point
from .problem import OMEGA, HBProblem


STABILITY_METHODS = ("hill", "monodromy", "both")

#: largest number of unknowns of a continued curve (the correctors factor a dense Jacobian)
JACOBIAN_LIMIT = 2500

#: a switched branch is back on its parent where the norm of its odd harmonics falls below
#: this fraction of their largest on the branch (see _Run.trace's stop)
VANISHED = 1e-5

#: a fold on a switched branch's last stretch before it is back on its parent, where the norm
#: of its odd harmonics stays below this fraction of their largest on the branch, is the
#: pitchfork's own turn (see _Run.trace's stop)
VERTEX = 2e-2

#: largest Hill companion matrix (2 ndof (2H+1)) computed at every point of a curve
HILL_LIMIT = 3000

#: smallest Hill companion (2 ndof (2H+1)) of a many-DOF model screened by the orbit
#: monodromy: below it Hill's eigenproblem costs no more than the monodromy (measured at one
#: BLAS thread: order 50 1.0 ms against 1.1 ms, order 98 5 ms against 1.4 ms, order 450 (the
#: 10-inertia chain at H 12) 150 ms against 1.1 ms). One DOF is screened by following Hill's
#: exponents at any size (2 exponents, one complex solve of order 2H + 2 per iteration).
SCREEN_FROM = 80

#: largest Liouville mismatch |log|prod mu| + tr(M^-1 C) T| of multipliers to be trusted
LIOUVILLE_TOL = 0.01

#: a located period doubling / Neimark-Sacker point must have its critical multiplier(s) this
#: close to -1 / the unit circle
CRITICAL_TOL = 1e-3


@dataclass(frozen=True)
class FRFOptions:
    """Options of :func:`frequency_response`.

    stability : Floquet multipliers at every point (and the bifurcations that need them).
    stability_method : ``hill`` (Hill's method, Eqs. 25-27, from the symbolic linearisation),
        ``monodromy`` (the monodromy of the HBM orbit, exact for the piecewise-linear law:
        :mod:`formulation.monodromy`), or ``both`` (the orbit monodromy decides; Hill is computed
        too and every point where the two verdicts differ away from |mu| = 1 is counted in the
        branch message). branch_switching : start the period-doubled branch at every period
        doubling (its direction from Hill's eigenvector there, or from the doubled system's
        odd null vector where Hill's set misses Liouville's product).
    max_period : largest response period (in excitation periods) reached by switching.
    max_branches : stop starting branches after this many.
    switch_step : first step along the critical eigenvector (scaled arc length).
    stability_screen : with ``hill``, Hill's full eigenproblem only where a cheaper method
        cannot vouch for its verdict (:mod:`continuation.screen`: near |mu| = 1, where the two
        last disagreed, every ``drift`` in max |mu|, at every sign change of a multiplier test
        and at every trial point locating it). The cheaper method is, for one DOF, Hill's own
        exponents followed from the previous point (:mod:`continuation.hill_tracking`: the
        same eigenvalues to rounding, about a quarter of the full eigenproblem's time at H 12),
        and for several DOF the orbit monodromy (where the orbit's contacts change it is
        checked too, and a drift or contact check passes without Hill where the orbit's own
        error estimate is within the screen's agreement and puts its max |mu| farther from 1
        than the screen's margin + 3 times the estimate; where Hill runs, its last set is
        followed when near, ``hill_near``), on branches whose Hill companion has at least
        ``SCREEN_FROM`` rows
        (below, the full Hill costs no more). Verdicts and special points are Hill's where its
        set holds Liouville's product, the cheaper method's where it does not; on a branch
        where more of Hill's sets miss it than hold it, Hill is retired (continuation.screen)
        and the cheaper method decides everywhere. The multipliers stored at a screened point
        are the cheaper method's. False: Hill's full eigenproblem at every point. (The screen's
        thresholds are ScreenOptions' defaults.)
    blas_threads : BLAS threads while the curve is computed (None: leave as is). The matrices
        here are small (a few hundred rows), where thread start-up costs more than it gains:
        one thread was 3.4 times faster than two on the 10-inertia chain on a 2-core machine.
    """

    continuation: ContinuationOptions = ContinuationOptions()
    point: PointOptions = PointOptions()
    stability: bool = True
    stability_method: str = "hill"
    branch_switching: bool = True
    max_period: int = 4
    max_branches: int = 12
    switch_step: float = 0.02
    stability_screen: bool = True
    blas_threads: int | None = 1

    def __post_init__(self) -> None:
        if not isinstance(self.continuation, ContinuationOptions):
            raise InputError("continuation must be a ContinuationOptions")
        if not isinstance(self.point, PointOptions):
            raise InputError(f"point must be a PointOptions (got {self.point!r})")
        if self.stability_method not in STABILITY_METHODS:
            raise InputError(f"stability_method must be one of {', '.join(STABILITY_METHODS)} "
                             f"(got {self.stability_method!r})")
        for name in ("stability", "branch_switching", "stability_screen"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise InputError(f"{name} must be True or False (got {getattr(self, name)!r})")
        check_int("max_period", self.max_period, 1)
        check_int("max_branches", self.max_branches, 1)
        check_positive("switch_step", self.switch_step)
        if self.blas_threads is not None:
            check_int("blas_threads", self.blas_threads, 1)


@dataclass
class Progress:
    """What a progress display shows; passed to the callback after every point.

    For a parameter curve ``omega``/``Omega`` are its fixed frequency and ``value`` is the
    continued parameter ``vary``; for a frequency response ``value`` is Omega."""

    branch: int
    q: int
    omega: float
    Omega: float
    points: int
    total_points: int
    special: int
    elapsed: float
    done: bool = False
    vary: str = OMEGA
    value: float = float("nan")


class _Tracer:
    """Residual, stability and continuation of one model structure at one discretisation: the
    harmonic-balance wiring of the generic engine (unknowns y = (a, w) for a frequency
    response, (a, mu) at fixed w for a curve in a model parameter)."""

    def __init__(self, problem: HBProblem, settings: HBSettings, options: FRFOptions,
                 xscale: np.ndarray, bounds: tuple[float, float], value_scale: float) -> None:
        model = problem.model
        self.model, self.settings, self.options = model, settings, options
        self.hb = hb = problem.residual(settings)
        self.p = hb.parameter_vector(model)
        self.s = hb.residual_scale(self.p)
        eq = numeric_equations(model)
        self.damping_trace = float(np.trace(np.linalg.solve(eq.M, eq.C)))
        self.ndof = model.ndof
        self._orbit: OrbitMonodromy | None = None  # built on first use
        self.lens = problem.lens
        self.omega = problem.omega
        p, s, nvar = self.p, self.s, hb.nvar
        # R alone costs a quarter (one DOF) to a fifth (the 10-inertia chain) of R with its
        # Jacobian at H 12 / N 256: the corrector's chord steps use it (continuation.newton)
        R = buffered(hb.R)
        if self.lens is None:
            RJ = buffered(hb.RJ_dense)

            def evaluate(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                out = RJ(y[:nvar], y[nvar], p) / s  # a copy: the buffer is reused
                return out[:, 0], out[:, 1:]

            def residual(y: np.ndarray) -> np.ndarray:
                return R(y[:nvar], y[nvar], p)[:, 0] / s
            name = "omega [rad/s]"  # messages say the unit: summaries show Omega beside them
        else:
            lens, w = self.lens, float(problem.omega)
            RJd = buffered(hb.RJ_direction_dense(lens.direction(p.size)))
            columns = np.r_[1:nvar + 1, nvar + 2]  # dR/da and dR/dp dp (w is fixed)

            def evaluate(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                out = RJd(y[:nvar], w, lens.parameters(p, y[nvar]))
                return out[:, 0] / s, out[:, columns] / s

            def residual(y: np.ndarray) -> np.ndarray:
                return R(y[:nvar], w, lens.parameters(p, y[nvar]))[:, 0] / s
            name = lens.name

        scale = np.append(np.repeat(xscale, settings.size), value_scale)
        self.problem = ContinuationProblem(evaluate, scale, bounds={-1: bounds},
                                           names={-1: name}, residual=residual)
        self.engine = PseudoArclength(self.problem, options.continuation)
        self.hill_evaluations = 0
        self.orbit_evaluations = 0
        self.tracked_evaluations = 0
        self.disagreements: list[float] = []
        self._hill_terms: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._last_hill: tuple[np.ndarray, FloquetResult] | None = None  # (y, set): hill_near
        self._last_full_top = float("nan")  # max |mu| of hill_near's last full eigenproblem

    def at(self, y: np.ndarray) -> tuple[float, np.ndarray, float | None]:
        """(w, p, parameter or None) of an unknown vector."""
        if self.lens is None:
            return float(y[-1]), self.p, None
        mu = float(y[-1])
        return float(self.omega), self.lens.parameters(self.p, mu), mu

    def _hill_linear(self, w: float, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Delta1, Delta2 at w. They come from the linear part only: Delta2 does not depend on
        w and Delta1 is affine in it, so two evaluations of CasADi's symbolic linearisation
        (at w = 0 and w = 1) give them at every w exactly. On a parameter curve they can
        depend on the parameter (C, I) and are evaluated at each point."""
        if self.lens is not None:
            D1, D2 = (m.full() for m in self.hb.hill_linear(w, p))
            return D1, D2
        if self._hill_terms is None:
            A0, B0 = (m.full() for m in self.hb.hill_linear(0.0, self.p))
            A1, _ = (m.full() for m in self.hb.hill_linear(1.0, self.p))
            self._hill_terms = (A0, A1 - A0, B0)
        A0, dA, B = self._hill_terms
        return A0 + w * dA, B

    def floquet(self, y: np.ndarray, jacobian: np.ndarray | None = None) -> FloquetResult:
        """Multipliers at y by the options' method; ``jacobian`` = dR/dy / s there, if known."""
        method = self.options.stability_method
        if method == "hill":
            return self.hill_floquet(y, jacobian)
        orbit = self.orbit_floquet(y)
        if method == "both":
            hill = self.hill_floquet(y, jacobian)
            if hill.stable != orbit.stable and abs(hill.max_abs - 1.0) > 0.02 and \
                    abs(orbit.max_abs - 1.0) > 0.02:
                self.disagreements.append(self.at(y)[0] if self.lens is None else
                                          float(y[-1]))
        return orbit

    def orbit_floquet(self, y: np.ndarray) -> OrbitFloquet:
        """Multipliers of the monodromy of the HBM orbit at y (formulation.monodromy)."""
        self.orbit_evaluations += 1
        return OrbitFloquet.of(self._orbit_monodromy(y, False))

    def orbit_uncertainty(self, y: np.ndarray) -> float:
        """The estimated error of the orbit monodromy's largest |mu| at y (formulation.
        monodromy; NaN for a regularised law). It costs about as much as the monodromy again
        (computed with it), so the screen asks for it only where a check is due."""
        return float(self._orbit_monodromy(y, True).uncertainty)

    def _orbit_monodromy(self, y: np.ndarray, uncertainty: bool) -> MonodromyResult:
        w, _, mu = self.at(y)
        coeffs = y[:-1].reshape(self.ndof, self.settings.size)
        if mu is None:
            if self._orbit is None:
                self._orbit = OrbitMonodromy(self.model)
            return self._orbit(w, coeffs, self.settings.subharmonic, uncertainty)
        # a parameter curve: the model changes along it
        return orbit_monodromy(self.lens.model_at(self.model, mu), w, coeffs,
                               self.settings.subharmonic, uncertainty=uncertainty)

    def monitors(self, retired: bool = False) -> tuple[Callable | None, Callable | None]:
        """(monitor, exact) of one branch for the engine: None, None without stability; the
        screen (a new one per branch; ``retired``: without Hill, continuation.screen) and its
        exact method for screened Hill."""
        o = self.options
        if not o.stability:
            return None, None
        if o.stability_method == "hill" and o.stability_screen and self.ndof == 1:
            screen = self._tracking_screen(retired)
            return screen, screen.exact
        if o.stability_method == "hill" and o.stability_screen and \
                2 * self.hb.nvar >= SCREEN_FROM:
            screen = Screen(lambda cp: self.orbit_floquet(cp.y),
                            self.hill_near, lambda data: data.method == "hill" or _linear(data),
                            ScreenOptions(),
                            lambda data: data.crossings,
                            _consistent, retired, lambda cp, _: self.orbit_uncertainty(cp.y))
            return screen, screen.exact
        return (lambda cp: self.floquet(cp.y, cp.jacobian)), None

    def hill_matrices(self, y: np.ndarray, jacobian: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
        """(Delta0, Delta1, Delta2, nu, tr(M^-1 C)) at y; ``jacobian`` = dR/dy / s, if known."""
        nvar = self.hb.nvar
        w, p, _ = self.at(y)
        if jacobian is None:
            D0, D1, D2 = (m.full() for m in self.hb.hill(y[:nvar], w, p))
        else:
            D0 = jacobian[:, :nvar] * self.s
            D1, D2 = self._hill_linear(w, p)
        nu = w / self.settings.subharmonic
        trace = self.damping_trace if self.lens is None else \
            float(np.trace(np.linalg.solve(D2, D1))) / self.settings.size  # tr(M^-1 C)
        return D0, D1, D2, nu, trace

    def hill_floquet(self, y: np.ndarray, jacobian: np.ndarray | None = None) -> FloquetResult:
        """Multipliers at y by Hill's method; ``jacobian`` = dR/dy / s there, if known."""
        D0, D1, D2, nu, trace = self.hill_matrices(y, jacobian)
        self.hill_evaluations += 1
        return floquet(D0, D1, D2, self.ndof, self.settings.harmonics, nu, trace)

    def hill_near(self, cp: ContinuationPoint) -> FloquetResult:
        """Hill's multipliers at cp for the screen of several DOF: the last Hill set followed
        to cp (continuation.hill_tracking) where it was computed within two of the largest
        steps (consecutive points next to |mu| = 1, an event's trial points), else, or where
        following fails, the full eigenproblem. A followed set holds Hill's own eigenvalues of
        the families the full selection took at the last point, checked by the tracker as on
        one DOF (centring, the lines of real multipliers, Liouville's product), so it stands
        as Hill's; its multipliers are those of the copies it followed, which the full
        selection may take one harmonic over (the same multiplier but for the truncation: on
        clutch_and_gear.toml at H 12, Omega 0.30809, 0.913 against 0.903). Where the
        10-inertia chain at H 24 ran its full 882-row eigenproblems next to a fold (Omega
        0.8475-0.8486, every point in turn), following took 0.26 s against 0.59 s and held at
        37 of 39 points, with the same max |mu| to 1e-9."""
        D0, D1, D2, nu, trace = self.hill_matrices(cp.y, cp.jacobian)
        self.hill_evaluations += 1
        last = self._last_hill
        if last is not None and last[0].shape == cp.y.shape and \
                np.linalg.norm((cp.y - last[0]) / self.problem.scale) <= \
                2.0 * self.options.continuation.max_step:
            fl = track(D0, D1, D2, self.ndof, self.settings.harmonics, nu, last[1], trace)
            full = self._last_full_top
            # the full eigenproblem again where the followed set misses Liouville's product
            # (the screen would take that for Hill failing and let the cheap result stand: on
            # NLvib's example 03 at H 21, Omega 0.51876, a followed set with the full one's
            # max |mu| 0.828 missed it by 1.1 % where the full one held it to 0.24 %, and the
            # orbit monodromy's wrong |mu| 2.2 stood over the next 12 points), where the verdict
            # would change, and where max |mu| has moved by the screen's drift since the last
            # full one (the full selection may have taken other families by then)
            if fl is not None and _consistent(fl) and fl.stable == (full < 1.0) and \
                    abs(fl.max_abs - full) <= ScreenOptions().drift:
                fl = replace(fl, method="hill")
                self._last_hill = (cp.y.copy(), fl)
                return fl
        fl = floquet(D0, D1, D2, self.ndof, self.settings.harmonics, nu, trace)
        self._last_hill = (cp.y.copy(), fl)
        self._last_full_top = fl.max_abs
        return fl

    def _tracking_screen(self, retired: bool = False) -> Screen:
        """Hill's exponents followed from point to point (continuation.hill_tracking), the
        full eigenproblem where following cannot stand in for it or the screen asks for it."""
        last: list[FloquetResult] = []

        def exact(cp: ContinuationPoint) -> FloquetResult:
            fl = self.hill_floquet(cp.y, cp.jacobian)
            last[:] = [fl]
            return fl

        def cheap(cp: ContinuationPoint) -> FloquetResult | None:
            if not last:
                return None
            D0, D1, D2, nu, trace = self.hill_matrices(cp.y, cp.jacobian)
            fl = track(D0, D1, D2, self.ndof, self.settings.harmonics, nu, last[0], trace)
            self.tracked_evaluations += 1
            if fl is not None:
                last[:] = [fl]
            return fl

        return Screen(cheap, exact, lambda data: data.method == "hill", ScreenOptions(),
                      reliable=_consistent, retired=retired)

    def critical_locator(self, kind: str) -> Callable[[ContinuationPoint, ContinuationPoint],
                                                      tuple[Callable, float, float] | None]:
        """The locator (continuation.problem.Event) of a period doubling or a Neimark-Sacker
        point between two points with Hill's multipliers: the one Hill exponent that crosses
        (the real multiplier nearest -1, or the complex one nearest the unit circle, at the
        first point), followed by Newton on the Hill matrices of every trial point
        (continuation.hill_tracking.follow_eigenpair), with test Re mu + 1 or |mu|^2 - 1.
        The multiplier tests of _pd_test and _ns_test are products over the multipliers, one
        factor of which is this one's test, so both have the same zero between the points:
        the located point is where Hill's multiplier is critical, as with the full
        eigenproblem at every trial point (which cost 136 ms a trial on the 10-inertia chain
        at H 12, against a few ms for one followed exponent). None (the full test) unless the
        followed exponent, taken to the second point, is one of that point's selection and
        its test changes sign there."""
        pd = kind == PERIOD_DOUBLING

        def value(mu: complex) -> float:
            return float(mu.real + 1.0) if pd else float(abs(mu) ** 2 - 1.0)

        def from_point(a: ContinuationPoint, b: ContinuationPoint
                       ) -> tuple[Callable, float, float] | None:
            """The crossing exponent taken at a, checked at b; values in the order (a, b)."""
            fa, fb = a.data, b.data
            mu = fa.multipliers
            if pd:
                k = int(np.argmin(np.abs(mu + 1.0)))
                if abs(mu[k].imag) > 1e-9:
                    return None
            else:
                pairs = np.flatnonzero(mu.imag > 1e-6)
                if not pairs.size:
                    return None
                k = int(pairs[np.argmin(np.abs(np.abs(mu[pairs]) - 1.0))])
            lam0, v0 = complex(fa.eigenvalues[k]), fa.vectors[:, k]

            def follow(cp: ContinuationPoint) -> complex:
                D0, D1, D2, nu, _ = self.hill_matrices(cp.y, cp.jacobian)
                got = follow_eigenpair(D0, D1, D2, lam0, v0)
                if got is None:
                    raise LocatorFailed
                lt = got[0] * 2.0 * np.pi / nu
                if pd:  # a real multiplier: its exponent on the line, as the selection puts it
                    return -float(np.exp(lt.real)) if round(lt.imag / np.pi) % 2 else \
                        float(np.exp(lt.real))
                return complex(np.exp(lt))

            try:
                mu_b = follow(b)
            except LocatorFailed:
                return None
            if np.min(np.abs(fb.multipliers - mu_b)) > 1e-6 * max(1.0, abs(mu_b)):
                return None  # not the family Hill's selection takes at b
            g_a, g_b = value(complex(mu[k])), value(mu_b)
            if not g_a * g_b < 0:
                return None
            return (lambda cp: value(follow(cp))), g_a, g_b

        def locator(a: ContinuationPoint, b: ContinuationPoint
                    ) -> tuple[Callable, float, float] | None:
            if not all(isinstance(f, FloquetResult) and f.method == "hill" and
                       f.eigenvalues is not None for f in (a.data, b.data)):
                return None
            got = from_point(a, b)
            if got is None:  # e.g. a complex pair at a that splits before the doubling
                got = from_point(b, a)
                if got is not None:
                    got = (got[0], got[2], got[1])
            if got is None and not_a_crossing(a, b):
                raise NotACrossing
            return got

        def not_a_crossing(a: ContinuationPoint, b: ContinuationPoint) -> bool:
            """No exponent was seen to cross, Hill's set fails Liouville's check at one end
            at least (its selection is in doubt there) and the orbit monodromy's test, exact
            for the piecewise-linear law and free of any selection, keeps its sign: the
            change is the selection's. (On the 10-inertia chain such a change was bisected
            down to its jump by 20 full eigenproblems of 145 ms each, and then rejected.)"""
            if all(f.liouville_error <= LIOUVILLE_TOL for f in (a.data, b.data)):
                return False
            test = _pd_test if pd else _ns_test
            try:
                g_a, g_b = (test(self.orbit_floquet(cp.y)) for cp in (a, b))
            except (ValueError, np.linalg.LinAlgError):
                return False
            return bool(g_a * g_b > 0)

        return locator

    def point(self, cp: ContinuationPoint) -> BranchPoint:
        fl = cp.data
        w, _, mu = self.at(cp.y)
        coeffs = cp.y[:-1].reshape(self.ndof, self.settings.size).copy()
        return BranchPoint(w, coeffs, None if fl is None else fl.multipliers,
                           None if fl is None else fl.stable, cp.corrections, cp.residual, mu)


@dataclass(frozen=True)
class OrbitFloquet(FloquetResult):
    """Multipliers from the orbit monodromy, with its numbers of transition crossings and of
    tangencies, and whether it is the product of exact exponentials (every clearance exact) or
    a quadrature (a regularised one: formulation.monodromy)."""

    crossings: int = 0
    grazing: int = 0
    piecewise: bool = True

    @classmethod
    def of(cls, m: MonodromyResult) -> "OrbitFloquet":
        k = m.multipliers.size
        return cls(m.exponents, m.multipliers, np.zeros((0, k), complex), np.zeros(k),
                   m.liouville_error, method="monodromy", crossings=m.crossings.size,
                   grazing=m.grazing.size, piecewise=m.method == "piecewise-exact")


def _consistent(f: FloquetResult) -> bool:
    """Do the multipliers hold Liouville's product to LIOUVILLE_TOL (NaN, not checked, holds)?
    Hill's set that misses it has a wrong selection of exponents."""
    return not f.liouville_error > LIOUVILLE_TOL


def _linear(f: FloquetResult) -> bool:
    """An orbit monodromy of exact clearances without crossings or tangencies: the linear
    system's orbit, which the harmonic balance resolves exactly (its residual is linear there),
    and its monodromy expm(A T), exact too: no other method can check it. (A regularised law
    has no crossings anywhere and stays nonlinear.)"""
    return isinstance(f, OrbitFloquet) and f.piecewise and f.crossings == 0 and f.grazing == 0


def _pd_test(f: FloquetResult) -> float:
    return float(np.prod(f.multipliers + 1.0).real)


def _ns_test(f: FloquetResult) -> float:
    mu = np.asarray(f.multipliers, dtype=complex)
    i, j = _pairs(mu.size)  # i < j, row by row (the product's order as a double loop's)
    return float(np.multiply.reduce(mu[i] * mu[j] - 1.0).real)


@lru_cache(maxsize=16)
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices (i, j) of every pair i < j of n multipliers: the 10-inertia chain's 190 pairs
    as Python loops cost 0.1 s a curve."""
    return np.triu_indices(n, 1)


def _xscale(model: Model, coefficients: np.ndarray) -> np.ndarray:
    """Per-coordinate scale of the coefficients: their size at the start, not below a
    thousandth of the largest (so a coordinate at rest still counts). The scale comes from the
    response alone: a floor from the clearance's gap made the arc length of a small response
    (or of a one-sided stop written with a huge far gap) almost pure w, so that peaks were
    stepped over and folds could not be turned (issues 13 and 15). Only a response that is zero
    everywhere falls back to the gap."""
    size = np.abs(coefficients).max(axis=1)
    top = float(size.max())
    if not top > 0:
        eq = numeric_equations(model)
        gaps = [g for c in eq.couplings for g in (c.b_plus, c.b_minus) if np.isfinite(g) and g > 0]
        top = 1e3 * (min(gaps) if gaps else 1.0) * 1e-3
    return np.maximum(size, 1e-3 * top)


def embed(coefficients: np.ndarray, factor: int = 2) -> np.ndarray:
    """Coefficients (ndof, 2H+1) of base frequency nu re-written in harmonics of nu/factor
    (ndof, 2 factor H + 1): harmonic k becomes harmonic factor k."""
    n, size = coefficients.shape
    H = (size - 1) // 2
    out = np.zeros((n, 2 * factor * H + 1))
    out[:, 0] = coefficients[:, 0]
    for k in range(1, H + 1):
        out[:, 2 * factor * k - 1] = coefficients[:, 2 * k - 1]
        out[:, 2 * factor * k] = coefficients[:, 2 * k]
    return out


def doubling_direction(f: FloquetResult, ndof: int, harmonics: int, samples: int) -> np.ndarray:
    """Coefficients (ndof, 4H+1) in harmonics of nu/2 of the critical motion at a period
    doubling: Re or Im of e^(lambda t) p(t) = e^(i m nu t/2) p(t), p the Hill eigenvector of
    the multiplier nearest -1 and lambda = i m nu / 2 its eigenvalue (m odd: the selection
    takes the copy at +nu/2 or its conjugate at -nu/2, equally centred, as LAPACK's last digits
    order them; with m = 1 for the conjugate, Re and Im were two different motions and the
    switched branch started off its direction: Fig. 14's first doubling at H 12). Re and Im are
    then multiples of one real motion; the larger, sampled and projected; unit max-norm, its
    largest coefficient +1. The eigenvector's sign and phase are LAPACK's and can flip with the
    point's last digits; the convention fixes which of the two period-2q copies (half a period
    apart, the same orbit) the switched branch follows, so that a rerun follows the same one."""
    k = int(np.argmin(np.abs(f.multipliers + 1.0)))
    v = f.vectors[:, k].reshape(ndof, 2 * harmonics + 1)
    half = abs(float(f.exponents[k].imag))  # nu / 2: the exponent is on its line
    raw = f.exponents[k] if f.eigenvalues is None else f.eigenvalues[k]
    m = round(float(raw.imag) / half) if half > 0 else 1
    tau = fourier.sample_times(2 * samples)  # child time tau' = nu t / 2
    p = v @ fourier.basis(harmonics, 2.0 * tau).T  # p(t) at nu t = 2 tau'
    z = np.exp(1j * m * tau) * p
    part = z.real if np.linalg.norm(z.real) >= np.linalg.norm(z.imag) else z.imag
    c = fourier.project(part, 2 * harmonics)
    return c / c.flat[int(np.argmax(np.abs(c)))]


def frequency_response(model: Model, omega_start: float, omega_end: float,
                       settings: HBSettings = HBSettings(), options: FRFOptions = FRFOptions(),
                       progress: Callable[[Progress], None] | None = None,
                       initial: np.ndarray | None = None) -> FrequencyResponse:
    """Periodic responses of ``model`` from ``omega_start`` to ``omega_end`` (rad/s; downwards if
    omega_end < omega_start), with stability, special points and switched branches.

    The first branch starts from the single-frequency solve at ``omega_start`` (the foundation's
    default guess, or Newton from the coefficients ``initial`` to pick one of several coexisting
    solutions) with period ``settings.subharmonic`` excitation periods. ``progress`` is
    called with a :class:`Progress` after every point.
    """
    for name, v in (("omega_start", omega_start), ("omega_end", omega_end)):
        _check_number(name, v, positive=True)
    if omega_start == omega_end:
        raise InputError("omega_start and omega_end must differ")
    return curve(HBProblem(model, settings), omega_start, omega_end, options, progress, initial)


def parameter_curve(model: Model, name: str, start: float, end: float, omega: float,
                    settings: HBSettings = HBSettings(), options: FRFOptions = FRFOptions(),
                    progress: Callable[[Progress], None] | None = None) -> FrequencyResponse:
    """Periodic responses at the fixed excitation frequency ``omega`` (rad/s) as the model
    parameter ``name`` goes from ``start`` to ``end`` (any scalar of
    :class:`clearance_hbm.problem.ParameterLens`), with stability, special points and
    switched branches as for a frequency response; each point's ``parameter`` holds its value.
    """
    _check_number("omega", omega, positive=True)
    for label, v in (("start", start), ("end", end)):
        _check_number(f"{name} {label}", v)
    return curve(HBProblem(model, settings, name, float(omega)), start, end, options, progress)


def _check_number(name: str, v: object, positive: bool = False) -> None:
    if not is_real(v) or not math.isfinite(v) or (positive and v <= 0):
        raise InputError(f"{name} must be a finite number{' > 0' if positive else ''} "
                         f"(got {v!r})")


def curve(problem: HBProblem, start: float, end: float, options: FRFOptions = FRFOptions(),
          progress: Callable[[Progress], None] | None = None,
          initial: np.ndarray | None = None) -> FrequencyResponse:
    """The branches of ``problem`` (a frequency response or a parameter curve) with the
    continued quantity from ``start`` to ``end``; ``initial``: coefficients to start Newton
    from at ``start`` instead of the default guesses."""
    if not isinstance(problem, HBProblem):
        raise InputError("problem must be an HBProblem")
    if not isinstance(options, FRFOptions):
        raise InputError("options must be an FRFOptions")
    if options.blas_threads is None:
        return _curve(problem, start, end, options, progress, initial)
    # one thread: the orbit monodromy's own limit is then held already
    with (one_blas_thread() if options.blas_threads == 1 else
          threadpool_limits(limits=options.blas_threads, user_api="blas")):
        return _curve(problem, start, end, options, progress, initial)


def _curve(problem: HBProblem, start: float, end: float, options: FRFOptions,
           progress: Callable[[Progress], None] | None,
           initial: np.ndarray | None) -> FrequencyResponse:
    if start == end:
        raise InputError(f"the {problem.vary} range must not be empty (start = end = {start:g})")
    model, settings, lens = problem.model, problem.settings, problem.lens
    lo, hi = sorted((float(start), float(end)))
    if lens is None:
        omega0, model0, what = float(start), model, f"the start frequency {start:g} rad/s"
        options_dict: dict = {"omega_start": float(start), "omega_end": float(end)}
        value_scale = model.reference_frequency()
    else:
        for v in (start, end):
            lens.model_at(model, float(v))  # both ends inside the parameter's domain
        omega0, model0 = float(problem.omega), lens.model_at(model, float(start))
        what = f"{lens.name} = {start:g} (omega {problem.omega:g} rad/s)"
        options_dict = {"vary": lens.name, "omega": float(problem.omega),
                        "start": float(start), "end": float(end)}
        value_scale = max(abs(float(start)), abs(float(end)))
    if options.stability and options.stability_method != "monodromy":
        m = model.ndof * settings.size
        if 2 * m > HILL_LIMIT:
            seconds = 0.15 * (2 * m / 450.0) ** 3
            raise InputError(f"stability by Hill's method needs a {2 * m} x {2 * m} eigenproblem "
                             f"at every point (about {seconds:.3g} s each; 0.15 s measured at 450)"
                             f", above the limit of {HILL_LIMIT}; use --no-stability (or "
                             "stability=False), or fewer harmonics")
    nvar = model.ndof * settings.size
    if nvar > JACOBIAN_LIMIT:
        seconds = 27.0 * (nvar / 4975.0) ** 3
        raise InputError(f"{nvar} unknowns ({model.ndof} coordinates x {settings.size} "
                         f"coefficients) make a dense {nvar} x {nvar} Jacobian at every "
                         f"corrector step (about {seconds:.3g} s per point; 27 s measured at "
                         f"4975), above the limit of {JACOBIAN_LIMIT} unknowns; use fewer "
                         "harmonics or a reduced model")
    if options.branch_switching and options.max_period > settings.subharmonic:
        # the deepest switched branch has max_period / q times the harmonics and samples
        factor = 2 ** int(math.log2(options.max_period // settings.subharmonic))
        check_memory(factor * settings.harmonics, factor * settings.samples,
                     f" (x{factor} on the period-{factor * settings.subharmonic} branches of "
                     "max_period)")
    start_sol = solve_point(model0, omega0, settings, options.point, initial)
    response = FrequencyResponse(model, settings, options={
        **options_dict, "tol": options.continuation.tol, "stability": options.stability,
        "branch_switching": options.branch_switching, "max_period": options.max_period,
        "stability_method": options.stability_method},
        vary=problem.vary)
    if not start_sol.converged:
        raise ConvergenceError(f"no periodic solution found at {what}: {start_sol.message}")
    if start_sol.note:
        raise InputError(f"at {what}: {start_sol.note}; start the sub-harmonic branch where it "
                         "exists, or let branch switching reach it from the period-1 curve")
    clock = time.perf_counter()
    xscale = _xscale(model0, start_sol.coefficients)
    tracers: dict[HBSettings, _Tracer] = {}

    def tracer(st: HBSettings) -> _Tracer:
        if st not in tracers:
            tracers[st] = _Tracer(problem, st, options, xscale, (lo, hi), value_scale)
        return tracers[st]

    first = tracer(settings)
    y0 = np.append(start_sol.coefficients.ravel(), float(start))
    run = _Run(response, options, progress, clock)
    run.trace(Branch(0, model, settings, vary=problem.vary), first, y0, None,
              float(np.sign(end - start)))
    if _uncovered(response, lo, hi):
        # the start solution lies on a part of the curve that folds back to the start bound:
        # the rest of the range is reached from a solution at the other end
        model_end = model if lens is None else lens.model_at(model, float(end))
        omega_end = float(end) if lens is None else float(problem.omega)
        other = solve_point(model_end, omega_end, settings, options.point)
        if other.converged and not other.note:
            y1 = np.append(other.coefficients.ravel(), float(end))
            run.trace(Branch(len(response.branches), model, settings, vary=problem.vary),
                      first, y1, None, float(np.sign(start - end)))
    # Doublings are switched in the order found; each is checked when its turn comes, so a
    # doubling where an earlier switched branch came back is not switched again.
    pending = [(b, sp) for b in response.branches for sp in b.special]
    tol = 1e-3 * first.problem.scale[-1]
    while pending and options.branch_switching:
        parent, sp = pending.pop(0)
        if sp.kind != PERIOD_DOUBLING or 2 * parent.q > options.max_period:
            continue
        if _already_reached(response, parent, sp, tol):
            sp.detail += "; its period-doubled branch was reached from another doubling"
            continue
        if len(response.branches) >= options.max_branches:
            response.message += "; max_branches reached, not every doubling switched"
            break
        child = _switch(parent, sp, tracers[parent.settings], tracer, options)
        if isinstance(child, str):
            sp.detail += f"; switching onto the period-doubled branch failed: {child}"
            response.message += (f"; the period-doubled branch at Omega "
                                 f"{sp.omega / response.reference_frequency:.6g} was not "
                                 "switched onto (see its special point)")
            continue
        branch, y1, t1, hill_failed = child
        branch.index = len(response.branches)
        # the new branch starts on its parent's orbit: where Hill was retired on the parent
        # and its set fails Liouville's check at the doubling itself, the new branch starts
        # without Hill too (continuation.screen)
        retired = hill_failed and run.retired.get(parent.index, False)
        run.trace(branch, tracers[branch.settings], y1, t1, 0.0, retired)
        pending += [(branch, s) for s in branch.special]
    if progress is not None:
        last = response.branches[-1]
        pt = last.points[-1] if last.points else None
        w = pt.omega if pt else 0.0
        progress(Progress(last.index, last.q, w, w / response.reference_frequency, len(last),
                          run.total, len(response.special_points), time.perf_counter() - clock,
                          True, problem.vary, _shown(pt, response) if pt else float("nan")))
    response.message = (f"{len(response.branches)} branch(es), {run.total} points, "
                        f"{len(response.special_points)} special point(s) in "
                        f"{time.perf_counter() - clock:.3g} s" + response.message)
    _judge(response, lo, hi)
    return response


def _uncovered(response: FrequencyResponse, lo: float, hi: float) -> bool:
    """Do the branches started from a solve (not switched) leave part of [lo, hi] out?"""
    spans = sorted((float(b.values.min()), float(b.values.max())) for b in response.branches
                   if b.parent is None and len(b))
    tol = 1e-9 * max(abs(lo), abs(hi), 1.0)
    reach = lo
    for a, b in spans:
        if a > reach + tol:
            return True
        reach = max(reach, b)
    return reach < hi - tol


def _judge(response: FrequencyResponse, lo: float, hi: float) -> None:
    """status "complete" only if every branch ended as it should (a bound, a return to its
    parent, an isola) and the range is covered; else "incomplete" and why."""
    reasons = [f"branch {b.index} {b.message}" for b in response.branches
               if b.status not in ("", *SUCCESS)]
    if _uncovered(response, lo, hi):
        what = "Omega" if response.vary == OMEGA else response.vary
        scale = response.reference_frequency if response.vary == OMEGA else 1.0
        got = [b for b in response.branches if b.parent is None and len(b)]
        span = ", ".join(f"{b.values.min() / scale:.6g}-{b.values.max() / scale:.6g}"
                         for b in got)
        reasons.insert(0, f"the curve covers {what} {span} of {lo / scale:.6g}-"
                          f"{hi / scale:.6g} only")
    response.status = "incomplete" if reasons else "complete"
    response.status_reason = "; ".join(reasons)


def _shown(pt: BranchPoint, response: FrequencyResponse) -> float:
    """The continued quantity as shown: Omega, or the parameter's value."""
    return pt.omega / response.reference_frequency if pt.parameter is None else pt.parameter


class _Run:
    """Follows branches into one response: events, the rejoin of a switched branch, progress."""

    def __init__(self, response: FrequencyResponse, options: FRFOptions,
                 progress: Callable[[Progress], None] | None, clock: float) -> None:
        self.response, self.options, self.progress, self.clock = response, options, progress, clock
        self.total = 0
        self.retired: dict[int, bool] = {}  # branch -> Hill retired on it by its screen

    def trace(self, branch: Branch, tr: _Tracer, y0: np.ndarray,
              direction_vec: np.ndarray | None, direction: float, retired: bool = False
              ) -> None:
        """Follow one branch, filling its points and special points; ``retired``: its screen
        starts without Hill (continuation.screen)."""
        response, options = self.response, self.options
        response.branches.append(branch)
        hill0 = tr.hill_evaluations
        w_r = response.reference_frequency
        monitor, exact = tr.monitors(retired)
        events = [fold_event(tr.problem, FOLD)]
        if options.stability:
            events.append(Event(PERIOD_DOUBLING, lambda cp: _pd_test(cp.data),
                                confirm=_pd_confirm,
                                locator=tr.critical_locator(PERIOD_DOUBLING)))
            if tr.ndof > 1:
                events.append(Event(NEIMARK_SACKER, lambda cp: _ns_test(cp.data),
                                    confirm=_ns_confirm,
                                    locator=tr.critical_locator(NEIMARK_SACKER)))
        before = self.total
        z_first: list[np.ndarray] = []
        max_step = options.continuation.max_step
        largest = [0.0]  # of the odd parts' norms on this branch so far
        above = [0]  # the last point whose odd part was at least VERTEX of the largest

        def stop(res: ContinuationResult) -> Stop | None:
            pts = res.points
            cp = pts[-1]
            odd = _odd_part(cp.y, tr) if branch.parent is not None else None
            if odd is not None:
                norm = float(np.linalg.norm(odd))
                largest[0] = max(largest[0], norm)
                if norm >= VERTEX * largest[0]:
                    above[0] = len(pts) - 1
            if odd is not None and len(pts) >= 2 and \
                    _back_on_parent(odd, _odd_part(pts[-2].y, tr), largest[0]):
                # a switched branch is back on its parent where its odd harmonics pass through
                # zero: beyond, the same orbits follow shifted by the parent's period (the
                # pitchfork's other side), so consecutive odd parts turn anti-parallel; or, where
                # the steps creep towards the pitchfork instead of crossing it, they vanish
                # (clutch_and_gear's branch 2 with a curved predictor: halving at every step,
                # 1.1e-5 to 1.2e-8 against 1e-2 on the branch, down to the smallest step). A fold
                # located on the segment before is the pitchfork itself, where the parameter has
                # its extremum along the doubled branch (w - w* ~ eps^2): the parent's doubling
                # (the last segment's events are not located: the engine drops that point first).
                # So is a fold on the last stretch where the odd part stays below VERTEX of its
                # largest: there the path creeps through the nearly singular neighbourhood of
                # the pitchfork and its parameter wanders by the truncation's roughness (the
                # 10-inertia chain's period-2 branch, back at Omega 0.7731315: Omega went up
                # and down by 2e-6 over odd parts 0.7 % to 0.06 % of the largest, and with a
                # first step of 0.0101 the turn between was located as a fold 2.6e-6 before the
                # doubling; tests/test_frf.py)
                def vertex(e: LocatedEvent) -> bool:
                    return e.index >= len(pts) - 3 or (e.index >= above[0] and float(
                        np.linalg.norm(_odd_part(e.point.y, tr))) < VERTEX * largest[0])

                res.events = [e for e in res.events if e.name != FOLD or not vertex(e)]
                a, b = float(pts[-2].y[-1]), float(cp.y[-1])
                branch.rejoin = (min(a, b), max(a, b))
                lo, hi = (v / w_r if tr.lens is None else v for v in branch.rejoin)
                what = "Omega" if tr.lens is None else tr.lens.name
                return Stop(f"returned to the period-{branch.q // 2} branch between {what} "
                            f"{lo:.6g} and {hi:.6g}", drop=True)
            z = cp.y / tr.problem.scale
            if not z_first:
                z_first.append(z)
            elif cp.arclength > 10 * max_step and np.linalg.norm(z - z_first[0]) < max_step:
                return Stop("the branch closed on itself (an isola)")
            return None

        def callback(res: ContinuationResult) -> None:
            self.total = before + len(res.points)
            if self.progress is not None:
                pt = tr.point(res.points[-1])
                self.progress(Progress(branch.index, branch.q, pt.omega, pt.omega / w_r,
                                       len(res.points), self.total,
                                       len(response.special_points) + len(res.events),
                                       time.perf_counter() - self.clock, False, branch.vary,
                                       _shown(pt, response)))

        res = tr.engine.run(y0, direction=direction or 1.0, tangent=direction_vec,
                            monitor=monitor, events=events, stop=stop, callback=callback,
                            exact=exact,
                            ends=monitor.ends if isinstance(monitor, Screen) else None)
        branch.points = [tr.point(cp) for cp in res.points]
        self.total = before + len(branch.points)
        if isinstance(monitor, Screen):
            self.retired[branch.index] = monitor.retired
        for ev in res.events:
            branch.special.append(_special(ev, tr, branch))
        branch.special.sort(key=lambda sp: sp.index)
        if res.status == STOPPED:
            branch.message = res.message
        else:
            last = branch.points[-1] if branch.points else None
            where = ("nan" if last is None else f"{_shown(last, response):.8g}")
            what = "Omega" if tr.lens is None else tr.lens.name
            branch.message = f"{res.message} (last point at {what} {where})"
        branch.status = res.status
        branch.unconfirmed = sum(res.unconfirmed.values())
        if options.stability:
            # Liouville's formula is independent of the solution: a selection of exponents that
            # misses it by more than 1 % is not to be trusted, and the branch says where
            bad = [tr.point(cp).omega / w_r if tr.lens is None else float(cp.y[-1])
                   for cp in res.points if cp.data is not None and
                   np.isfinite(cp.data.liouville_error) and
                   cp.data.liouville_error > LIOUVILLE_TOL]
            branch.liouville_failures = len(bad)
            if bad:
                branch.message += (f"; stability unreliable at {len(bad)} point(s) where the "
                                   "multipliers miss Liouville's product by more than 1 % ("
                                   + ", ".join(f"{v:.6g}" for v in bad[:6])
                                   + (" ..." if len(bad) > 6 else "") + ")")
        if tr.disagreements:
            shown = ", ".join(f"{v / w_r if tr.lens is None else v:.6g}"
                              for v in tr.disagreements[:8])
            branch.message += (f"; Hill and the orbit monodromy disagree on stability at "
                               f"{len(tr.disagreements)} point(s) away from |mu| = 1 ({shown}"
                               f"{' ...' if len(tr.disagreements) > 8 else ''})")
            tr.disagreements.clear()
        if branch.unconfirmed:
            branch.message += (f"; {branch.unconfirmed} sign change(s) of a multiplier test "
                               "function without a critical multiplier (the selection of the "
                               "Floquet exponents changed) not reported")
        branch.evaluations = res.evaluations + tr.hill_evaluations - hill0
        branch.invalidate()


def _pd_confirm(cp: ContinuationPoint) -> tuple[str | None, bool]:
    # A sign change of a multiplier test function without a critical multiplier at the located
    # point comes from the selection of the Floquet exponents changing between two points,
    # not from a bifurcation: such a zero is not reported (the branch message counts them).
    fl = cp.data
    if fl is None:
        return "", False
    k = int(np.argmin(np.abs(fl.multipliers + 1.0)))
    if abs(fl.multipliers[k] + 1.0) > CRITICAL_TOL:
        return None, True
    return f"; multiplier {fl.multipliers[k].real:.6g}", False


def _ns_confirm(cp: ContinuationPoint) -> tuple[str | None, bool]:
    fl = cp.data
    if fl is None:
        return "", False
    pair = fl.multipliers[np.argsort(np.abs(np.abs(fl.multipliers) - 1.0))[:2]]
    if np.all(np.abs(pair.imag) < 1e-6):
        return None, False  # a real pair with product 1: not a Neimark-Sacker point
    if np.max(np.abs(np.abs(pair) - 1.0)) > CRITICAL_TOL:
        return None, True
    return f"; critical pair {pair[0]:.4g}, {pair[1]:.4g}", False


def _special(ev: LocatedEvent, tr: _Tracer, branch: Branch) -> SpecialPoint:
    pt = tr.point(ev.point)
    how = "located" if ev.located else "not refined (corrector failed)"
    return SpecialPoint(ev.name, pt.omega, branch.index, ev.index, pt.coefficients,
                        pt.multipliers, how + ev.detail, pt.parameter)


def _odd_part(y: np.ndarray, tr: _Tracer) -> np.ndarray:
    """Scaled coefficients of the odd harmonics (of the branch's base frequency)."""
    A = (y[:-1] / tr.problem.scale[:-1]).reshape(tr.ndof, tr.settings.size)
    k = np.arange(1, tr.settings.harmonics + 1)
    odd = np.flatnonzero(k % 2 == 1)
    return np.concatenate([A[:, 2 * odd + 1], A[:, 2 * odd + 2]], axis=1).ravel()


def _back_on_parent(odd: np.ndarray, previous: np.ndarray, largest: float) -> bool:
    """Is a switched branch back on its parent at a point with odd harmonics ``odd`` (after a
    point with ``previous``; ``largest``: their largest norm on the branch)? Where they turned
    anti-parallel (the steps crossed the pitchfork) or have vanished (they crept towards it)."""
    return float(odd @ previous) < 0 or float(np.linalg.norm(odd)) <= VANISHED * largest


def _already_reached(response: FrequencyResponse, parent: Branch, sp: SpecialPoint,
                     tol: float) -> bool:
    """Has a branch switched from ``parent`` already come back to it at this doubling?"""
    for b in response.branches:
        if b.parent == parent.index and b.rejoin is not None and \
                b.rejoin[0] - tol <= sp.value <= b.rejoin[1] + tol:
            return True
    return False


def _switch(parent: Branch, sp: SpecialPoint, tr: _Tracer, tracer, options: FRFOptions
            ) -> tuple[Branch, np.ndarray, np.ndarray, bool] | str:
    """Start of the period-doubled branch at the period doubling ``sp`` of ``parent`` (its
    branch, first point and direction, and whether Hill's set at the doubling fails
    Liouville's check), or why there is none."""
    st = parent.settings
    child_settings = replace(st, harmonics=2 * st.harmonics, samples=2 * st.samples,
                             subharmonic=2 * st.subharmonic)
    fl = tr.hill_floquet(np.append(sp.coefficients.ravel(), sp.value))
    child = tracer(child_settings)
    base = np.append(embed(sp.coefficients).ravel(), sp.value)
    # Hill's eigenvector only from a set that holds Liouville's product; else the doubled
    # system's own critical direction (on the 10-inertia chain at H 12 Hill's vector at the
    # doubling gave a first step at cos 0.22 to the one the corrector landed on, this one 1.0)
    if _consistent(fl):
        direction = doubling_direction(fl, tr.ndof, st.harmonics, st.samples)
    else:
        direction = odd_null_direction(child.problem.evaluate(base)[1], child.ndof,
                                       child_settings.harmonics)
    start = None
    for step in (options.switch_step, options.switch_step / 4, options.switch_step / 16):
        # shorter first steps where the doubled branch bends sharply (a doubling next to a
        # fold, as on NLvib's example 03)
        start = branch_from(child.engine, base, np.append(direction.ravel(), 0.0), step)
        if start is not None:
            break
    if start is None:
        return _why_no_doubled_branch(child, parent, sp)
    branch = Branch(-1, parent.model, child_settings, parent=parent.index,
                    origin=parent.special.index(sp), vary=parent.vary)
    return branch, start[0], start[1], not _consistent(fl)


def odd_null_direction(jacobian: np.ndarray, ndof: int, harmonics: int) -> np.ndarray:
    """The critical motion at a period doubling from the doubled system itself: at the
    embedded period-q point the odd-harmonic block of the period-2q system's Jacobian
    (``jacobian``, its dR/da, H = ``harmonics`` of nu/2) is singular at the bifurcation
    (:func:`_why_no_doubled_branch`), and the block's smallest singular vector is the
    period-2q branch's direction there, whatever Hill's selection. Coefficients (ndof, 2H+1),
    odd harmonics only, unit max-norm with the largest coefficient +1
    (:func:`doubling_direction`'s convention)."""
    idx = odd_indices(ndof, harmonics)
    v = np.linalg.svd(jacobian[np.ix_(idx, idx)])[2][-1]
    out = np.zeros(ndof * (2 * harmonics + 1))
    out[idx] = v
    out = out.reshape(ndof, 2 * harmonics + 1)
    return out / out.flat[int(np.argmax(np.abs(out)))]


def _why_no_doubled_branch(child: _Tracer, parent: Branch, sp: SpecialPoint) -> str:
    """The doubled system's Jacobian at an embedded period-q point splits into its even-
    harmonic block (the parent's) and its odd-harmonic block; a period-2q branch bifurcates
    where the odd block's determinant changes sign between the branch points either side of
    the doubling. Where it keeps its sign, Hill's multiplier -1 is a near miss of the
    truncated spectrum (NLvib's example 03 at H 21: a pair of exponents 1.7e-3 off the line
    Im = nu/2, read as a real crossing; at H 32 the sign changes and the branch exists)."""
    idx = odd_indices(child.ndof, child.settings.harmonics)
    signs = []
    for pt in parent.points[sp.index: sp.index + 2]:
        value = pt.omega if pt.parameter is None else pt.parameter
        _, J = child.problem.evaluate(np.append(embed(pt.coefficients).ravel(), value))
        signs.append(np.linalg.slogdet(J[np.ix_(idx, idx)])[0])
    if len(signs) == 2 and signs[0] == signs[1]:
        return ("the doubled system's odd-harmonic Jacobian keeps its determinant's sign "
                f"across it, so no period-{2 * parent.q} branch bifurcates here at "
                f"H = {parent.settings.harmonics}: Hill's multiplier -1 is a near miss of the "
                "truncated spectrum; more harmonics resolve it")
    return "the corrector failed from every first step along the critical direction"
