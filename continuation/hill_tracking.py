"""Hill's Floquet exponents followed from one solution of a branch to the next, instead of the
whole companion eigenproblem at every point.

Generic, like :mod:`continuation.floquet`: it needs the Hill matrices (Delta0, Delta1, Delta2)
at the new point and the previous point's :class:`~continuation.floquet.FloquetResult` (its
selected eigenvalues and eigenvectors). Each selected eigenvalue lambda with eigenvector v of

    Q(lambda) v = (lambda^2 Delta2 + lambda Delta1 + Delta0) v = 0

is a simple root of the bordered system [Q(lambda) v; c^H v - 1] = 0 (c the previous
eigenvector scaled so that c^H v_prev = 1), and Newton's method on it, with the Jacobian
[[Q(lambda), Q'(lambda) v], [c^H, 0]], Q' = 2 lambda Delta2 + Delta1, converges to it
quadratically from the previous point's pair: one (m + 1)-square complex solve per iteration
for each of the 2 ndof exponents (one for a complex pair, whose other member is its
conjugate; an iteration that does not at least halve the residual ends the attempt), against
the 2m-square eigenproblem with eigenvectors and the selection (Fig. 14's curve, a followed
point with its failed tries against a full one: 0.27 against 0.99 ms at H 12, 0.51 against
4.5 ms at H 24, benchmarks/bench_tracking.py; Q(lambda) built from one real product of the
stacked matrices and LAPACK's gesv called directly took a third off). The eigenvalue
reached is an eigenvalue of the same matrices the full method decomposes, so where the full
selection would take the same families the two agree to rounding.

A followed eigenvector that is no longer the best-centred copy of its family (|m_bar| > 1/2,
:func:`continuation.floquet.centring`) is moved to the copy j = round(m_bar) harmonics over,
the one the selection takes (:func:`shift_copy`, then Newton from it). A negative real
multiplier's exponent sits on Im = nu/2, where its copy one harmonic over is its own conjugate,
centred alike (|m_bar| = 1/2 up to the truncation): it passes up to ``HALF_LINE_CENTRING``.

Where one DOF's two exponents cannot be followed one by one (two real multipliers about to
meet, where Newton on one eigenvalue of a nearly double pair converges only linearly; a complex
pair about to split), they are followed together as the two-dimensional invariant subspace
they span (:func:`_pair`), and the full method's selection reads them.

The full selection is needed again (the tracker returns None) where neither can stand in for
it: Newton or the pair's iteration does not converge in a few iterations; a real multiplier's
exponent leaves its line Im = 0 or nu/2, or a complex pair's comes close to one, and the pair's
reading near Im = nu/2 is not one that every tolerance of the full selection agrees on; or
Liouville's product of the followed multipliers misses exp(-tr(M^-1 C) T) by more than ten
times the previous point's own error (which is the truncation's, 1e-6 to 1e-4 on Fig. 14's
case at H 12) and 1e-3. Along Fig. 14's curve (Omega 0.2-1.5) this leaves 28 of 253 points
to the full method at H 12, where the pair is not tried (``PAIR_FROM``), and 1 of 254 at H 24,
and 2 of 290 on Case 2's (0.2-1.6) at H 24, against 61, 60 and 35 for Newton one by one as it
was before; the multipliers are the full method's to 9e-11, 3e-10 and 5e-10, as before
(tests/test_hill_tracking.py).
The caller (:mod:`continuation.screen`) also runs the full method wherever |mu| comes close to 1 and
every time the largest |mu| has moved by ``drift``, which catches a change of the selection
itself.
"""

from __future__ import annotations

import cmath

import numpy as np
from scipy.linalg import get_lapack_funcs

from .floquet import FloquetResult, in_strip, select

