"""The AFT step of one clearance: its harmonic map u -> Gamma^+ f(Gamma u) (Eqs. 14, 19),
with a kink correction of the quadrature for the exact law.

Gamma^+ f(Gamma u) is the rectangle rule on N samples for the Fourier integrals of f(x(tau)).
For a smooth periodic integrand the rule is spectrally accurate, but the exact law has a slope
jump of (1 - alpha) where x(tau) crosses a transition, and each crossing at tau* = tau_i + theta h
(h = 2 pi / N, 0 <= theta < 1) leaves an error that the Euler-Maclaurin formula gives to leading
order as

    integral - h sum_i g(tau_i) = (h^2 / 2) [g'] B2(theta),   B2(theta) = theta^2 - theta + 1/6,

[g'] = (1 - alpha) |x'(tau*)| phi_k(tau*) the jump of the integrand's slope (phi_k = 1, cos k tau or
sin k tau; a crossing of -b_minus enters with the opposite sign). A one-sided contact has one
transition level (``Clearance.transitions``), so one set of crossings and terms; its infinite
side contributes nothing, and its input to the map is not used. The error is O(h^2) and, worse
for path following, it jumps every time a crossing passes a sample, so the uncorrected residual
is only piecewise smooth in the coefficients and its solution curves zig-zag in w wherever they
run steeply (the narrow overhangs of super-harmonic resonances; at N = 256 such a zig-zag shows
as spurious fold pairs). Adding the term above with theta and x' from the linear interpolation
between the two samples around each crossing removes the jump to first order: the residual
becomes continuously differentiable across sample crossings, and the leading error drops from
O(h^2) to O(h^3) (tested in tests/test_aft.py against adaptive quadrature of the exact law).
The smoothed law (``sharpness``) has no kink and is left as it is.
"""

from __future__ import annotations

from typing import Callable

import casadi as ca
import numpy as np

from . import fourier
from .clearance import Clearance
from .folded_dft import basis_rows, trig_series, trig_sums

_MAPS: dict[tuple, ca.Function] = {}


def harmonic_map(clearance: Clearance, H: int, N: int, jacobian: bool,
                 kink_correction: bool = True) -> ca.Function:
    """(u, alpha, b_plus, b_minus) -> Gamma^+ f(Gamma u) [and its Jacobian in u]; built once per
    law type and discretisation. ``kink_correction`` applies to the exact law only. For a
    one-sided contact the infinite side's input is not used (pass inf)."""
    correct = bool(kink_correction) and clearance.exact
    side = clearance.one_sided
    key = (clearance.sharpness, H, N, jacobian, correct) + ((side,) if side else ())
    if key not in _MAPS:
        u = ca.MX.sym("u", fourier.size(H))
        alpha, bp, bm = ca.MX.sym("alpha"), ca.MX.sym("b_plus"), ca.MX.sym("b_minus")
        x = synthesis(H, N, u)
        g = ca.DM(fourier.weights(H, N)) * analysis(H, N, clearance.force(x, alpha, bp, bm))
        levels = _levels(side, bp, bm)
        if correct:
            kink, dkink = _kink_terms(u, x, alpha, levels, H, N, jacobian)
            g = g + kink
        outs, names = [g], ["g"]
        if jacobian:
            if correct:
                # written out (Eq. 19 plus the kink terms' derivative): CasADi's own derivative
                # of the kink terms costs ten times the residual
                if side is None:
                    outside = (x > bp) + (x < -bm)
                else:
                    outside = (x > bp) if side == "plus" else (x < -bm)
                slope = alpha + (1.0 - alpha) * outside
                dg = dkink(slope)
            else:
                dg = ca.jacobian(g, u)
            outs, names = [g, dg], ["g", "dg_du"]
        _MAPS[key] = ca.Function("harmonic_map", [u, alpha, bp, bm], outs,
                                 ["u", "alpha", "b_plus", "b_minus"], names)
    return _MAPS[key]


