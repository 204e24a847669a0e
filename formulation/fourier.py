"""Truncated Fourier series of period 2 pi in tau, and the matrices of Eqs. (11)-(12).

Coefficient order (per degree of freedom): [c0, c1, s1, ..., cH, sH] of

    x(tau) = c0 + sum_k c_k cos(k tau) + s_k sin(k tau),   tau = (w/q) t.

The paper's Eq. (11) orders sine before cosine; we keep cosine first throughout (the CLI and CSV
convention) and note that the difference is a fixed permutation.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np


def size(harmonics: int) -> int:
    return 2 * harmonics + 1


def labels(harmonics: int) -> list[str]:
    out = ["c0"]
    for k in range(1, harmonics + 1):
        out += [f"c{k}", f"s{k}"]
    return out


def sample_times(samples: int) -> np.ndarray:
    """tau_i = 2 pi i / N, i = 0..N-1 (Fig. 3: t_0 starts the period, t_(N-1) is one step short)."""
    return 2.0 * np.pi * np.arange(samples) / samples


def basis(harmonics: int, tau: np.ndarray) -> np.ndarray:
    """Gamma of Eq. (11)/(12a) at the given tau: row i = [1, cos tau_i, sin tau_i, ...]."""
    tau = np.asarray(tau, dtype=float).ravel()
    G = np.empty((tau.size, size(harmonics)))
    G[:, 0] = 1.0
    kt = np.multiply.outer(tau, np.arange(1, harmonics + 1, dtype=float))
    G[:, 1::2] = np.cos(kt)
    G[:, 2::2] = np.sin(kt)
    return G


def weights(harmonics: int, samples: int) -> np.ndarray:
    """The diagonal of (Gamma' Gamma)^-1 on equispaced samples: 1/N, then 2/N (Eq. 13)."""
    w = np.full(size(harmonics), 2.0 / samples)
    w[0] = 1.0 / samples
    return w


@lru_cache(maxsize=32)
def collocation(harmonics: int, samples: int) -> tuple[np.ndarray, np.ndarray]:
    """(Gamma, Gamma^+) on N equispaced samples; Gamma^+ = (Gamma' Gamma)^-1 Gamma' (Eq. 13).

    For N >= 2H + 1 equispaced samples Gamma' Gamma = diag(N, N/2, ..., N/2), so the
    pseudo-inverse is a scaled transpose (the DFT) and needs no factorisation.
    """
    G = basis(harmonics, sample_times(samples))
    Gp = weights(harmonics, samples)[:, None] * G.T
    G.setflags(write=False)
    Gp.setflags(write=False)
    return G, Gp


@lru_cache(maxsize=32)
def derivative(harmonics: int) -> np.ndarray:
    """Xi of Eq. (12b) without its factor: d/dtau acting on the coefficient vector.

    d/dtau (c cos k tau + s sin k tau) = k s cos k tau - k c sin k tau.
    """
    D = np.zeros((size(harmonics), size(harmonics)))
    for k in range(1, harmonics + 1):
        D[2 * k - 1, 2 * k] = k
        D[2 * k, 2 * k - 1] = -k
    D.setflags(write=False)
    return D


def evaluate(coefficients: np.ndarray, tau: np.ndarray, order: int = 0) -> np.ndarray:
    """The series (or its ``order``-th tau-derivative) at tau; coefficients (..., 2H+1)."""
    coefficients = np.asarray(coefficients, dtype=float)
    H = (coefficients.shape[-1] - 1) // 2
    c = coefficients @ np.linalg.matrix_power(derivative(H).T, order) if order else coefficients
    return c @ basis(H, tau).T


def sample(coefficients: np.ndarray, points: int) -> np.ndarray:
    """The series at tau_i = 2 pi i / points (last axis), by an inverse real FFT: the same values
    as :func:`evaluate` on :func:`sample_times`, at O(points log points)."""
    c = np.asarray(coefficients, dtype=float)
    H = (c.shape[-1] - 1) // 2
    if points < 2 * H + 1:
        raise ValueError(f"points must be >= 2H+1 = {2 * H + 1}")
    spec = np.zeros(c.shape[:-1] + (points // 2 + 1,), dtype=complex)
    spec[..., 0] = c[..., 0] * points
    spec[..., 1:H + 1] = 0.5 * points * (c[..., 1::2] - 1j * c[..., 2::2])
    return np.fft.irfft(spec, n=points, axis=-1)


def amplitudes(coefficients: np.ndarray) -> np.ndarray:
    """|X_k| = sqrt(c_k^2 + s_k^2) for k = 1..H (last axis)."""
    c = np.asarray(coefficients, dtype=float)
    return np.hypot(c[..., 1::2], c[..., 2::2])


def pad(coefficients: np.ndarray, harmonics: int) -> np.ndarray:
    """The same series with ``harmonics`` harmonics (rows of coefficients, 2H+1 columns): the
    orders beyond the given ones zero (a start for Newton at a larger H)."""
    c = np.asarray(coefficients, dtype=float)
    out = np.zeros(c.shape[:-1] + (size(harmonics),))
    out[..., :c.shape[-1]] = c
    return out


def project(values: np.ndarray, harmonics: int) -> np.ndarray:
    """Coefficients of a uniformly sampled period (last axis), by Gamma^+."""
    values = np.asarray(values, dtype=float)
    _, Gp = collocation(harmonics, values.shape[-1])
    return values @ Gp.T


_ROOT_ITERATIONS = 60
_PLAIN_ITERATIONS = 4
_ROOT_TOL = 4.0 * np.finfo(float).eps * (2.0 * np.pi)  # in tau


def series_at(c: np.ndarray, tau: np.ndarray, derivative: bool = False
              ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """The series c (2H+1,) at the points tau, and its tau-derivative if asked (one table for
    both); c (m, 2H+1) with m points tau: row i at tau[i]."""
    tau = np.asarray(tau, dtype=float)
    k = np.arange(1, (c.shape[-1] - 1) // 2 + 1, dtype=float)
    if c.ndim == 2:
        return _rows_at(c[:, 0], c[:, 1::2] - 1j * c[:, 2::2], k, tau, derivative)
    kt = np.multiply.outer(tau, k)
    cos, sin = np.cos(kt), np.sin(kt)
    value = c[0] + cos @ c[1::2] + sin @ c[2::2]
    if not derivative:
        return value
    return value, cos @ (k * c[2::2]) - sin @ (k * c[1::2])


def _rows_at(c0: np.ndarray, z: np.ndarray, k: np.ndarray, tau: np.ndarray,
             derivative: bool = True) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Row i of the series (c0_i, z_i = c_k - i s_k) at tau_i: Re z e^(i k tau) is
    c_k cos + s_k sin, and its derivative Re(i k z e^(i k tau)) = -k Im(z e^(i k tau)), so one
    complex exponential table and two reductions (half the calls of separate cos and sin
    tables: these run at every Newton step of every crossing of an orbit monodromy)."""
    terms = z * np.exp(np.multiply.outer(tau, 1j * k))
    value = c0 + np.add.reduce(terms.real, axis=1)
    return (value, -(terms.imag @ k)) if derivative else value


def _last_step(step: np.ndarray, d: np.ndarray, curv: np.ndarray) -> np.ndarray:
    """Is a Newton step (with g' = d before it) the last one needed? Its size is below the
    tolerance, or the next correction is: that is at most curv step^2 / (2 |g'|), curv >=
    max |g''| (one evaluation fewer than taking it and measuring)."""
    return (np.abs(step) <= _ROOT_TOL) | (0.5 * curv * step * step <= _ROOT_TOL * np.abs(d))


def bracketed_roots(c: np.ndarray, level: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                    glo: np.ndarray, ghi: np.ndarray | None = None) -> np.ndarray:
    """Roots of c(tau) = level in the brackets [lo, hi] (a sign change across each, glo the
    value of c - level at lo, ghi optionally the value at hi, which starts Newton from the
    chord's zero instead of the midpoint; one level per bracket): Newton on the series itself,
    all brackets at once. Where plain Newton does not converge within the bracket in
    ``_PLAIN_ITERATIONS`` steps, the bracket is redone from its start with bisection whenever a
    step would leave it (narrowed at every step), which converges to machine precision from any
    bracket. c (2H+1,) for all brackets, or (m, 2H+1) one row per bracket."""
    neg = glo <= 0.0  # orient so that g(lo) <= 0 < g(hi)
    lo, hi = np.where(neg, lo, hi), np.where(neg, hi, lo)
    x = 0.5 * (lo + hi)
    rows = c if c.ndim == 2 else np.broadcast_to(c, (x.size, c.shape[-1]))
    k = np.arange(1, (c.shape[-1] - 1) // 2 + 1, dtype=float)
    c0 = rows[:, 0] - level  # the level folded into the constant term
    z = rows[:, 1::2] - 1j * rows[:, 2::2]
    curv = np.abs(z) @ (k * k)  # sum k^2 |X_k| >= max |g''|
    idx = np.arange(x.size)  # the brackets still iterating, and their data
    with np.errstate(divide="ignore", invalid="ignore"):
        if ghi is not None:
            # the chord's zero: within O(h^2 g''/g') of the root, two Newton steps fewer than
            # the midpoint on the monodromy's grid cells (the bracket still safeguards)
            ga, gb = np.where(neg, glo, ghi), np.where(neg, ghi, glo)
            chord = lo - ga * (hi - lo) / (gb - ga)
            x = np.where(np.isfinite(chord) & ((chord - lo) * (chord - hi) <= 0.0), chord, x)
        # plain Newton first: a certified monotone cell of the monodromy's grid holds one root,
        # which Newton from the chord's zero reaches in two or three steps; the safeguarded
        # iteration below takes only the brackets where it did not (from their start), so that
        # the common case costs a third of the array operations (they run at every crossing of
        # every orbit monodromy along a curve)
        xs = x
        for _ in range(_PLAIN_ITERATIONS):
            g, d = _rows_at(c0, z, k, xs)
            step = g / d
            xs = xs - step
            done = _last_step(step, d, curv)
            if done.all():
                break
        ok = done & ((xs - lo) * (xs - hi) <= 0.0)  # (False where not finite)
        if ok.all():
            return xs
        x[ok] = xs[ok]
        keep = ~ok
        idx, lo, hi, c0, z, curv = (v[keep] for v in (idx, lo, hi, c0, z, curv))
        xa = x[idx]
        for _ in range(_ROOT_ITERATIONS):
            g, d = _rows_at(c0, z, k, xa)
            step = g / d
            newton = xa - step
            # the step is tested against the bracket before x narrows it, so that a converged
            # Newton step (landing on x itself) is not mistaken for one leaving the bracket
            inside = np.isfinite(newton) & ((newton - lo) * (newton - hi) <= 0.0)
            pos = g > 0.0
            hi, lo = np.where(pos, xa, hi), np.where(pos, lo, xa)
            converged = (g == 0.0) | (inside & _last_step(step, d, curv)) | \
                (np.abs(hi - lo) <= _ROOT_TOL)
            xa = np.where(g == 0.0, xa, np.where(inside, newton, 0.5 * (lo + hi)))
            if converged.all():
                x[idx] = xa
                break
            x[idx[converged]] = xa[converged]
            keep = ~converged
            idx, xa, lo, hi, c0, z, curv = (v[keep] for v in (idx, xa, lo, hi, c0, z, curv))
    return x