#: Newton iterations allowed per exponent
MAX_ITERATIONS = 6
#: how close to its line (in units of nu/2) a real multiplier's exponent must stay, and how far
#: from it a complex pair's: the loosest reading of :func:`continuation.floquet.floquet`, so
#: that none of its readings could take a followed pair for two real multipliers or back
LINE_TOL = 3e-2
#: Rayleigh-Ritz iterations allowed for a pair
PAIR_ITERATIONS = 8
#: the pair iteration only from this size of the Hill matrices on: below, the full eigenproblem
#: costs less (Fig. 14's case, where following one by one failed: 1.5 against 0.95 ms at
#: 25 rows, H 12; 1.9 against 4.5 ms at 49 rows, H 24)
PAIR_FROM = 40
#: the centring up to which a negative real multiplier's eigenvector passes (_best_centred)
HALF_LINE_CENTRING = 0.55
#: how much better centred a copy must be for a followed eigenvector to move to it
RECENTRE_GAIN = 0.05

# LAPACK's solve itself: numpy.linalg.solve's checks and conversions cost about as much again
# as the factorisation of a Newton step's 26 rows
_GESV = get_lapack_funcs("gesv", dtype=np.complex128)


def track(D0: np.ndarray, D1: np.ndarray, D2: np.ndarray, ndof: int, harmonics: int,
          nu: float, previous: FloquetResult, damping_trace: float | None = None
          ) -> FloquetResult | None:
    """The Floquet exponents of ``previous`` followed to the Hill matrices D0, D1, D2 (base
    frequency ``nu``), or None where the full selection is needed (module docstring)."""
    if previous.eigenvalues is None or previous.vectors.shape[1] != 2 * ndof:
        return None
    got = _one_by_one(D0, D1, D2, ndof, harmonics, nu, previous, damping_trace)
    if got is None and ndof == 1 and D0.shape[0] >= PAIR_FROM:
        got = _pair(D0, D1, D2, harmonics, nu, previous, damping_trace)
    return got


def _one_by_one(D0: np.ndarray, D1: np.ndarray, D2: np.ndarray, ndof: int, harmonics: int,
                nu: float, previous: FloquetResult, damping_trace: float | None
                ) -> FloquetResult | None:
    """Each exponent by :func:`follow_eigenpair` (a complex pair's second as the conjugate)."""
    hill = _Hill(D0, D1, D2)
    period = 2.0 * np.pi / nu
    lams, vecs, exps, score = [], [], [], []
    # previous exponent -> (lam, v, m_bar)
    followed: dict[complex, tuple[complex, np.ndarray, float]] = {}
    for lam, v, e_prev, mu_prev in zip(previous.eigenvalues.tolist(), previous.vectors.T,
                                       previous.exponents.tolist(),
                                       previous.multipliers.tolist()):
        pair = followed.pop(e_prev.conjugate(), None)
        if pair is not None:  # the conjugate of one followed already: its conjugate
            lam, v, m_bar = pair[0].conjugate(), pair[1].conj(), -pair[2]
        else:
            got = _newton(hill, lam, v)
            if got is None:
                return None
            got = _recentred(hill, ndof, harmonics, nu, *got)
            if got is None:
                return None
            lam, v, m_bar = got
            followed[e_prev] = got
        e = in_strip(lam, nu)
        half = 2.0 * e.imag / nu
        line = abs(half - round(half))
        # a real multiplier before (its exponent on Im 0 or nu/2 of the previous point's nu,
        # so read from the multiplier): it stays on the same line
        if abs(mu_prev.imag) <= 1e-12 * abs(mu_prev):
            if line > LINE_TOL or abs(round(half)) != int(mu_prev.real < 0):
                return None
            e = complex(e.real, 0.5 * nu * round(half))
        elif line <= LINE_TOL:
            return None
        lams.append(lam)
        vecs.append(v)
        exps.append(e)
        score.append(abs(m_bar))
    if not _best_centred(exps, score, nu):
        return None
    exps = np.array(exps)
    error = float("nan")
    if damping_trace is not None:
        error = float(abs(np.sum(exps.real) + damping_trace) * period)
        if not _liouville_holds(error, previous):
            return None
    mult = np.exp(exps * period)
    sort = np.argsort(-np.abs(mult), kind="stable")
    return FloquetResult(exps[sort], mult[sort], np.column_stack(vecs)[:, sort],
                         np.array(score)[sort], error, "hill-tracked", np.array(lams)[sort])


