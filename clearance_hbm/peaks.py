"""Resonance peaks as results: local maxima of a response measure along the branches of a
frequency response, located exactly, with their sensitivities to model parameters.

A peak of the measure J(a, w) (:mod:`formulation.measures`) on a branch R(a, w, p) = 0 is a
stationary point of J along the solution curve. With z = (a, w) and the Lagrangian
L = J - lambda' R / s it is the solution of the extended (KKT) system

    F(z, lambda; p) = [ R(z, p) / s ;  grad_z J - (dR/dz)' lambda / s ] = 0,

2n + 1 equations in 2n + 1 unknowns, valid through folds (nothing in it singles out w), solved
by Newton from the best branch point with lambda from least squares there. Its Jacobian, exact
from CasADi, holds the Hessian of L (second derivatives of the kink-corrected AFT residual and
the measure's exact Hessian). The same Jacobian gives the sensitivities: with F_mu = dF/dp dp
for a model scalar mu (:class:`clearance_hbm.problem.ParameterLens`),

    d J*/d mu = dL/d mu = J_p dp - lambda' R_p dp / s        (the adjoint; envelope theorem)
    d (z*, lambda*)/d mu = - F_(z, lambda)^-1 F_mu            (the peak frequency's motion)

Locating it. Newton on F needs the Hessian of L, a full (n+1) x (n+1) second derivative
through the AFT residual (79 ms per evaluation at H = 12, N = 256, sdof). :func:`find_peaks`
therefore solves the equivalent bordered system of n + 1 equations in z,

    G(z; p) = [ R(z, p) / s ;  g = grad_z J . t ] = 0,    [dR/dz / s ; c'] t = [0; 1],

t the tangent of the branch (c the branch's own direction there), whose Jacobian row is one
reverse sweep: with mu the adjoint, [dR/dz / s ; c']' mu = grad_z J,

    dg/dz = grad_z (grad_z J . t  -  mu_R' (dR/dz) t / s)     at fixed t, mu_R,

(the fold's bilinear-form gradient, :mod:`clearance_hbm.bifurcation_systems`); at the
solution mu_R = lambda and F = 0, so the peak, lambda and both sensitivities are those of F
(dz*/dmu = -G_z^-1 G_mu). The optimiser's tracked peaks (:mod:`optimisation.tracks`) and the
peak locus keep F, whose Jacobian they use whole.

Order of a peak: on a period-1 branch the harmonic k of the measured signal with the largest
amplitude at the peak: k = 1 a primary resonance, k >= 2 a super-harmonic resonance (near
Omega_P / k); on a period-q branch (q >= 2) a sub-harmonic resonance.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Sequence

import casadi as ca
import numpy as np
from scipy.linalg import lu_factor, lu_solve

from continuation.floquet import floquet
from continuation.newton import NewtonIterate, newton
from formulation.equations import Model, numeric_equations
from formulation.cache import BoundedCache
from formulation.errors import InputError
from formulation.measures import Measure, parse_measure
from formulation.residual import HBSettings, build_residual, residual_key

from .branch import Branch, FrequencyResponse
from .problem import ParameterLens

PRIMARY, SUPER, SUB = "primary", "super-harmonic", "sub-harmonic"


@dataclass
class Peak:
    """One located peak of a measure on a branch of a response."""

    branch: int
    q: int
    omega: float
    Omega: float
    value: float
    stable: bool | None
    order: str
    k: int
    coefficients: np.ndarray = field(repr=False)
    located: bool = True
    message: str = ""
    max_abs_multiplier: float = math.nan
    index: int = -1  # the branch point the peak was located from (the sampled maximum)
    #: {parameter: {"value": dJ*/dmu, "omega": dw*/dmu, "Omega": dOmega*/dmu}}
    sensitivities: dict[str, dict[str, float]] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        out = {k: getattr(self, k) for k in ("branch", "q", "omega", "Omega", "value",
                                             "stable", "order", "k", "located", "message",
                                             "max_abs_multiplier")}
        out["sensitivities"] = self.sensitivities
        out["coefficients"] = np.asarray(self.coefficients, float).tolist()
        return out


class PeakSystem:
    """The extended system F of the module docstring for one measure, model structure and
    discretisation, with its exact Jacobians. Unknowns x = [a, w, lambda]."""

    def __init__(self, model: Model, settings: HBSettings, measure: Measure) -> None:
        self.model, self.settings, self.measure = model, settings, measure
        self.hb = hb = build_residual(model, settings)
        self.nvar = n = hb.nvar
        self.p = hb.parameter_vector(model)
        self.s = hb.residual_scale(self.p)
        self._f = _functions(model, settings, measure)
        self.size = 2 * n + 1

    def evaluate(self, x: np.ndarray, p: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """F and dF/dx at x (p: the parameter vector, default the model's)."""
        n = self.nvar
        p = self.p if p is None else p
        F, J = self._f["FJ"](x[:n], x[n], x[n + 1:], p, self.s)
        return np.asarray(F, float).ravel(), np.asarray(J, float)

    def parameter_derivative(self, x: np.ndarray, p: np.ndarray | None = None
                             ) -> tuple[np.ndarray, np.ndarray]:
        """(dF/dp, dL/dp) at x: the rows for the sensitivities."""
        n = self.nvar
        p = self.p if p is None else p
        Fp, Lp = self._f["Fp"](x[:n], x[n], x[n + 1:], p, self.s)
        return np.asarray(Fp, float), np.asarray(Lp, float).ravel()

    def start(self, a: np.ndarray, w: float) -> np.ndarray:
        """x0 at a branch point: lambda from least squares of (dR/dz)' lambda / s = grad J."""
        n = self.nvar
        _, Ja, Jw = self.hb.RJ(a, w, self.p)
        A = np.hstack([np.asarray(Ja, float), np.asarray(Jw, float)]) / self.s
        ga, gw = self.measure.gradient(a, w)
        g = np.append(np.asarray(ga, float).ravel(), gw)
        lam = np.linalg.lstsq(A.T, g, rcond=None)[0]
        return np.concatenate([np.asarray(a, float).ravel(), [w], lam])[: 2 * n + 1]

    def solve(self, x0: np.ndarray, tol: float = 1e-10, max_iter: int = 30):
        """Newton on F = 0 (the package's one Newton loop)."""
        return newton(lambda x: self.evaluate(x), x0, tol, max_iter)

    # -- the bordered system G of the module docstring ------------------------------------------
    def _bordered(self, z: np.ndarray, c: np.ndarray) -> "_Bordered":
        """G, dG/dz and what the sensitivities need, at z for the border c."""
        n, p = self.nvar, self.p
        a, w = z[:n], float(z[n])
        r, Ja, Jw = self.hb.RJ(a, w, p)
        B = np.empty((n + 1, n + 1))
        B[:n, :n] = Ja.full() / self.s
        B[:n, n] = Jw.full().ravel() / self.s
        B[n] = c
        if not np.all(np.isfinite(B)):  # Newton diverged: a non-finite G ends it (a result)
            nan = np.full(n + 1, np.nan)
            return _Bordered(nan, np.full((n + 1, n + 1), np.nan), nan[:n], nan, nan)
        lu = lu_factor(B)
        e = np.zeros(n + 1)
        e[n] = 1.0
        t = lu_solve(lu, e)
        gz, J_p = (np.asarray(v, float).ravel() for v in self._f["grad"](a, w, p))
        mu = lu_solve(lu, gz, trans=1)
        row, g_p = (np.asarray(v, float).ravel()
                    for v in self._f["row"](a, w, p, mu[:n] / self.s, t))
        G = np.append(np.asarray(r, float).ravel() / self.s, gz @ t)
        return _Bordered(G, np.vstack([B[:n], row]), mu[:n], g_p, J_p)

    def locate(self, a: np.ndarray, w: float, direction: np.ndarray,
               tol: float = 1e-10, max_iter: int = 30) -> tuple[NewtonIterate, np.ndarray, Any]:
        """Newton on G = 0 from the branch point (a, w), ``direction`` the branch's direction
        there (unscaled dz). Returns the iterate, x = [a, w, lambda] of F (lambda = mu_R) and
        the bordered system at x for :meth:`bordered_sensitivities` (None unless converged)."""
        c = np.asarray(direction, float) / np.linalg.norm(direction)
        last: list[_Bordered] = []

        def fun(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            last[:] = [self._bordered(z, c)]
            return last[0].G, last[0].jacobian

        it = newton(fun, np.append(np.asarray(a, float).ravel(), float(w)), tol, max_iter)
        if not it.converged:
            return it, np.concatenate([it.x, np.zeros(self.nvar)]), None
        # newton's last evaluation is at the converged point
        return it, np.concatenate([it.x, last[0].lam]), last[0]

    def bordered_sensitivities(self, x: np.ndarray, at: "_Bordered",
                               directions: Sequence[np.ndarray]) -> list[tuple[float, float]]:
        """(d J*/d mu, d w*/d mu) along each parameter direction dp at the peak x, ``at`` the
        bordered system there (from :meth:`locate`)."""
        n = self.nvar
        R_p = np.asarray(self.hb.RJp(x[:n], float(x[n]), self.p)[3], float) / self.s
        lu = lu_factor(at.jacobian)
        out = []
        for dp in directions:
            dz = -lu_solve(lu, np.append(R_p @ dp, at.g_p @ dp))
            out.append((float(at.J_p @ dp - at.lam @ (R_p @ dp)), float(dz[n])))
        return out


@dataclass
class _Bordered:
    """The bordered system at one z: G, dG/dz, lambda = mu_R (the KKT multiplier at a peak),
    dg/dp and dJ/dp."""

    G: np.ndarray
    jacobian: np.ndarray
    lam: np.ndarray
    g_p: np.ndarray
    J_p: np.ndarray


_FUNCTIONS: "BoundedCache[dict[str, ca.Function]]" = BoundedCache(32)


def _functions(model: Model, settings: HBSettings, measure: Measure) -> dict[str, ca.Function]:
    def build() -> dict[str, ca.Function]:
        hb = build_residual(model, settings)
        a, w, p, _, _, _ = hb._sensitivity_terms
        R = hb._expression(hb._equations, a, w, 1.0, jacobians=False)[0]
        lam = ca.MX.sym("lambda", hb.nvar)
        s = ca.MX.sym("s")
        J = measure.parametric(a, w, p)
        L = J - ca.dot(lam, R) / s
        F = ca.vertcat(R / s, ca.gradient(L, a), ca.gradient(L, w))
        x = ca.vertcat(a, w, lam)
        # the bordered system's row: gradients in z and p of grad_z J . t - u' (dR/dz) t at
        # fixed u, t, from the residual's own dR/da (the kink-corrected one of hb.RJ)
        _, R_a, R_w = hb._expression(hb._equations, a, w, 1.0)
        z = ca.vertcat(a, w)
        u = ca.MX.sym("u", hb.nvar)
        t = ca.MX.sym("t", hb.nvar + 1)
        grad_z = ca.vertcat(ca.gradient(J, a), ca.gradient(J, w))
        phi = ca.dot(grad_z, t) - ca.dot(u, ca.mtimes(R_a, t[:hb.nvar]) + R_w * t[hb.nvar])
        return {
            "grad": ca.Function("peak_grad", [a, w, p], [grad_z, ca.gradient(J, p)]),
            "row": ca.Function("peak_row", [a, w, p, u, t],
                               [ca.gradient(phi, z), ca.gradient(phi, p)]),
            "FJ": ca.Function("peak_FJ", [a, w, lam, p, s], [F, ca.jacobian(F, x)]),
            "Fp": ca.Function("peak_Fp", [a, w, lam, p, s], [ca.jacobian(F, p),
                                                              ca.gradient(L, p)]),
        }

    return _FUNCTIONS.get((residual_key(model, settings), measure.name), build)


def find_peaks(response: FrequencyResponse, measure: str = "p2p",
               sensitivity: Sequence[str] = ()) -> list[Peak]:
    """Every peak of ``measure`` on every branch of ``response`` (interior local maxima of the
    measure along a branch, located on the extended system), with the sensitivities of its
    value and frequency to the named model scalars (``b``, ``alpha``, ``zeta``, ...).

    A peak that Newton cannot locate is reported at its best branch point with
    ``located = False`` and the reason, not dropped."""
    if not isinstance(response, FrequencyResponse):
        raise InputError("response must be a FrequencyResponse")
    if response.vary != "omega":
        raise InputError("peaks are found on frequency responses (this is a curve in "
                         f"{response.vary})")
    model = response.model
    lenses = [ParameterLens.of(model, name) for name in sensitivity]
    parse_measure(measure, model, response.settings)  # bad names fail before any work
    peaks: list[Peak] = []
    for b in response.branches:
        peaks += branch_peaks(b, measure, response.reference_frequency, lenses)
    return peaks


def branch_peaks(b: Branch, measure: str = "p2p", reference_frequency: float = 1.0,
                 lenses: Sequence[ParameterLens] = ()) -> list[Peak]:
    """The peaks of one branch (see :func:`find_peaks`); each one's ``index`` is the branch
    point nearest to it."""
    if len(b) < 3:
        return []
    m = parse_measure(measure, b.model, b.settings)
    values = m.values(np.array([pt.coefficients.ravel() for pt in b.points]), b.omega)
    candidates = [i for i in range(1, len(values) - 1)
                  if values[i] > values[i - 1] and values[i] >= values[i + 1]]
    if not candidates:
        return []
    system = PeakSystem(b.model, b.settings, m)
    return _unique([_locate(system, b, i, values, list(lenses), reference_frequency)
                    for i in candidates])


def _locate(system: PeakSystem, b: Branch, i: int, values: np.ndarray,
            lenses: list[ParameterLens], w_r: float) -> Peak:
    pt = b.points[i]
    n = system.nvar
    t = time.perf_counter()
    ns = [b.points[j] for j in (i - 1, i + 1)]
    direction = np.append(ns[1].coefficients.ravel() - ns[0].coefficients.ravel(),
                          ns[1].omega - ns[0].omega)
    it, x, at = system.locate(pt.coefficients.ravel(), pt.omega, direction)
    located, message = it.converged, "located" if it.converged else \
        f"not located (Newton: {it.message}); best branch point"
    if located:
        a, w = it.x[:n], float(it.x[n])
        # the peak must lie on this stretch of the branch: between the neighbours in w or in
        # the coefficients, and not below the sampled maximum
        lo, hi = sorted((b.points[i - 1].omega, b.points[i + 1].omega))
        value = system.measure.value(a, w)
        step = max(np.linalg.norm(b.points[i + 1].coefficients - pt.coefficients),
                   np.linalg.norm(b.points[i - 1].coefficients - pt.coefficients))
        near = np.linalg.norm(a - pt.coefficients.ravel()) <= 2.0 * step + 1e-12
        if not (near and (lo - 1e-9 <= w <= hi + 1e-9 or near)) or value < values[i] - 1e-12:
            located, message = False, "not located (Newton left the peak's stretch of the " \
                                      "branch); best branch point"
    if not located:
        a, w, value = pt.coefficients.ravel(), pt.omega, float(values[i])
    peak = Peak(b.index, b.q, w, w / w_r, float(value), None, "", 0,
                a.reshape(b.model.ndof, -1).copy(), located, message, index=i)
    _order(peak, system, b, i, values)
    _stability(peak, system, b, i)
    if located and lenses:
        _sensitivities(peak, system, x, at, lenses, w_r)
    peak.message += f" ({time.perf_counter() - t:.3g} s)"
    return peak


def _order(peak: Peak, system: PeakSystem, b: Branch, i: int, values: np.ndarray) -> None:
    """k: the harmonic of the measured signal whose amplitude rises most from the peak's base
    (the neighbouring local minima of the measure along the branch) to the peak: the harmonic
    that resonates there."""
    lo = i
    while lo > 0 and values[lo - 1] <= values[lo]:
        lo -= 1
    hi = i
    while hi < len(values) - 1 and values[hi + 1] <= values[hi]:
        hi += 1

    def amplitudes(a: np.ndarray, w: float) -> np.ndarray:
        c = system.measure.signal(a, w)
        return np.hypot(c[1::2], c[2::2])

    top = amplitudes(peak.coefficients.ravel(), peak.omega)
    base = np.maximum(amplitudes(b.points[lo].coefficients.ravel(), b.points[lo].omega),
                      amplitudes(b.points[hi].coefficients.ravel(), b.points[hi].omega))
    k = int(np.argmax(top - base)) + 1 if top.size else 1
    peak.k = k
    peak.order = SUB if peak.q > 1 else (PRIMARY if k == 1 else SUPER)


def _stability(peak: Peak, system: PeakSystem, b: Branch, i: int) -> None:
    """Stable if the branch points either side agree and no special point of the branch lies
    between them (every change of stability along a branch is located as one); then
    ``max_abs_multiplier`` is the nearer neighbour's. Otherwise Hill's method at the peak
    (0.2 s for a period-2 peak at H = 24, more than locating it)."""
    ns = (b.points[i - 1], b.points[i + 1])
    if ns[0].stable is not None and ns[0].stable == ns[1].stable and \
            not any(i - 1 <= sp.index <= i for sp in b.special) and \
            all(pt.multipliers is not None for pt in ns):
        near = min(ns, key=lambda pt: abs(pt.omega - peak.omega))
        peak.stable = bool(ns[0].stable)
        peak.max_abs_multiplier = float(np.abs(near.multipliers).max())
        return
    hb, st = system.hb, system.settings
    D0, D1, D2 = (m.full() for m in hb.hill(peak.coefficients.ravel(), peak.omega, system.p))
    eq = numeric_equations(system.model)
    f = floquet(D0, D1, D2, system.model.ndof, st.harmonics, peak.omega / st.subharmonic,
                float(np.trace(np.linalg.solve(eq.M, eq.C))))
    peak.stable, peak.max_abs_multiplier = f.stable, f.max_abs


def _sensitivities(peak: Peak, system: PeakSystem, x: np.ndarray, at: "_Bordered",
                   lenses: list[ParameterLens], w_r: float) -> None:
    rates = system.bordered_sensitivities(x, at,
                                          [lens.direction(system.p.size) for lens in lenses])
    for lens, (value, omega) in zip(lenses, rates):
        peak.sensitivities[lens.name] = {"value": value, "omega": omega, "Omega": omega / w_r}


def _unique(peaks: list[Peak]) -> list[Peak]:
    """Two branch maxima that Newton took to the same peak count once."""
    out: list[Peak] = []
    for p in peaks:
        if any(q.branch == p.branch and q.located and p.located and
               abs(q.omega - p.omega) <= 1e-9 * max(abs(p.omega), 1.0) and
               abs(q.value - p.value) <= 1e-9 * max(abs(p.value), 1.0) for q in out):
            continue
        out.append(p)
    return out


def peaks_table(peaks: list[Peak], sensitivity: Sequence[str] = ()) -> tuple[list[str], list]:
    """Rows of peaks.csv."""
    header = ["branch", "q", "omega", "Omega", "value", "stable", "order", "k", "located",
              "max_abs_multiplier"]
    for name in sensitivity:
        header += [f"d_value_d_{name}", f"d_Omega_d_{name}"]
    rows = []
    for p in peaks:
        row = [p.branch, p.q, p.omega, p.Omega, p.value, p.stable, p.order, p.k, p.located,
               p.max_abs_multiplier]
        for name in sensitivity:
            s = p.sensitivities.get(name)
            row += [s["value"], s["Omega"]] if s else ["", ""]
        rows.append(row)
    return header, rows


class PeakLocusSystem:
    """A peak continued in a model scalar mu: y = [a, w, lambda, mu], G = F(a, w, lambda;
    p(mu)) with the exact Jacobian [dF/dx, dF/dp dp] (the defining system of a peak locus,
    followed by :mod:`clearance_hbm.loci` like the bifurcations' systems)."""

    kind = "peak"

    def __init__(self, model: Model, settings: HBSettings, measure: Measure,
                 lens: ParameterLens) -> None:
        self.model, self.settings, self.lens = model, settings, lens
        self.peak = PeakSystem(model, settings, measure)
        self.measure = measure
        self.nvar = self.peak.nvar
        self.index_w, self.index_mu = self.nvar, 2 * self.nvar + 1
        self.dp = lens.direction(self.peak.p.size)

    def _p(self, mu: float) -> np.ndarray:
        return self.lens.parameters(self.peak.p, mu)

    def start(self, a: np.ndarray, w: float, mu: float) -> np.ndarray:
        return np.append(self.peak.start(np.asarray(a, float).ravel(), float(w)), float(mu))

    def evaluate(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x, mu = y[:-1], float(y[-1])
        p = self._p(mu)
        F, J = self.peak.evaluate(x, p)
        Fp, _ = self.peak.parameter_derivative(x, p)
        return F, np.hstack([J, (Fp @ self.dp)[:, None]])

    def refresh(self, y: np.ndarray) -> None:
        """Nothing to refresh (no borders)."""

    def scale(self, y: np.ndarray) -> np.ndarray:
        n = self.nvar
        a = np.abs(y[:n]).reshape(self.model.ndof, -1).max(axis=1)
        xs = np.repeat(np.maximum(a, 1e-3 * max(a.max(), 1e-12)), self.settings.size)
        lam = np.full(n, max(float(np.abs(y[n + 1:2 * n + 1]).max()), 1e-12))
        return np.concatenate([xs, [self.model.reference_frequency()], lam,
                               [max(abs(float(y[-1])), 1e-3)]])
