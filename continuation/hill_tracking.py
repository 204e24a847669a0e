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
the 2m-square eigenproblem with eigenvectors and the selection (Fig. 14's case, one BLAS
thread: 0.29 against 1.2 ms at H 12, 0.5 against 6.5 ms at H 24, 1.7 against 27 ms at H 48,
measured). The eigenvalue reached is an eigenvalue of the same matrices the full method
decomposes, so where the full selection would take the same families the two agree to
rounding.

The full selection is needed again (the tracker returns None) where following cannot stand in
for it: Newton does not converge in a few iterations; a followed eigenvector is no longer the
best-centred copy of its family (|m_bar| > 1/2, :func:`continuation.floquet.centring`: a copy
one harmonic over is better centred, the one the selection takes); a real multiplier's
exponent leaves its line Im = 0 or nu/2 (two real multipliers meeting) or a complex pair's
comes close to one (a pair about to split); or Liouville's product of the followed multipliers
misses exp(-tr(M^-1 C) T) by more than ten times the previous point's own error (which is the
truncation's, 1e-6 to 1e-4 on Fig. 14's case at H 12) and 1e-3. The caller
(:mod:`continuation.screen`) then runs the full method, which also catches a change of the
selection itself: it runs wherever |mu| comes close to 1 and every time the largest |mu| has
moved by ``drift``.
"""

from __future__ import annotations

import numpy as np

from .floquet import FloquetResult, centring

#: Newton iterations allowed per exponent
MAX_ITERATIONS = 6
#: how close to its line (in units of nu/2) a real multiplier's exponent must stay, and how far
#: from it a complex pair's: the loosest reading of :func:`continuation.floquet.floquet`, so
#: that none of its readings could take a followed pair for two real multipliers or back
LINE_TOL = 3e-2


def track(D0: np.ndarray, D1: np.ndarray, D2: np.ndarray, ndof: int, harmonics: int,
          nu: float, previous: FloquetResult, damping_trace: float | None = None
          ) -> FloquetResult | None:
    """The Floquet exponents of ``previous`` followed to the Hill matrices D0, D1, D2 (base
    frequency ``nu``), or None where the full selection is needed (module docstring)."""
    if previous.eigenvalues is None or previous.vectors.shape[1] != 2 * ndof:
        return None
    period = 2.0 * np.pi / nu
    lams, vecs, exps = [], [], []
    followed: dict[complex, tuple[complex, np.ndarray]] = {}  # previous exponent -> (lam, v)
    for lam, v, e_prev in zip(previous.eigenvalues, previous.vectors.T, previous.exponents):
        pair = followed.pop(complex(e_prev).conjugate(), None)
        if pair is not None:  # the conjugate of one followed already: its conjugate
            lam, v = pair[0].conjugate(), pair[1].conj()
        else:
            got = follow_eigenpair(D0, D1, D2, complex(lam), v)
            if got is None:
                return None
            lam, v = got
            followed[complex(e_prev)] = got
        e = complex(lam.real, float(np.mod(lam.imag + 0.5 * nu, nu) - 0.5 * nu))
        half = 2.0 * e.imag / nu
        line = abs(half - round(half))
        prev_half = 2.0 * e_prev.imag / nu
        if prev_half == round(prev_half):  # a real multiplier: Im exactly 0 or nu/2
            if line > LINE_TOL or abs(round(half)) != abs(round(prev_half)):
                return None
            e = complex(e.real, 0.5 * nu * round(half))
        elif line <= LINE_TOL:
            return None
        lams.append(lam)
        vecs.append(v)
        exps.append(e)
    V = np.column_stack(vecs)
    score = centring(V, ndof, harmonics)
    if np.any(score > 0.5):
        return None
    exps = np.array(exps)
    error = float("nan")
    if damping_trace is not None:
        error = float(abs(np.sum(exps.real) + damping_trace) * period)
        allowed = (previous.liouville_error if np.isfinite(previous.liouville_error) else 0.0)
        if not error <= max(10.0 * allowed, 1e-3):
            return None
    mult = np.exp(exps * period)
    sort = np.argsort(-np.abs(mult), kind="stable")
    return FloquetResult(exps[sort], mult[sort], V[:, sort], score[sort], error,
                         "hill-tracked", np.array(lams)[sort])


def follow_eigenpair(D0: np.ndarray, D1: np.ndarray, D2: np.ndarray, lam: complex,
                     v: np.ndarray) -> tuple[complex, np.ndarray] | None:
    """Newton on [Q(lam) v; c^H v - 1] = 0 from (lam, v): the eigenpair of the matrices D0,
    D1, D2 that continues (lam, v), or None where it does not converge quadratically."""
    m = D0.shape[0]
    c = v / np.vdot(v, v)
    x = v.astype(complex)
    scale = float(np.abs(D0).sum(axis=1).max() + abs(lam) * np.abs(D1).sum(axis=1).max()
                  + abs(lam) ** 2 * np.abs(D2).sum(axis=1).max())
    J = np.empty((m + 1, m + 1), complex)
    J[m, :m] = c.conj()
    J[m, m] = 0.0
    last = float("inf")
    for _ in range(MAX_ITERATIONS):
        Q = (lam * lam) * D2 + lam * D1 + D0
        r = Q @ x
        norm = float(np.abs(r).max()) / (scale * float(np.abs(x).max()))
        if norm <= 1e-13:
            return lam, x
        if norm > 0.5 * last:  # not converging quadratically: leave it to the full method
            return None
        last = norm
        J[:m, :m] = Q
        J[:m, m] = (2.0 * lam) * (D2 @ x) + D1 @ x
        try:
            step = np.linalg.solve(J, -np.append(r, np.vdot(c, x) - 1.0))
        except np.linalg.LinAlgError:
            return None
        x = x + step[:m]
        lam = lam + step[m]
        if not np.isfinite(lam):
            return None
    return None
