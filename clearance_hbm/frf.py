"""Frequency-response curves: continuation of the harmonic balance in w with Hill stability,
located bifurcations and automatic switching onto period-doubled branches (Sections 3 and 5).

model -> residual Functions (formulation.residual) -> path following (continuation.
pseudo_arclength) with Floquet multipliers at every point (formulation.residual.hill and
continuation.floquet) -> branch results (clearance_hbm.branch).

Special points are found from sign changes between successive points of three test functions and
then located by regula falsi along the branch (every trial corrected onto it):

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
periodic with the doubled period and holds only the odd harmonics of w/(2q). That direction is
orthogonal to the period-q branch, so the corrector on the hyperplane a step away along it can
only land on the new branch. The new branch is followed until it leaves the frequency range or
returns to the period-q branch (its sub-harmonic content falls back towards zero), which is
where it meets the period-q branch at its other period doubling: that one is then not switched
again. Going the other way from the bifurcation (minus the eigenvector) gives the same orbits
shifted by q excitation periods, so it is not followed twice.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
from threadpoolctl import threadpool_limits

from continuation.floquet import FloquetResult, floquet
from continuation.pseudo_arclength import Continuation, ContinuationOptions, ContinuationPoint
from formulation import fourier
from formulation.equations import Model, numeric_equations
from formulation.errors import InputError, check_int, check_positive
from formulation.residual import HBSettings, build_residual

from .branch import (FOLD, NEIMARK_SACKER, PERIOD_DOUBLING, Branch, BranchPoint,
                     FrequencyResponse, SpecialPoint)
from .point import PointOptions, solve_point


#: a located period doubling / Neimark-Sacker point must have its critical multiplier(s) this
#: close to -1 / the unit circle
CRITICAL_TOL = 1e-3


@dataclass(frozen=True)
class FRFOptions:
    """Options of :func:`frequency_response`.

    stability : Floquet multipliers by Hill's method at every point (and the bifurcations that
        need them). branch_switching : start the period-doubled branch at every period doubling.
    max_period : largest response period (in excitation periods) reached by switching.
    max_branches : stop starting branches after this many.
    switch_step : first step along the critical eigenvector (scaled arc length).
    blas_threads : BLAS threads while the curve is computed (None: leave as is). The matrices
        here are small (a few hundred rows), where thread start-up costs more than it gains:
        one thread was 3.4 times faster than two on the 10-inertia chain on a 2-core machine.
    """

    continuation: ContinuationOptions = ContinuationOptions()
    point: PointOptions = PointOptions()
    stability: bool = True
    branch_switching: bool = True
    max_period: int = 4
    max_branches: int = 12
    switch_step: float = 0.02
    blas_threads: int | None = 1

    def __post_init__(self) -> None:
        if not isinstance(self.continuation, ContinuationOptions):
            raise InputError("continuation must be a ContinuationOptions")
        check_int("max_period", self.max_period, 1)
        check_int("max_branches", self.max_branches, 1)
        check_positive("switch_step", self.switch_step)
        if self.blas_threads is not None:
            check_int("blas_threads", self.blas_threads, 1)


@dataclass
class Progress:
    """What a progress display shows; passed to the callback after every point."""

    branch: int
    q: int
    omega: float
    Omega: float
    points: int
    total_points: int
    special: int
    elapsed: float
    done: bool = False


class _Tracer:
    """Residual, stability and continuation of one model structure at one discretisation."""

    def __init__(self, model: Model, settings: HBSettings, options: FRFOptions,
                 xscale: np.ndarray) -> None:
        self.model, self.settings, self.options = model, settings, options
        self.hb = hb = build_residual(model, settings)
        self.p = hb.parameter_vector(model)
        self.s = hb.residual_scale(self.p)
        eq = numeric_equations(model)
        self.damping_trace = float(np.trace(np.linalg.solve(eq.M, eq.C)))
        self.ndof = model.ndof
        RJ = hb.RJ
        p, s, nvar = self.p, self.s, hb.nvar

        def evaluate(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            r, Ja, Jw = RJ(y[:nvar], y[nvar], p)
            J = np.empty((nvar, nvar + 1))
            J[:, :nvar] = Ja.full()
            J[:, nvar:] = Jw.full()
            return r.full().ravel() / s, J / s

        scale = np.append(np.repeat(xscale, settings.size), model.reference_frequency())
        self.continuation = Continuation(evaluate, scale, options.continuation)
        self.hill_evaluations = 0
        self._hill_terms: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def _hill_linear(self, w: float) -> tuple[np.ndarray, np.ndarray]:
        """Delta1, Delta2 at w. They come from the linear part only: Delta2 does not depend on
        w and Delta1 is affine in it, so two evaluations of CasADi's symbolic linearisation
        (at w = 0 and w = 1) give them at every w exactly."""
        if self._hill_terms is None:
            A0, B0 = (m.full() for m in self.hb.hill_linear(0.0, self.p))
            A1, _ = (m.full() for m in self.hb.hill_linear(1.0, self.p))
            self._hill_terms = (A0, A1 - A0, B0)
        A0, dA, B = self._hill_terms
        return A0 + w * dA, B

    def floquet(self, y: np.ndarray, jacobian: np.ndarray | None = None) -> FloquetResult:
        """Multipliers at y; ``jacobian`` = [dR/da, dR/dw] / s there, if already known."""
        nvar = self.hb.nvar
        if jacobian is None:
            D0, D1, D2 = (m.full() for m in self.hb.hill(y[:nvar], y[nvar], self.p))
        else:
            D0 = jacobian[:, :nvar] * self.s
            D1, D2 = self._hill_linear(y[nvar])
        self.hill_evaluations += 1
        nu = y[nvar] / self.settings.subharmonic
        return floquet(D0, D1, D2, self.ndof, self.settings.harmonics, nu, self.damping_trace)


def _pd_test(f: FloquetResult) -> float:
    return float(np.prod(f.multipliers + 1.0).real)


def _ns_test(f: FloquetResult) -> float:
    mu = f.multipliers
    out = 1.0 + 0j
    for i in range(mu.size):
        for j in range(i + 1, mu.size):
            out *= mu[i] * mu[j] - 1.0
    return float(out.real)


def _xscale(model: Model, coefficients: np.ndarray) -> np.ndarray:
    """Per-coordinate scale of the coefficients: their size at the start, not below a
    thousandth of the largest clearance (so a coordinate at rest still counts)."""
    eq = numeric_equations(model)
    b = max([max(c.b_plus, c.b_minus) for c in eq.couplings] or [1.0])
    size = np.abs(coefficients).max(axis=1)
    return np.maximum(size, max(1e-3 * b, 1e-3 * float(size.max())))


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
    doubling: Re or Im of e^(i nu t/2) p(t), p the Hill eigenvector of the multiplier nearest -1
    (one is a multiple of the other), sampled and projected; unit max-norm."""
    k = int(np.argmin(np.abs(f.multipliers + 1.0)))
    v = f.vectors[:, k].reshape(ndof, 2 * harmonics + 1)
    tau = fourier.sample_times(2 * samples)  # child time tau' = nu t / 2
    p = v @ fourier.basis(harmonics, 2.0 * tau).T  # p(t) at nu t = 2 tau'
    z = np.exp(1j * tau) * p
    part = z.real if np.linalg.norm(z.real) >= np.linalg.norm(z.imag) else z.imag
    c = fourier.project(part, 2 * harmonics)
    return c / np.abs(c).max()