def _recentred(hill: _Hill, ndof: int, harmonics: int, nu: float, lam: complex, v: np.ndarray
               ) -> tuple[complex, np.ndarray, float] | None:
    """(lam, v) itself, or, where a copy j harmonics over is better centred by more than
    RECENTRE_GAIN (the one the selection takes), that copy by Newton from its shifted vector
    (exact but for the truncated orders); None if Newton fails. With the returned vector's
    m_bar, which is its centring (the caller's score)."""
    m_bar = _m_bar(v, ndof, harmonics)
    j = int(round(m_bar))
    if not abs(m_bar) - abs(m_bar - j) > RECENTRE_GAIN:
        return lam, v, m_bar
    got = _newton(hill, lam + 1j * j * nu, shift_copy(v, ndof, harmonics, j))
    return None if got is None else (*got, _m_bar(got[1], ndof, harmonics))


def _m_bar(v: np.ndarray, ndof: int, harmonics: int) -> float:
    """m_bar of one eigenvector, :func:`continuation.floquet.centring` (signed) to rounding in
    three products instead of its many small ones: with c, s the cosine and sine coefficients
    of order k, the weights at +k and -k differ by -Im(c conj(s)), and with the mean's they add
    up to (|v|^2 + |v_0|^2) / 2."""
    blocks = v.reshape(ndof, 2 * harmonics + 1)
    zero = blocks[:, 0]
    total = float(np.vdot(v, v).real + np.vdot(zero, zero).real)
    cross = np.vdot(blocks[:, 2::2], blocks[:, 1::2] * np.arange(1, harmonics + 1))
    return -2.0 * float(cross.imag) / (total if total > 0 else 1.0)


def _on_half_line(exps: np.ndarray | complex, nu: float) -> np.ndarray | bool:
    """Exponents put on Im = +-nu/2 (negative real multipliers) by the selection."""
    return abs(abs(exps.imag) - 0.5 * nu) <= 1e-12 * nu  # also on one exponent


def _best_centred(exps: np.ndarray | list[complex], score: np.ndarray | list[float],
                  nu: float) -> bool:
    """No copy of a followed eigenvector is better centred than it (|m_bar| <= 1/2), the
    selection's criterion. A negative real multiplier's exponent (Im exactly nu/2) has the
    copy one harmonic over in its conjugate, centred alike (|m_bar| = 1/2 up to the
    truncation, 0.50003 on Fig. 14's case): either is the family, with the same multiplier,
    so such an exponent passes up to ``HALF_LINE_CENTRING``."""
    # one exponent at a time: a few of them, where numpy's calls would cost more
    return all(s <= (HALF_LINE_CENTRING if _on_half_line(e, nu) else 0.5)
               for e, s in zip(exps, score))


def _liouville_holds(error: float, previous: FloquetResult) -> bool:
    allowed = previous.liouville_error if np.isfinite(previous.liouville_error) else 0.0
    return bool(error <= max(10.0 * allowed, 1e-3))