def _levels(side: str | None, bp: ca.MX, bm: ca.MX) -> tuple[tuple[ca.MX, float], ...]:
    """(level, orientation) of the transitions of a law: +b_plus (second stage above, +1) and
    -b_minus (below, -1); only the finite one of a one-sided contact."""
    upper, lower = (bp, 1.0), (-bm, -1.0)
    if side is None:
        return upper, lower
    return (upper,) if side == "plus" else (lower,)


def _kink_terms(u: ca.MX, x: ca.MX, alpha: ca.MX, levels: tuple[tuple[ca.MX, float], ...],
                H: int, N: int, jacobian: bool
                ) -> tuple[ca.MX, Callable[[ca.MX], ca.MX] | None]:
    """The Euler-Maclaurin correction of every transition crossing (module docstring) and, if
    asked, a function slope -> the whole map's Jacobian in u, Gamma^+ diag(slope) Gamma plus
    the correction's derivative (assembled in one trigonometric-sum product).

    Per level L of ``levels`` (orientation sigma, sign in f): q = sigma (x - L) > 0 is the
    second stage.
    Local part, per sample interval i with a crossing at theta = q_i / (q_i - q_(i+1)):
    (h^2/2) J theta (theta - 1) phi(tau*), J = |x_(i+1) - x_i| / h, phi(tau*) interpolated
    linearly. Global part: (h^2/12) sum J phi(tau*) = -(h^2/12) int H(q) (q phi)'' dtau, with the
    integral by the trapezoidal rule cut at the interpolated crossings. Both vanish when a
    crossing reaches a sample, so the correction is continuous also when a sub-sample excursion
    appears or disappears near grazing (splitting B2 this way is what makes it so).
    """
    h = 2.0 * np.pi / N
    D = fourier.derivative(H)
    roll = np.roll(np.arange(N), -1)
    Dd, D2d = ca.sparsify(ca.DM(D)), ca.sparsify(ca.DM(D @ D))  # 2x2 blocks: keep sparse
    P = ca.DM(ca.Sparsity.triplet(N, N, list(range(N)), [int(r) for r in roll]), 1.0)  # x_(i+1)
    xd, xdd = synthesis(H, N, ca.mtimes(Dd, u)), synthesis(H, N, ca.mtimes(D2d, u))
    x_next = ca.mtimes(P, x)
    d = x - x_next
    slope = ca.fabs(d) / h  # |x'| between the samples
    e1 = e2 = 0  # local part: sample weights at i and i+1
    local = [0, 0, 0, 0]  # its Jacobian weights: (e1 by x_i, e1 by x_(i+1), e2 by ..., ...)
    wtot = 0  # global part: trapezoid weights, signed, summed over the levels
    qs = [0, 0, 0]  # signed q'', q', q weighted by wtot (for the value)
    glob = {(m, p): 0 for m in range(3) for p in range(4)}  # its Jacobian weights
    for level, sigma in levels:
        sgn = sigma  # f = alpha x + (1 - alpha) [ramp(x - b_plus) - ramp(-x - b_minus)]
        s, s_next = x - level, x_next - level
        q, q_next = sigma * s, sigma * s_next
        cross = s * s_next < 0
        dd = ca.if_else(cross, d, 1.0)
        theta = ca.if_else(cross, s / dd, 0.0)
        on = ca.if_else(cross, 1.0, 0.0)
        c = on * sgn * slope * theta * (theta - 1.0)
        e1, e2 = e1 + c * (1.0 - theta), e2 + c * theta
        # trapezoid weights of H(q) on each interval, to sample i (a) and sample i+1 (b)
        both = ca.if_else((q >= 0) * (q_next >= 0) * (1 - on), 1.0, 0.0)
        down = on * ca.if_else(q > 0, 1.0, 0.0)  # inside at the start of the interval
        up = on - down
        a = 0.5 * h * (both + down * theta * (2.0 - theta) + up * (1.0 - theta) ** 2)
        b = 0.5 * h * (both + down * theta**2 + up * (1.0 - theta) * (1.0 + theta))
        w = a + ca.mtimes(P.T, b)
        wtot = wtot + w  # sgn * sigma = 1 for the derivative terms
        qs = [qs[0] + w * xdd, qs[1] + w * xd, qs[2] + w * s]  # sgn * q = s
        if jacobian:
            th_x, th_n = -on * s_next / dd**2, on * s / dd**2
            sg = on * ca.sign(d) / h
            dB = 2.0 * theta - 1.0
            c_x = sgn * on * (sg * theta * (theta - 1.0) + slope * dB * th_x)
            c_n = sgn * on * (-sg * theta * (theta - 1.0) + slope * dB * th_n)
            local = [local[0] + c_x * (1.0 - theta) - c * th_x,
                     local[1] + c_n * (1.0 - theta) - c * th_n,
                     local[2] + c_x * theta + c * th_x, local[3] + c_n * theta + c * th_n]
            da = 0.5 * h * (down * (2.0 - 2.0 * theta) - up * 2.0 * (1.0 - theta))
            db = 0.5 * h * (down * 2.0 * theta - up * 2.0 * theta)
            here = (xdd, xd, s)  # sgn * sigma * (q'', q', q) = (x'', x', s)
            for m, Q in enumerate(here):
                Qn = ca.mtimes(P, Q)
                glob[(m, 0)] = glob[(m, 0)] + Q * da * th_x
                glob[(m, 1)] = glob[(m, 1)] + Q * da * th_n
                glob[(m, 2)] = glob[(m, 2)] + Qn * db * th_x
                glob[(m, 3)] = glob[(m, 3)] + Qn * db * th_n
    k_loc = (1.0 - alpha) * 0.5 * h
    k_glob = -(1.0 - alpha) * h / 12.0
    W = ca.DM(fourier.weights(H, N))
    integral = analysis(H, N, qs[0]) + 2.0 * ca.mtimes(Dd.T, analysis(H, N, qs[1])) \
        + ca.mtimes(D2d.T, analysis(H, N, qs[2]))
    # Gamma(tau_(i+1))' e2_i is the analysis of e2 moved one sample on
    term = k_loc * W * analysis(H, N, e1 + ca.mtimes(P.T, e2)) + k_glob * W * integral
    if not jacobian:
        return term, None
    R = ca.sparsify(ca.DM(shift_matrix(H, N)))
    # columns sharing their left/right multipliers are summed before the product
    loc = [k_loc * v for v in local]

    def jacobian_with(slope: ca.MX) -> ca.MX:
        # per sample interval the weights pair (i, i), (i, i+1), (i+1, i), (i+1, i+1); with
        # Gamma(tau_(i+1)) = Gamma(tau_i) R, sum_i v_i phi_(i+1) phi_(i+1)' = R' G(v) R is
        # G(P' v), so the last pairing joins the first before the sums (10 Gram columns, not 13)
        def joined(m: int, first: ca.MX) -> list[ca.MX]:
            c = [first, loc[1] if m == 0 else 0, loc[2] if m == 0 else 0,
                 loc[3] if m == 0 else 0]
            c = [c[p] + k_glob * glob[(m, p)] for p in range(4)]
            return [c[0] + ca.mtimes(P.T, c[3]), c[1], c[2]]

        cols = joined(0, slope + loc[0]) + [k_glob * wtot] + joined(1, 0) + joined(2, 0)
        S = gram(H, N, ca.horzcat(*cols))
        out = S[0] + ca.mtimes(S[1], R) + ca.mtimes(R.T, S[2])
        Sw = S[3]
        out = out + ca.mtimes(Sw, D2d) + 2.0 * ca.mtimes([Dd.T, Sw, Dd]) + ca.mtimes(D2d.T, Sw)
        for m, left in ((0, 2.0 * Dd.T), (1, D2d.T)):
            A, B, C = (S[4 + 3 * m + p] for p in range(3))
            out = out + ca.mtimes(left, A + ca.mtimes(B, R) + ca.mtimes(R.T, C))
        return out

    return term, jacobian_with