def frequency_response(model: Model, omega_start: float, omega_end: float,
                       settings: HBSettings = HBSettings(), options: FRFOptions = FRFOptions(),
                       progress: Callable[[Progress], None] | None = None) -> FrequencyResponse:
    """Periodic responses of ``model`` from ``omega_start`` to ``omega_end`` (rad/s; downwards if
    omega_end < omega_start), with stability, special points and switched branches.

    The first branch starts from the single-frequency solve at ``omega_start`` (the foundation's
    default guess) with period ``settings.subharmonic`` excitation periods. ``progress`` is
    called with a :class:`Progress` after every point.
    """
    if not isinstance(options, FRFOptions):
        raise InputError("options must be an FRFOptions")
    if options.blas_threads is None:
        return _frequency_response(model, omega_start, omega_end, settings, options, progress)
    with threadpool_limits(limits=options.blas_threads, user_api="blas"):
        return _frequency_response(model, omega_start, omega_end, settings, options, progress)


def _frequency_response(model: Model, omega_start: float, omega_end: float,
                        settings: HBSettings, options: FRFOptions,
                        progress: Callable[[Progress], None] | None) -> FrequencyResponse:
    for name, v in (("omega_start", omega_start), ("omega_end", omega_end)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or \
                not math.isfinite(v) or v <= 0:
            raise InputError(f"{name} must be a finite number > 0 (got {v!r})")
    if omega_start == omega_end:
        raise InputError("omega_start and omega_end must differ")
    w_lo, w_hi = sorted((float(omega_start), float(omega_end)))
    start = solve_point(model, float(omega_start), settings, options.point)
    response = FrequencyResponse(model, settings, options={
        "omega_start": float(omega_start), "omega_end": float(omega_end),
        "stability": options.stability, "branch_switching": options.branch_switching,
        "max_period": options.max_period})
    if not start.converged:
        raise InputError(f"no periodic solution found at the start frequency {omega_start:g} "
                         f"rad/s: {start.message}")
    if start.note:
        raise InputError(f"at the start frequency {omega_start:g} rad/s: {start.note}; start "
                         "the sub-harmonic branch where it exists, or let branch switching "
                         "reach it from the period-1 curve")
    clock = time.perf_counter()
    xscale = _xscale(model, start.coefficients)
    tracers: dict[HBSettings, _Tracer] = {}

    def tracer(st: HBSettings) -> _Tracer:
        if st not in tracers:
            tracers[st] = _Tracer(model, st, options, xscale)
        return tracers[st]

    first = tracer(settings)
    y0 = np.append(start.coefficients.ravel(), float(omega_start))
    total = _trace(Branch(0, model, settings), first, y0, None, np.sign(omega_end - omega_start),
                   w_lo, w_hi, options, response, progress, clock, 0)
    # Doublings are switched in the order found; each is checked when its turn comes, so a
    # doubling where an earlier switched branch came back is not switched again.
    pending = [(response.branches[0], sp) for sp in response.branches[0].special]
    while pending and options.branch_switching:
        parent, sp = pending.pop(0)
        if sp.kind != PERIOD_DOUBLING or 2 * parent.q > options.max_period:
            continue
        if _already_reached(response, parent, sp):
            sp.detail += "; its period-doubled branch was reached from another doubling"
            continue
        if len(response.branches) >= options.max_branches:
            response.message += "; max_branches reached, not every doubling switched"
            break
        tr = tracers[parent.settings]
        child = _switch(parent, sp, tr, tracer, options)
        if child is None:
            sp.detail += "; switching onto the period-doubled branch failed"
            continue
        branch, y1, t1 = child
        branch.index = len(response.branches)
        total = _trace(branch, tracers[branch.settings], y1, t1, 0.0, w_lo, w_hi, options,
                       response, progress, clock, total)
        pending += [(branch, s) for s in branch.special]
    if progress is not None:
        last = response.branches[-1]
        progress(Progress(last.index, last.q, last.points[-1].omega if last.points else 0.0,
                          (last.points[-1].omega if last.points else 0.0)
                          / response.reference_frequency, len(last), total,
                          len(response.special_points), time.perf_counter() - clock, True))
    response.message = (f"{len(response.branches)} branch(es), {total} points, "
                        f"{len(response.special_points)} special point(s) in "
                        f"{time.perf_counter() - clock:.3g} s" + response.message)
    return response


def _trace(branch: Branch, tr: _Tracer, y0: np.ndarray, direction_vec: np.ndarray | None,
           direction: float, w_lo: float, w_hi: float, options: FRFOptions,
           response: FrequencyResponse, progress, clock: float, total: int) -> int:
    """Follow one branch, filling its points and special points; returns the running total."""
    response.branches.append(branch)
    cont = tr.continuation
    evals0, hill0 = cont.evaluations, tr.hill_evaluations
    w_r = response.reference_frequency
    prev: tuple[ContinuationPoint, float, float, float] | None = None
    odd_prev = None
    z_first = None
    for cp in cont.follow(y0, w_lo, w_hi, direction or 1.0, direction_vec):
        fl = tr.floquet(cp.y, cp.jacobian) if options.stability else None
        coeffs = cp.y[:-1].reshape(tr.ndof, tr.settings.size).copy()
        branch.points.append(BranchPoint(cp.w, coeffs, None if fl is None else fl.multipliers,
                                         None if fl is None else fl.stable, cp.corrections,
                                         cp.residual))
        total += 1
        g_f = float(cp.tangent[-1])
        g_pd = _pd_test(fl) if fl is not None else 1.0
        g_ns = _ns_test(fl) if fl is not None and tr.ndof > 1 else 1.0
        if prev is not None:
            p_cp, p_f, p_pd, p_ns = prev
            index = len(branch.points) - 2
            if p_f * g_f < 0:
                _locate(branch, tr, FOLD, p_cp, cp, p_f, g_f, index, options)
            if fl is not None and p_pd * g_pd < 0:
                _locate(branch, tr, PERIOD_DOUBLING, p_cp, cp, p_pd, g_pd, index, options)
            if fl is not None and p_ns * g_ns < 0:
                _locate(branch, tr, NEIMARK_SACKER, p_cp, cp, p_ns, g_ns, index, options)
        prev = (cp, g_f, g_pd, g_ns)
        odd = _odd_part(cp.y, tr) if branch.parent is not None else None
        if odd is not None and odd_prev is not None:
            # a switched branch is back on its parent where its odd harmonics pass through
            # zero: beyond, the same orbits follow shifted by the parent's period (the
            # pitchfork's other side), so consecutive odd parts turn anti-parallel
            if odd @ odd_prev < 0:
                branch.points.pop()
                total -= 1
                # a fold located on the last segments is the pitchfork itself, where w has its
                # extremum along the doubled branch (w - w* ~ eps^2): the parent's doubling
                last = len(branch.points) - 2
                branch.special = [sp for sp in branch.special
                                  if sp.index < last or sp.kind != FOLD]
                w_a = branch.points[-1].omega
                branch.rejoin = (min(w_a, cp.w), max(w_a, cp.w))
                branch.message = (f"returned to the period-{branch.q // 2} branch between Omega "
                                  f"{branch.rejoin[0] / w_r:.6g} and {branch.rejoin[1] / w_r:.6g}")
                break
        odd_prev = odd
        if progress is not None:
            progress(Progress(branch.index, branch.q, cp.w, cp.w / w_r, len(branch.points),
                              total, len(response.special_points), time.perf_counter() - clock))
        z = cp.y / cont.scale
        if z_first is None:
            z_first = z
        elif cp.arclength > 10 * options.continuation.max_step and \
                np.linalg.norm(z - z_first) < options.continuation.max_step:
            branch.message = "the branch closed on itself (an isola)"
            break
    else:
        last = branch.points[-1].omega if branch.points else float("nan")
        branch.message = f"{cont.message} (last point at Omega {last / w_r:.8g})"
    if branch.unconfirmed:
        branch.message += (f"; {branch.unconfirmed} sign change(s) of a multiplier test function "
                           "without a critical multiplier (the selection of the Floquet exponents "
                           "changed) not reported")
    branch.evaluations = cont.evaluations - evals0 + tr.hill_evaluations - hill0
    branch.invalidate()
    return total


def _odd_part(y: np.ndarray, tr: _Tracer) -> np.ndarray:
    """Scaled coefficients of the odd harmonics (of the branch's base frequency)."""
    A = (y[:-1] / tr.continuation.scale[:-1]).reshape(tr.ndof, tr.settings.size)
    k = np.arange(1, tr.settings.harmonics + 1)
    odd = np.flatnonzero(k % 2 == 1)
    return np.concatenate([A[:, 2 * odd + 1], A[:, 2 * odd + 2]], axis=1).ravel()


def _locate(branch: Branch, tr: _Tracer, kind: str, a: ContinuationPoint, b: ContinuationPoint,
            g_a: float, g_b: float, index: int, options: FRFOptions) -> None:
    cont = tr.continuation
    cache: dict[int, FloquetResult] = {}

    def test(pt: ContinuationPoint) -> float:
        if kind == FOLD:
            return float(pt.tangent[-1])
        f = cache[id(pt)] = tr.floquet(pt.y, pt.jacobian)
        return _pd_test(f) if kind == PERIOD_DOUBLING else _ns_test(f)

    found = cont.locate(a, b, test, g_a, g_b)
    if found is None:
        found, how = (a if abs(g_a) < abs(g_b) else b), "not refined (corrector failed)"
    else:
        how = "located"
    fl = cache.get(id(found)) or (tr.floquet(found.y) if options.stability else None)
    detail = how
    # A sign change of a multiplier test function without a critical multiplier at the located
    # point comes from the selection of the Floquet exponents changing between two points,
    # not from a bifurcation: such a zero is not reported (the branch message counts them).
    if kind == NEIMARK_SACKER and fl is not None:
        pair = fl.multipliers[np.argsort(np.abs(np.abs(fl.multipliers) - 1.0))[:2]]
        if np.all(np.abs(pair.imag) < 1e-6):
            return  # a real pair with product 1: not a Neimark-Sacker point
        if np.max(np.abs(np.abs(pair) - 1.0)) > CRITICAL_TOL:
            branch.unconfirmed += 1
            return
        detail += f"; critical pair {pair[0]:.4g}, {pair[1]:.4g}"
    if kind == PERIOD_DOUBLING and fl is not None:
        k = int(np.argmin(np.abs(fl.multipliers + 1.0)))
        if abs(fl.multipliers[k] + 1.0) > CRITICAL_TOL:
            branch.unconfirmed += 1
            return
        detail += f"; multiplier {fl.multipliers[k].real:.6g}"
    coeffs = found.y[:-1].reshape(tr.ndof, tr.settings.size).copy()
    branch.special.append(SpecialPoint(kind, found.w, branch.index, index, coeffs,
                                       None if fl is None else fl.multipliers, detail))
    branch.special.sort(key=lambda sp: sp.index)


def _already_reached(response: FrequencyResponse, parent: Branch, sp: SpecialPoint) -> bool:
    """Has a branch switched from ``parent`` already come back to it at this doubling?"""
    tol = 1e-3 * response.reference_frequency
    for b in response.branches:
        if b.parent == parent.index and b.rejoin is not None and \
                b.rejoin[0] - tol <= sp.omega <= b.rejoin[1] + tol:
            return True
    return False


def _switch(parent: Branch, sp: SpecialPoint, tr: _Tracer, tracer, options: FRFOptions
            ) -> tuple[Branch, np.ndarray, np.ndarray] | None:
    """Start of the period-doubled branch at the period doubling ``sp`` of ``parent``."""
    st = parent.settings
    child_settings = replace(st, harmonics=2 * st.harmonics, samples=2 * st.samples,
                             subharmonic=2 * st.subharmonic)
    y_pd = np.append(sp.coefficients.ravel(), sp.omega)
    fl = tr.floquet(y_pd)
    direction = doubling_direction(fl, tr.ndof, st.harmonics, st.samples)
    child_tr = tracer(child_settings)
    cont = child_tr.continuation
    base = np.append(embed(sp.coefficients).ravel(), sp.omega)
    t = np.append(direction.ravel(), 0.0) / cont.scale
    t /= np.linalg.norm(t)
    z_pred = base / cont.scale + options.switch_step * t
    trial = cont.correct(z_pred, t)
    if trial is None:
        return None
    z1 = trial[0]
    branch = Branch(-1, parent.model, child_settings, parent=parent.index,
                    origin=parent.special.index(sp))
    return branch, z1 * cont.scale, t
