"""Named response measures of a harmonic-balance solution, as CasADi Functions of (a, w).

A solution is the coefficient vector ``a`` of the truncated Fourier series of Eq. (7), per degree
of freedom [c0, c1, s1, ..., cH, sH] of the base frequency nu = w/q, degree of freedom after
degree of freedom (:mod:`formulation.fourier`, :class:`formulation.residual.HBSettings`), at
excitation frequency w. A measure reduces one signal x(tau) of it (a series of the same form) to
a number J(a, w):

    rms         rms of the oscillating part, sqrt(sum_k (c_k^2 + s_k^2) / 2)  (Parseval)
    mean        c0
    max, min    the extremes of the truncated series, exactly (not the largest of samples)
    p2p         max - min
    max_abs     max(max, -min)
    harmonic:K  sqrt(c^2 + s^2) of harmonic index K q: the amplitude at K times the excitation
                frequency (K >= 1)
    torque_p2p  peak-to-peak of the clearance torque K_e f_s(delta(t)) (Eq. 1)

The signal is chosen by a suffix ``@SELECTOR``: the name of a connection of a chain (relative
displacement across it, u = th_i - th_j), the name of a coordinate (``model.dof_names``), or
``accel:INERTIA``, the absolute acceleration of an inertia of a chain (the rattle measure of the
paper's Fig. 5 and Table 2). Without a suffix the signal is ``model.output_selector()``, the first
clearance's relative displacement. ``torque_p2p`` needs a clearance.

Extremes. max_tau x(tau) of a trigonometric polynomial is found on a dense sampling and refined
by a safeguarded Newton iteration on x'(tau) = 0 to |dtau| < 1e-14 (:func:`series_maxima`). By
the envelope theorem its derivative with respect to the coefficients is the basis row at the
maximiser, d max / dc = Gamma(tau*) (Eq. 11), wherever the maximiser is unique; through the
linear map from (a, w) to the signal's coefficients CasADi's chain rule then gives dJ/da and
dJ/dw (the latter nonzero only for accelerations, whose coefficients carry nu^2). The extreme is
a :class:`casadi.Callback` with ``has_jacobian``/``get_jacobian``; its Jacobian is built from a
second Callback for tau*(c), whose own Jacobian (implicit function theorem on x'(tau*; c) = 0:
dtau*/dc = -Gamma'(tau*) / x''(tau*)) gives CasADi the exact Hessian
d2 max / dc2 = -Gamma'(tau*)' Gamma'(tau*) / x''(tau*), so IPOPT can use exact second
derivatives.

Measures are built per model structure and :class:`HBSettings` (ndof, H, q): the CasADi graph
takes the model's parameter vector p as an input (:attr:`Measure.parametric`), is cached by
structure, and each :class:`Measure` fixes p to its model's values.

Limits. Where the maximiser is not unique (two equal peaks, e.g. an even series at its symmetric
maxima, or max_abs with max = -min) the extreme is not differentiable: the gradient returned is
that of one maximiser (one element of the Clarke subdifferential), and finite differences there
disagree. A maximum with x''(tau*) = 0 has an infinite Hessian. rms and harmonic:K are not
differentiable at zero amplitude, torque_p2p not where an extreme of delta sits on a transition
(the law's kink). The search finds the global maximum unless one sampling interval (2 pi /
(8 (2H+1))) holds three or more stationary points. A smoothed clearance law is checked to be
monotone at the model's parameter values only.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from . import fourier
from .chain import TorsionalChain
from .clearance import Clearance
from .equations import Model, numeric_equations, symbols
from .errors import InputError
from .residual import HBSettings

#: The measure names :func:`parse_measure` accepts (``harmonic:K`` with an integer K >= 1).
MEASURES = ("rms", "p2p", "max", "min", "max_abs", "mean", "harmonic:K", "torque_p2p")

_DESCRIPTION = {
    "rms": "rms of the oscillating part of",
    "p2p": "peak-to-peak of",
    "max": "maximum of",
    "min": "minimum of",
    "max_abs": "maximum absolute value of",
    "mean": "mean of",
    "torque_p2p": "peak-to-peak torque of",
}


# -- exact extremes of a truncated Fourier series ----------------------------------------------
def _candidate_maxima(C: np.ndarray) -> tuple[np.ndarray, ...]:
    """The search of :func:`series_maxima` for the rows of C (m, 2H+1), each finite and not
    constant, all at once: (row, value, tau) of every refined candidate, and each row's best
    sample (value, tau)."""
    H = (C.shape[1] - 1) // 2
    amp = fourier.amplitudes(C)
    n = 8 * (2 * H + 1)
    h = 2.0 * np.pi / n
    dC = C @ fourier.derivative(H).T
    x, g = fourier.sample(C, n), fourier.sample(dC, n)
    k = np.arange(1, H + 1)
    scale = np.abs(C[:, 0]) + amp.sum(axis=1)
    level = x.max(axis=1) - (amp @ (k * k)) * h * h / 8.0 - 1e-14 * scale
    xn, gn = np.roll(x, -1, axis=1), np.roll(g, -1, axis=1)
    rows, cells = np.nonzero((g > 0.0) & (gn <= 0.0) & (np.maximum(x, xn) >= level[:, None]))
    best_tau = np.argmax(x, axis=1) * h
    best = fourier.series_at(C, best_tau)
    # x' = 0 in every candidate interval at once (Newton kept in the bracket); where the
    # pointwise x' at an end disagrees with the FFT's sign, x' is zero to rounding there
    lo, hi = cells * h, (cells + 1) * h
    t = fourier.bracketed_roots(dC[rows], np.zeros(rows.size), lo, hi,
                                fourier.series_at(dC[rows], lo)) if rows.size else lo
    values = fourier.series_at(C[rows], t) if rows.size else lo
    return rows, values, t % (2.0 * np.pi), best, best_tau


def series_maxima(c: np.ndarray) -> np.ndarray:
    """Local maxima of x(tau) = c0 + sum_k c_k cos k tau + s_k sin k tau (Eq. 7) that can be
    the global one: rows (value, tau), tau in [0, 2 pi), largest value first.

    The series is sampled at n = 8 (2H+1) points (spacing h); every interval whose samples of x'
    change sign from + to - and whose larger sample is within M h^2 / 8 of the best sample
    (M = sum k^2 |X_k| >= |x''|: the global maximum lies within h/2 of a sample, so it is in such
    an interval) is refined by :func:`formulation.fourier.bracketed_roots` on x'. The first row
    is the exact maximum of the truncated series unless an interval holds three or more
    stationary points (extrema closer than h; then one of its peaks is found). The maximiser is
    unique when the second row's value is below the first's.
    """
    c = np.asarray(c, dtype=float).ravel()
    if c.size % 2 != 1:
        raise InputError(f"a series needs 2H+1 coefficients (got {c.size})")
    if not np.all(np.isfinite(c)):
        return np.array([[math.nan, math.nan]])
    if c.size == 1 or not np.any(fourier.amplitudes(c) > 0.0):
        return np.array([[float(c[0]), 0.0]])  # constant: every tau is a maximiser
    _, values, taus, best, best_tau = _candidate_maxima(c[None, :])
    rows = list(zip(values, taus))
    if not rows or max(r[0] for r in rows) < best[0]:
        # never below the best sample (a safeguard for the pathological case above)
        rows.append((float(best[0]), float(best_tau[0])))
    return np.array(sorted(rows, key=lambda r: -r[0]))


def series_max_rows(C: np.ndarray) -> np.ndarray:
    """max_tau of each row's series, C (m, 2H+1): :func:`series_maxima`'s search (the same
    candidates, refinement and safeguard) for all rows at once, for the values of a measure
    along a whole branch."""
    C = np.asarray(C, dtype=float)
    finite = np.all(np.isfinite(C), axis=1)
    out = np.where(finite, C[:, 0], math.nan)
    live = finite & np.any(fourier.amplitudes(C) > 0.0, axis=1) if C.shape[1] > 1 else \
        np.zeros(C.shape[0], bool)
    if live.any():
        rows, values, _, best, _ = _candidate_maxima(C[live])
        np.maximum.at(best, rows, values)
        out[live] = best
    return out


_MEMO: dict[bytes, tuple[float, float]] = {}


def series_max(c: np.ndarray) -> tuple[float, float]:
    """(max_tau x(tau), tau*) of the truncated series with coefficients c (see
    :func:`series_maxima`)."""
    c = np.ascontiguousarray(c, dtype=float).ravel()
    key = c.tobytes()
    hit = _MEMO.get(key)
    if hit is None:
        # the value and its gradient are asked for at the same coefficients one after the other
        # (CasADi evaluates the Callback and then its Jacobian): search once
        if len(_MEMO) > 256:
            _MEMO.clear()
        value, tau = series_maxima(c)[0]
        hit = _MEMO[key] = (float(value), float(tau))
    return hit


def _basis(H: int, tau: Any, order: int = 0) -> Any:
    """Gamma(tau) of Eq. (11) as a CasADi column, or its ``order``-th tau-derivative:
    d^m/dtau^m cos(k tau) = k^m cos(k tau + m pi/2), likewise for sin."""
    shift = order * np.pi / 2.0
    rows = [1.0 if order == 0 else 0.0]
    for k in range(1, H + 1):
        rows += [k**order * ca.cos(k * tau + shift), k**order * ca.sin(k * tau + shift)]
    return ca.vertcat(*rows)


class _ArgMax(ca.Callback):
    """c -> tau*, the maximiser of the series; Jacobian by the implicit function theorem on
    x'(tau*; c) = 0: dtau*/dc = -Gamma'(tau*)' / x''(tau*)."""

    def __init__(self, H: int) -> None:
        ca.Callback.__init__(self)
        self.H = H
        self.construct(f"series_argmax_{H}", {})

    def get_n_in(self) -> int:
        return 1

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(fourier.size(self.H), 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(1, 1)

    def eval(self, arg: list) -> list:
        return [series_max(np.asarray(arg[0]))[1]]

    def uses_output(self) -> bool:
        return True  # the Jacobian is a function of tau* itself

    def has_jacobian(self) -> bool:
        return True

    def get_jacobian(self, name: str, inames: list, onames: list, opts: dict) -> ca.Function:
        c = ca.SX.sym("c", fourier.size(self.H))
        tau = ca.SX.sym("tau")
        d1, d2 = _basis(self.H, tau, 1), _basis(self.H, tau, 2)
        return ca.Function(name, [c, tau], [-d1.T / ca.dot(d2, c)], inames, onames, opts)


class _SeriesMax(ca.Callback):
    """c -> max_tau x(tau; c); Jacobian by the envelope theorem, d max/dc = Gamma(tau*)', as a
    CasADi expression of tau*(c) so that it can be differentiated once more."""

    def __init__(self, H: int) -> None:
        ca.Callback.__init__(self)
        self.H = H
        self.argmax = _ArgMax(H)  # kept alive: the Jacobian Function calls it
        self.construct(f"series_max_{H}", {})

    def get_n_in(self) -> int:
        return 1

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(fourier.size(self.H), 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(1, 1)

    def eval(self, arg: list) -> list:
        return [series_max(np.asarray(arg[0]))[0]]

    def has_jacobian(self) -> bool:
        return True

    def get_jacobian(self, name: str, inames: list, onames: list, opts: dict) -> ca.Function:
        c = ca.MX.sym("c", fourier.size(self.H))
        out = ca.MX.sym("out", ca.Sparsity(1, 1))  # nominal output, not used
        return ca.Function(name, [c, out], [_basis(self.H, self.argmax(c)).T], inames, onames,
                           opts)


_SERIES_MAX: dict[int, _SeriesMax] = {}


def series_max_function(harmonics: int) -> ca.Callback:
    """The CasADi Callback c (2H+1) -> max of the series, one per H (kept alive here)."""
    if harmonics not in _SERIES_MAX:
        _SERIES_MAX[harmonics] = _SeriesMax(harmonics)
    return _SERIES_MAX[harmonics]


# -- selectors: which signal ---------------------------------------------------------------------
@dataclass(frozen=True)
class _Selector:
    name: str
    kind: str  # "displacement" or "acceleration"
    description: str
    unit: str
    row: np.ndarray | None = None  # displacement = A row (chain coordinates)
    inertia: int = -1  # acceleration: index of the inertia
    clearance: str | None = None  # name of the coupling whose relative displacement this is


def _chain_of(model: Model) -> TorsionalChain | None:
    if isinstance(model, TorsionalChain):
        return model
    to_chain = getattr(model, "to_chain", None)  # TwoDofModel: same parameters, same coordinates
    return to_chain() if callable(to_chain) else None


def _selectors(model: Model) -> dict[str, _Selector]:
    out: dict[str, _Selector] = {}
    couplings = numeric_equations(model).couplings
    clearance_names = {c.name for c in couplings}
    chain = _chain_of(model)
    if chain is not None:
        for e in chain.connections:
            out[e.name] = _Selector(e.name, "displacement",
                                    f"relative displacement across {e.name}", "rad",
                                    row=chain.selector(e),
                                    clearance=e.name if e.name in clearance_names else None)
    else:
        for c in couplings:
            out[c.name] = _Selector(c.name, "displacement",
                                    f"relative displacement across {c.name}", "rad",
                                    row=np.asarray(c.selector, dtype=float), clearance=c.name)
    for i, name in enumerate(model.dof_names):
        out.setdefault(name, _Selector(name, "displacement", f"coordinate {name}", "rad",
                                       row=np.eye(model.ndof)[i]))
    if chain is not None:
        for i, name in enumerate(chain.inertia_names):
            out[f"accel:{name}"] = _Selector(f"accel:{name}", "acceleration",
                                             f"absolute acceleration of {name}", "rad/s^2",
                                             inertia=i)
    return out


def _default_selector(model: Model) -> _Selector:
    couplings = numeric_equations(model).couplings
    row = np.asarray(model.output_selector(), dtype=float)
    if couplings:
        c = couplings[0]
        return _Selector(c.name, "displacement", f"relative displacement across {c.name}", "rad",
                         row=row, clearance=c.name)
    name = model.dof_names[0]
    return _Selector(name, "displacement", f"coordinate {name}", "rad", row=row)


# -- the measure -------------------------------------------------------------------------------
class _Core:
    """The CasADi graph of one measure for one model structure and (H, q); inputs (a, w, p)."""

    def __init__(self, model: Model, settings: HBSettings, measure: str, K: int,
                 sel: _Selector, name: str) -> None:
        H, q, n = settings.harmonics, settings.subharmonic, model.ndof
        size = fourier.size(H)
        p, named = symbols(model)
        a, w = ca.MX.sym("a", n * size), ca.MX.sym("w")
        A = ca.reshape(a, size, n)  # column j: the block of degree of freedom j
        if sel.kind == "acceleration":
            s = _acceleration(model, named, A, w, settings, sel.inertia)
        else:
            s = ca.mtimes(A, ca.DM(sel.row))
        top = series_max_function(H)
        hi, lo = ca.MX.sym("hi"), ca.MX.sym("lo")  # max s and max -s, given (see values)
        J = self._value(model, named, measure, K, q, sel, s, top(s), top(-s))
        J_given = self._value(model, named, measure, K, q, sel, s, hi, lo)
        fname = "measure_" + re.sub(r"\W", "_", name)
        self.a, self.w, self.p, self.J = a, w, p, J
        self.parametric = ca.Function(fname, [a, w, p], [J], ["a", "w", "p"], ["J"])
        self.series = ca.Function(fname + "_series", [a, w, p], [s], ["a", "w", "p"], ["x"])
        self.given = ca.Function(fname + "_given", [a, w, p, hi, lo], [J_given],
                                 ["a", "w", "p", "hi", "lo"], ["J"])

    @staticmethod
    def _value(model: Model, named: dict, measure: str, K: int, q: int, sel: _Selector,
               s: ca.MX, hi: ca.MX, lo: ca.MX) -> ca.MX:
        """J of the signal coefficients s, hi = max s(tau) and lo = max -s(tau)."""
        if measure == "mean":
            J = s[0]
        elif measure == "rms":
            J = ca.sqrt(0.5 * ca.sumsqr(s[1:]))
        elif measure == "harmonic":
            m = K * q
            J = ca.sqrt(s[2 * m - 1] ** 2 + s[2 * m] ** 2)
        elif measure == "max":
            J = hi
        elif measure == "min":
            J = -lo
        elif measure == "p2p":
            J = hi + lo
        elif measure == "max_abs":
            J = ca.fmax(hi, lo)
        else:  # torque_p2p
            c = next(c for c in model.equations(named).couplings if c.name == sel.clearance)
            # K_e f_s is nondecreasing (slopes alpha >= 0 and 1, Eq. 1): its extremes over the
            # period are K_e f_s at the extremes of delta(t) (checked for a smoothed law by
            # _check_monotone), so the torque needs no series of its own
            law = c.clearance
            J = c.stiffness * (law.force(hi, c.alpha, c.b_plus, c.b_minus)
                               - law.force(-lo, c.alpha, c.b_plus, c.b_minus))
        return J

    @cached_property
    def derivatives(self) -> ca.Function:
        """(a, w, p) -> J, dJ/da, dJ/dw, dJ/dp."""
        a, w, p, J = self.a, self.w, self.p, self.J
        return ca.Function(self.parametric.name() + "_jac", [a, w, p],
                           [J, ca.jacobian(J, a), ca.jacobian(J, w), ca.jacobian(J, p)],
                           ["a", "w", "p"], ["J", "dJ_da", "dJ_dw", "dJ_dp"])


def _acceleration(model: Model, named: dict, A: ca.MX, w: ca.MX, settings: HBSettings,
                  inertia: int) -> ca.MX:
    """Coefficients of th_i''(t) of a chain's inertia i.

    th = 1 th_c + S r (chain coordinates r, :meth:`TorsionalChain.relative_basis`), so
    th_i'' = S_i r'' + th_c''. d/dt = nu d/dtau brings nu^2 Xi^2 to r (Eq. 12b). J' S = 0 makes
    the rigid-body equation sum_i J_i th_i'' = sum of the external torques, so
    th_c'' = T(t) / sum J: the torques' harmonic j sits at index j q. A grounded chain has S = I
    and no rigid-body mode.
    """
    chain = _chain_of(model)
    assert chain is not None
    H, q = settings.harmonics, settings.subharmonic
    size, n = fourier.size(H), len(chain.inertias)
    D = fourier.derivative(H)
    nu = w / q
    if chain.grounded:
        return nu**2 * ca.mtimes(ca.DM(D @ D), A[:, inertia])
    J = ca.vertcat(*[named[name] for name in chain.inertia_names])
    P = np.zeros((n - 1, n))  # r_k = th_k - th_(k+1), the chain's relative coordinates
    P[np.arange(n - 1), np.arange(n - 1)], P[np.arange(n - 1), np.arange(1, n)] = 1.0, -1.0
    S = ca.solve(ca.vertcat(ca.DM(P), J.T), ca.DM(np.eye(n)[:, : n - 1]))
    relative = nu**2 * ca.mtimes([ca.DM(D @ D), A, S[inertia, :].T])
    torque: list[Any] = [0.0] * size
    for t in chain.torques:
        mean, terms = t.excitation.symbolic_terms(named, mean=f"{t.name}.Tm", amp=f"{t.name}.Tp",
                                                  phase=f"{t.name}.phi")
        torque[0] = torque[0] + mean
        for order, cos, sin in terms:
            k = order * q
            if k > H:
                raise InputError(f"harmonics must be >= {k} to hold excitation order {order} "
                                 f"with subharmonic={q} (got {H})")
            torque[2 * k - 1] = torque[2 * k - 1] + cos
            torque[2 * k] = torque[2 * k] + sin
    return relative + ca.vertcat(*torque) / ca.sum1(J)


_CORES: dict[tuple, _Core] = {}


@dataclass(frozen=True, eq=False)
class Measure:
    """One named measure J(a, w) of a model's harmonic-balance solutions.

    ``function``: casadi.Function (a, w) -> J (scalar) with the model's parameters fixed;
    ``parametric``: the same with the parameter vector p as third input (ordered as
    ``parameter_names``), shared by all models of one structure; ``series``: (a, w) -> the
    coefficients [c0, c1, s1, ...] of the measured signal; ``label``: what it is, with its unit.
    """

    name: str
    label: str
    unit: str
    function: ca.Function = field(repr=False)
    series: ca.Function = field(repr=False)
    parametric: ca.Function = field(repr=False)
    parameter_names: tuple[str, ...] = field(repr=False)
    parameter_values: np.ndarray = field(repr=False)
    nvar: int = field(repr=False)
    _core: _Core = field(repr=False)

    def _a(self, a: np.ndarray) -> np.ndarray:
        a = np.asarray(a, dtype=float).ravel()  # (ndof, 2H+1) rows are the DOF blocks
        if a.size != self.nvar:
            raise InputError(f"measure {self.name}: a must have {self.nvar} entries "
                             f"(got {a.size})")
        return a

    def value(self, a: np.ndarray, w: float) -> float:
        """J at coefficients a (flat or (ndof, 2H+1)) and excitation frequency w (rad/s)."""
        return float(self.function(self._a(a), float(w)))

    def values(self, a: np.ndarray, w: np.ndarray) -> np.ndarray:
        """J at many points at once: rows of ``a`` (m, nvar), frequencies ``w`` (m,); the same
        values as :meth:`value` (the extremes by :func:`series_max_rows`), at a fraction of
        its cost for a whole branch."""
        a = np.asarray(a, dtype=float).reshape(-1, self.nvar)
        w = np.asarray(w, dtype=float).ravel()
        m = a.shape[0]
        if m == 0:
            return np.empty(0)
        p = np.repeat(np.asarray(self.parameter_values, float).reshape(-1, 1), m, axis=1)
        S = np.asarray(self._core.series.map(m)(a.T, w.reshape(1, -1), p), float).T
        hi, lo = series_max_rows(S), series_max_rows(-S)
        J = self._core.given.map(m)(a.T, w.reshape(1, -1), p, hi.reshape(1, -1),
                                    lo.reshape(1, -1))
        return np.asarray(J, float).ravel()

    def signal(self, a: np.ndarray, w: float) -> np.ndarray:
        """Coefficients [c0, c1, s1, ..., cH, sH] (base frequency w/q) of the measured signal."""
        return np.asarray(self.series(self._a(a), float(w)), dtype=float).ravel()

    def gradient(self, a: np.ndarray, w: float) -> tuple[np.ndarray, float]:
        """(dJ/da, dJ/dw), exact (valid where the extremes' maximisers are unique)."""
        _, da, dw, _ = self._core.derivatives(self._a(a), float(w), self.parameter_values)
        return np.asarray(da, dtype=float).ravel(), float(dw)

    def parameter_gradient(self, a: np.ndarray, w: float) -> np.ndarray:
        """dJ/dp at fixed (a, w), ordered as ``parameter_names`` (for clutch-parameter
        optimisation, together with the solution's sensitivity da/dp)."""
        dp = self._core.derivatives(self._a(a), float(w), self.parameter_values)[3]
        return np.asarray(dp, dtype=float).ravel()


def _check_monotone(law: Clearance, name: str, text: str) -> None:
    """torque_p2p takes K f_s at the extremes of delta, which needs f_s nondecreasing. The exact
    law is (slopes alpha >= 0 and 1); the smoothed one, |x| ~ x tanh(s x), overshoots near each
    transition and dips by about 0.1 (1 - alpha) below alpha within about 1/s of it, so it is
    checked on a fine grid around both transitions (elsewhere its slope is alpha or 1)."""
    if law.exact:
        return
    s = law.sharpness
    d = np.concatenate([np.linspace(x - 40.0 / s, x + 40.0 / s, 8001)
                        for x in (-law.b_minus, law.b_plus)])
    if np.min(law.slope(d)) < 0.0:
        raise InputError(f"measure {text!r}: the smoothed law of clearance {name} is not "
                         "monotone (sharpness with small alpha), so its torque extremes are not "
                         "K f_s at the displacement extremes; use the exact law")


def parse_measure(text: str, model: Model, settings: HBSettings = HBSettings()) -> Measure:
    """The :class:`Measure` named ``text`` (``MEASURE[@SELECTOR]``, see the module docstring)
    for ``model`` and the discretisation ``settings`` (harmonics H, subharmonic q)."""
    if not isinstance(text, str):
        raise InputError(f"a measure must be a string (got {text!r})")
    if not isinstance(settings, HBSettings):
        raise InputError(f"settings must be an HBSettings (got {settings!r})")
    choices = ", ".join(MEASURES)
    text = text.strip()
    head, at, tail = text.partition("@")
    kind, colon, arg = head.strip().lower().partition(":")
    H, q = settings.harmonics, settings.subharmonic
    K = 0
    if kind == "harmonic" and colon:
        if not re.fullmatch(r"[0-9]+", arg.strip()) or int(arg) < 1:
            raise InputError(f"measure {text!r}: harmonic:K needs an integer K >= 1 "
                             f"(got {arg.strip()!r})")
        K = int(arg)
        if K * q > H:
            raise InputError(f"measure {text!r}: harmonic:{K} is harmonic index {K * q} of the "
                             f"base frequency w/{q}, beyond harmonics={H}")
    elif kind not in _DESCRIPTION or colon:
        raise InputError(f"unknown measure {text!r}; choose one of {choices} "
                         "(optionally @SELECTOR)")
    available = _selectors(model)
    if at:
        sel = available.get(tail.strip())
        if sel is None:
            raise InputError(f"measure {text!r}: unknown selector {tail.strip()!r}; choose one "
                             f"of {', '.join(available)}")
    else:
        sel = _default_selector(model)
    if kind == "torque_p2p":
        clearances = [s.name for s in available.values() if s.clearance == s.name]
        if not clearances:
            raise InputError(f"measure {text!r}: the model has no clearance")
        if sel.clearance is None:
            raise InputError(f"measure {text!r}: torque_p2p needs a clearance selector; choose "
                             f"one of {', '.join(clearances)}")
        law = next(c for c in numeric_equations(model).couplings if c.name == sel.clearance)
        _check_monotone(law.clearance, sel.clearance, text)
    measure = "harmonic" if K else kind
    name = f"{measure}:{K}@{sel.name}" if K else f"{measure}@{sel.name}"
    # by structure: parameter values are an input of the graph, so models that differ only in
    # values share it (the parameter names fix what a selector name means)
    key = (measure, K, bool(at), sel.name, model.structure_key(), model.ndof,
           tuple(model.parameters()), H, q)
    core = _CORES.get(key)
    if core is None:
        try:
            core = _CORES[key] = _Core(model, settings, measure, K, sel, name)
        except InputError as exc:
            raise InputError(f"measure {text!r}: {exc}") from None
    if kind == "torque_p2p":
        label, unit = f"peak-to-peak torque of clearance {sel.clearance}", "N m"
    elif K:
        label, unit = (f"amplitude at {K} x the excitation frequency of {sel.description}",
                       sel.unit)
    else:
        label, unit = f"{_DESCRIPTION[kind]} {sel.description}", sel.unit
    p = np.array(list(model.parameters().values()), dtype=float)
    a, w = ca.MX.sym("a", core.parametric.size1_in(0)), ca.MX.sym("w")
    fname = core.parametric.name()
    function = ca.Function(fname, [a, w], [core.parametric(a, w, p)], ["a", "w"], ["J"])
    series = ca.Function(fname + "_series", [a, w], [core.series(a, w, p)], ["a", "w"], ["x"])
    return Measure(name=name, label=f"{label} [{unit}]", unit=unit, function=function,
                   series=series, parametric=core.parametric,
                   parameter_names=tuple(model.parameters()), parameter_values=p,
                   nvar=int(core.parametric.size1_in(0)), _core=core)