def synthesis(H: int, N: int, u: ca.MX) -> ca.MX:
    """Gamma u: the series of the coefficient vector(s) u at the N samples (Eq. 11)."""
    return trig_series(basis_rows(H), N, u)


def analysis(H: int, N: int, v: ca.MX) -> ca.MX:
    """Gamma' v: the trigonometric sums of the sampled column(s) v (Gamma^+ = W Gamma')."""
    return trig_sums(basis_rows(H), N, v)


def shift_matrix(H: int, N: int) -> np.ndarray:
    """R with basis(tau + h) = basis(tau) R, h = 2 pi / N: the rotation of every harmonic."""
    R = np.zeros((fourier.size(H), fourier.size(H)))
    R[0, 0] = 1.0
    for k in range(1, H + 1):
        c, s = np.cos(k * 2.0 * np.pi / N), np.sin(k * 2.0 * np.pi / N)
        R[2 * k - 1, 2 * k - 1], R[2 * k, 2 * k - 1] = c, -s
        R[2 * k - 1, 2 * k], R[2 * k, 2 * k] = s, c
    return R


_GRAM: dict[tuple[int, int], ca.DM] = {}


def gram(H: int, N: int, V: ca.MX) -> list[ca.MX]:
    """Gamma^+ diag(v) Gamma for every column v of V (N x m), from the trigonometric sums
    sum_i v_i cos(m tau_i), sum_i v_i sin(m tau_i), m <= 2H: products of two harmonics are sums
    of harmonics up to 2H, so (4H+1) N operations per column (a third of that folded,
    :mod:`formulation.folded_dft`) replace the (2H+1)^2 N of the product, and a constant sparse
    map places the sums."""
    if (H, N) not in _GRAM:
        size = fourier.size(H)
        w = fourier.weights(H, N)
        rows, cols, vals = [], [], []

        def harmonic(j: int) -> tuple[int, int]:  # (order, 0 for cos / 1 for sin)
            return (0, 0) if j == 0 else ((j + 1) // 2, 0 if j % 2 else 1)

        def cos_index(order: int) -> int:
            return abs(order)

        def sin_entry(order: int) -> tuple[int, float]:
            return (2 * H + abs(order), float(np.sign(order)))

        for j in range(size):
            for kk in range(size):
                (a, ta), (b, tb) = harmonic(j), harmonic(kk)
                terms: list[tuple[int, float]] = []
                if ta == 0 and tb == 0:    # cos a cos b = (cos(a-b) + cos(a+b)) / 2
                    terms = [(cos_index(a - b), 0.5), (cos_index(a + b), 0.5)]
                elif ta == 1 and tb == 1:  # sin a sin b = (cos(a-b) - cos(a+b)) / 2
                    terms = [(cos_index(a - b), 0.5), (cos_index(a + b), -0.5)]
                else:                      # sin a cos b = (sin(a+b) + sin(a-b)) / 2
                    sa, cb = (a, b) if ta == 1 else (b, a)
                    for order, f in ((sa + cb, 0.5), (sa - cb, 0.5)):
                        if order != 0:
                            idx, sg = sin_entry(order)
                            terms.append((idx, f * sg))
                for idx, f in terms:
                    rows.append(j + kk * size)  # column-major, as casadi reshapes
                    cols.append(idx)
                    vals.append(w[j] * f)
        T = np.zeros((size * size, 4 * H + 1))
        np.add.at(T, (rows, cols), vals)
        _GRAM[(H, N)] = ca.DM(ca.sparsify(ca.DM(T)))
    T = _GRAM[(H, N)]
    size = fourier.size(H)
    orders = [(m, 0) for m in range(2 * H + 1)] + [(m, 1) for m in range(1, 2 * H + 1)]
    sums = trig_sums(orders, N, V)
    return [ca.reshape(ca.mtimes(T, sums[:, i]), size, size) for i in range(V.shape[1])]