def _pair(D0: np.ndarray, D1: np.ndarray, D2: np.ndarray, harmonics: int, nu: float,
          previous: FloquetResult, damping_trace: float | None) -> FloquetResult | None:
    """One DOF: both exponents at once, as the two-dimensional invariant subspace they span,
    where following them one by one fails (module docstring). Each eigenpair is moved to its
    copy next to the line of the previous exponents (Im 0, or nu/2 for negative real
    multipliers), where the two lie close together whatever they do, and the subspace is
    refined by Rayleigh-quotient iteration of each Ritz vector and Rayleigh-Ritz on the span of
    the Ritz vectors and those steps (a projected quadratic problem of four columns).
    Near Im 0 all of it is in real arithmetic, so real eigenvalues come out exactly real and a
    complex pair exactly conjugate, as from the full eigenproblem. A Ritz vector that is not
    the best-centred copy is moved as :func:`_one_by_one` does. The selection itself is the full
    method's (continuation.floquet.select) on these eigenpairs and their conjugates; None if
    the iteration stalls, finds one eigenpair twice, or the result fails the checks of
    following one by one."""
    hill = _Hill(D0, D1, D2)
    e_prev = previous.exponents
    half_line = bool(np.max(np.abs(e_prev.imag)) > 0.25 * nu)  # about Im = nu/2
    lams, vecs = [], []
    for lam, v in zip(previous.eigenvalues, previous.vectors.T):
        lam = complex(lam)
        j = -int(np.floor(lam.imag / nu)) if half_line else -int(round(lam.imag / nu))
        lams.append(lam + 1j * j * nu)
        vecs.append(shift_copy(v, 1, harmonics, j))
    V = np.linalg.qr(np.column_stack(vecs) if half_line else
                     _real_span(np.column_stack(vecs)))[0]
    target = np.array(lams)
    last = np.inf
    for it in range(PAIR_ITERATIONS):
        theta, X = _ritz(D0, D1, D2, V, target)
        if theta is None:
            return None
        # once for the residuals and the steps; as products of their own, not _Hill's: next
        # to a collision the pair's eigenvalues move by 1e-11 with the last bits of Q
        Qs = [(t * t) * D2 + t * D1 + D0 for t in theta]
        res = max(float(np.abs(Q @ x).max()) / (hill.scale(abs(t)) * float(np.abs(x).max()))
                  for Q, t, x in zip(Qs, theta, X.T))
        if res <= 1e-13:
            break
        # the last iteration's step would never be tested
        if not res < 0.5 * last or it == PAIR_ITERATIONS - 1:
            return None
        last = res
        # each Ritz vector's inverse iteration with its own Ritz value as the shift,
        # Q(theta)^-1 Q'(theta) x (Rayleigh-quotient iteration), and Rayleigh-Ritz on the span
        # of these and the Ritz vectors (a conjugate pair needs one solve, its span is real)
        W = []
        for Q, t, x in zip(Qs, theta, X.T):
            if not half_line and t.imag < 0:
                continue
            if not half_line and t.imag == 0:
                Q, x, t = Q.real, x.real, t.real
            try:
                W.append(np.linalg.solve(Q, (D1 + 2.0 * t * D2) @ x))
            except np.linalg.LinAlgError:
                return None
        W = np.column_stack(W)
        # the new directions with the current Ritz vectors: near a collision the two solves
        # point almost the same way, and the Ritz vectors keep the second direction
        V = np.hstack([X, W]) if half_line else np.hstack([_real_span(X), _real_span(W)])
        V = np.linalg.qr(V)[0]
        target = theta
    else:
        return None
    x0, x1 = (x / np.linalg.norm(x) for x in X.T)
    if abs(theta[0] - theta[1]) <= 1e-9 * (abs(theta[0]) + nu) or abs(np.vdot(x0, x1)) > 1 - 1e-9:
        return None  # one eigenpair found twice: not the pair
    moved = False
    for i, (t, x) in enumerate(zip(theta, X.T)):
        got = _recentred(hill, 1, harmonics, nu, complex(t), x)
        if got is None:
            return None
        if got[0] != t:  # moved to a better-centred copy
            theta, X = theta.astype(complex), X.astype(complex)
            theta[i], X[:, i] = got[:2]
            moved = True
    lam, vec = list(theta), list(X.T)
    if half_line or moved:  # the conjugates too, as the full eigenproblem has them (once)
        for t, x in zip(theta, X.T):
            if min(abs(np.conj(t) - u) for u in lam) > 1e-10 * (abs(t) + nu):
                lam.append(np.conj(t))
                vec.append(x.conj())
    lam, vec = np.array(lam, complex), np.column_stack(vec)
    got = select(lam, vec, 1, harmonics, nu, damping_trace)
    if got.exponents.size != 2 or not _best_centred(got.exponents, got.centring, nu):
        return None
    if half_line:
        # the full selection reads eigenvalues near Im = nu/2 with several tolerances and lets
        # Liouville's product decide; only where every reading agrees does this one stand:
        # two negative real multipliers whose eigenvalues lie within the tightest tolerance of
        # the line, or a complex pair farther from it than LINE_TOL
        off = np.abs(2.0 * got.eigenvalues.imag / nu - np.round(2.0 * got.eigenvalues.imag / nu))
        snapped = _on_half_line(got.exponents, nu)
        if not ((np.all(snapped) and np.all(off <= 1e-3)) or
                (not np.any(snapped) and np.all(off > LINE_TOL))):
            return None
    if damping_trace is not None and not _liouville_holds(got.liouville_error, previous):
        return None
    return FloquetResult(got.exponents, got.multipliers, got.vectors, got.centring,
                         got.liouville_error, "hill-tracked", got.eigenvalues)


def _real_span(W: np.ndarray) -> np.ndarray:
    """Two real columns spanning the real span of two complex ones that are real or a
    conjugate pair (a real invariant subspace)."""
    if np.abs(W.imag).max() <= 1e-12 * max(np.abs(W).max(), 1e-300):
        return W.real
    k = int(np.argmax(np.abs(W.imag).max(axis=0)))
    return np.column_stack([W[:, k].real, W[:, k].imag])


def _ritz(D0: np.ndarray, D1: np.ndarray, D2: np.ndarray, V: np.ndarray, target: np.ndarray
          ) -> tuple[np.ndarray | None, np.ndarray]:
    """The two Ritz pairs of the quadratic problem on span(V) nearest ``target`` (in
    conjugate pairs when V is real), with vectors V y."""
    A2, A1, A0 = (V.conj().T @ D @ V for D in (D2, D1, D0))
    try:
        L = np.linalg.solve(A2, np.hstack([A0, A1]))
    except np.linalg.LinAlgError:
        return None, V
    k = V.shape[1]
    comp = np.zeros((2 * k, 2 * k), L.dtype)
    comp[:k, k:][np.diag_indices(k)] = 1.0
    np.negative(L, out=comp[k:])
    if not np.all(np.isfinite(comp)):
        return None, V
    theta, Y = np.linalg.eig(comp)
    roots = theta.tolist()  # Python numbers: cheaper in the loops over pairs
    if np.isrealobj(V):
        # conjugate-closed pairs of roots: two real ones, or one complex one and its conjugate
        options = [(i, j) for i in range(2 * k) for j in range(i + 1, 2 * k)
                   if (roots[i].imag == 0.0 and roots[j].imag == 0.0) or
                   (roots[i].imag != 0.0 and abs(roots[j] - roots[i].conjugate()) <=
                    1e-12 * abs(roots[i]))]
    else:
        options = [(i, j) for i in range(2 * k) for j in range(i + 1, 2 * k)]
    if not options:
        return None, V
    t0, t1 = target.tolist()

    def distance(pick: tuple[int, int]) -> float:
        a, b = roots[pick[0]], roots[pick[1]]
        return min(abs(a - t0) + abs(b - t1), abs(a - t1) + abs(b - t0))

    i, j = min(options, key=distance)
    X = V @ Y[:k, [i, j]]
    return theta[[i, j]], X / np.abs(X).max(axis=0)


class _Hill:
    """The Hill matrices of one point (real, as :func:`continuation.floquet.floquet` takes
    them) with what every Q(lambda) on them reuses: the three stacked, so that the real and
    imaginary parts of Q(lambda) come out of one real matrix product, and their row-sum norms
    (:meth:`scale`)."""

    __slots__ = ("size", "stack", "pair", "norms", "coef")

    def __init__(self, D0: np.ndarray, D1: np.ndarray, D2: np.ndarray) -> None:
        m = self.size = D0.shape[0]
        self.norms = [float(np.abs(D).sum(axis=1).max()) for D in (D0, D1, D2)]
        stack = np.concatenate([D2, D1, D0]).reshape(3, m, m)
        self.stack = stack.reshape(3, m * m)
        self.pair = stack[:2].reshape(2 * m, m)  # Delta2 over Delta1, for Q'(lambda) x
        self.coef = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])

    def scale(self, size: float) -> float:
        """A bound of |Q(lambda)| (row sums) at |lambda| = size, for relative residuals."""
        n0, n1, n2 = self.norms
        return n0 + size * n1 + size ** 2 * n2

    def q_into(self, lam: complex, out: np.ndarray) -> np.ndarray:
        """Q(lam) = lam^2 Delta2 + lam Delta1 + Delta0 written into ``out`` (complex, m x m)."""
        coef, sq = self.coef, lam * lam
        coef[0, 0], coef[0, 1], coef[1, 0], coef[1, 1] = sq.real, lam.real, sq.imag, lam.imag
        re, im = coef @ self.stack
        m = self.size
        out.real = re.reshape(m, m)
        out.imag = im.reshape(m, m)
        return out

    def dq_x(self, lam: complex, x: np.ndarray) -> np.ndarray:
        """Q'(lam) x = 2 lam Delta2 x + Delta1 x, x complex and contiguous (Newton's iterate):
        as two real columns, which numpy would otherwise convert both matrices to complex for."""
        m = self.size
        y = (self.pair @ x.view(float).reshape(m, 2)).view(complex)[:, 0]
        return (2.0 * lam) * y[:m] + y[m:]


def shift_copy(v: np.ndarray, ndof: int, harmonics: int, j: int) -> np.ndarray:
    """The eigenvector of the copy lambda + i j nu of the eigenpair (lambda, v): in complex
    exponentials v'_m = v_(m+j), the orders beyond +-H dropped (real basis in and out)."""
    H = harmonics
    if j == 0:
        return np.asarray(v, complex)
    blocks = np.asarray(v, complex).reshape(ndof, 2 * H + 1)
    c, s = blocks[:, 1::2], blocks[:, 2::2]
    e = np.zeros((ndof, 2 * H + 1), complex)  # column m + H
    e[:, H] = blocks[:, 0]
    e[:, H + 1:] = 0.5 * (c - 1j * s)
    e[:, H - 1::-1] = 0.5 * (c + 1j * s)
    moved = np.zeros_like(e)
    if abs(j) <= 2 * H:
        if j > 0:
            moved[:, :2 * H + 1 - j] = e[:, j:]
        else:
            moved[:, -j:] = e[:, :2 * H + 1 + j]
    out = np.empty_like(blocks)
    out[:, 0] = moved[:, H]
    pos, neg = moved[:, H + 1:], moved[:, H - 1::-1]
    out[:, 1::2] = pos + neg
    out[:, 2::2] = 1j * (pos - neg)
    return out.ravel()


def follow_eigenpair(D0: np.ndarray, D1: np.ndarray, D2: np.ndarray, lam: complex,
                     v: np.ndarray) -> tuple[complex, np.ndarray] | None:
    """Newton on [Q(lam) v; c^H v - 1] = 0 from (lam, v): the eigenpair of the matrices D0,
    D1, D2 that continues (lam, v), or None where it does not converge quadratically."""
    return _newton(_Hill(D0, D1, D2), lam, v)


def _newton(hill: _Hill, lam: complex, v: np.ndarray) -> tuple[complex, np.ndarray] | None:
    """:func:`follow_eigenpair` on the matrices of ``hill``."""
    m = hill.size
    c = v / np.vdot(v, v)
    x = v.astype(complex)
    scale = hill.scale(abs(lam))
    J = np.empty((m + 1, m + 1), complex)
    J[m, :m] = c.conj()
    J[m, m] = 0.0
    Q = J[:m, :m]  # Q(lam) is written straight into the Jacobian, not copied there
    rhs = np.empty(m + 1, complex)
    last = float("inf")
    for it in range(MAX_ITERATIONS):
        hill.q_into(lam, Q)
        r = Q @ x
        norm = float(np.abs(r).max()) / (scale * float(np.abs(x).max()))
        if norm <= 1e-13:
            return lam, x
        # not converging quadratically: leave it to the full method; and the last
        # iteration's step would never be tested
        if norm > 0.5 * last or it == MAX_ITERATIONS - 1:
            return None
        last = norm
        J[:m, m] = hill.dq_x(lam, x)
        np.negative(r, out=rhs[:m])
        rhs[m] = -(np.vdot(c, x) - 1.0)
        # LAPACK factorises a (Fortran-ordered) copy of J: its last row stays for the next step
        step, info = _GESV(J, rhs, overwrite_b=True)[2:]
        if info != 0:  # singular
            return None
        x = x + step[:m]
        lam = lam + step[m]
        if not cmath.isfinite(lam):
            return None
    return None
