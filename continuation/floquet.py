"""Floquet exponents from Hill's quadratic eigenvalue problem (Eqs. 25-27 of the reference paper).

Generic: it needs only the Hill matrices (Delta0, Delta1, Delta2) of a harmonic-balance solution
with ``ndof`` coordinates, coefficient blocks [c0, c1, s1, ..., cH, sH] per coordinate, base
frequency nu and response period 2 pi / nu.

    (lambda^2 Delta2 + lambda Delta1 + Delta0) v = 0

is linearised to a standard eigenvalue problem of size 2 m, m = ndof (2H + 1), by the companion
form [[0, I], [-Delta2^-1 Delta0, -Delta2^-1 Delta1]] (Delta2 = M kron I is invertible). Its
2 m eigenvalues contain every Floquet exponent many times over: if lambda is one, lambda + i j nu
is one too for every integer j (the same motion, its Fourier coefficients shifted by j harmonics),
and the truncation adds copies whose eigenvectors sit at the highest harmonics, where the
truncated series is least accurate.

Selection criterion (eigenvector symmetry, after Lazarus & Thomas, C. R. Mecanique 338 (2010)
510-517): write each eigenvector in complex exponentials e^(i m nu t), m = -H..H, and take its
weighted mean harmonic index m_bar = sum m |v_m|^2 / sum |v_m|^2. The copy lambda + i j nu has its
weight moved by -j harmonics, so the representative whose eigenvector is centred on m = 0 is the one
the truncation resolves best; the copies at the edges (|m_bar| near H) are the least accurate. We
take eigenvalues in order of increasing |m_bar|, skip any that is a copy (same real part, imaginary
part differing by a multiple of nu) of one already taken, and stop at 2 ndof. The criterion
"smallest |Im lambda|" is the same as this one for well-resolved solutions but picks spurious
eigenvalues when a high-frequency mode's copies crowd the strip |Im| <= nu/2; eigenvector
centring does not depend on where the modes' frequencies fall.

The multipliers mu = exp(lambda 2 pi / nu) do not depend on which copy is chosen. Liouville's
formula gives their product, exp(-tr(M^-1 C) 2 pi / nu), independently of the solution; the
mismatch is reported as a check of the selection.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FloquetResult:
    """Floquet exponents (2 ndof, complex) and multipliers of one periodic solution, sorted by
    decreasing |multiplier|; ``vectors`` are the matching Hill eigenvectors (m, 2 ndof) in the
    real coefficient basis (complex entries)."""

    exponents: np.ndarray
    multipliers: np.ndarray
    vectors: np.ndarray
    centring: np.ndarray  # |m_bar| of the selected eigenvectors
    liouville_error: float  # |log|prod mu| - log(expected)|, the selection's check
    method: str = "hill"  # which method computed them (another one may fill the same fields)
    eigenvalues: np.ndarray | None = None  # Hill's eigenvalues of ``vectors`` (before the strip)

    @property
    def max_abs(self) -> float:
        return float(np.max(np.abs(self.multipliers)))

    @property
    def stable(self) -> bool:
        """All multipliers strictly inside the unit circle."""
        return self.max_abs < 1.0


def hill_eigen(D0: np.ndarray, D1: np.ndarray, D2: np.ndarray, ndof: int, harmonics: int
               ) -> tuple[np.ndarray, np.ndarray]:
    """All 2 m eigenvalues and the displacement parts (m, 2m) of the eigenvectors."""
    m = D0.shape[0]
    L = np.linalg.solve(D2, np.hstack([D0, D1]))
    companion = np.block([[np.zeros((m, m)), np.eye(m)], [-L[:, :m], -L[:, m:]]])
    lam, V = np.linalg.eig(companion)
    return lam, V[:m]


def centring(V: np.ndarray, ndof: int, harmonics: int, signed: bool = False) -> np.ndarray:
    """|m_bar| of every eigenvector column (the mean harmonic index in complex exponentials);
    m_bar itself if ``signed``."""
    H = harmonics
    size = 2 * H + 1
    blocks = V.reshape(ndof, size, -1)
    c = blocks[:, 1::2, :]
    s = blocks[:, 2::2, :]
    pos = np.sum(np.abs(0.5 * (c - 1j * s)) ** 2, axis=0)  # weight at +k, k = 1..H
    neg = np.sum(np.abs(0.5 * (c + 1j * s)) ** 2, axis=0)  # weight at -k
    zero = np.sum(np.abs(blocks[:, 0, :]) ** 2, axis=0)
    k = np.arange(1, H + 1)[:, None]
    total = zero + pos.sum(axis=0) + neg.sum(axis=0)
    m_bar = np.sum(k * (pos - neg), axis=0) / np.where(total > 0, total, 1.0)
    return m_bar if signed else np.abs(m_bar)


def floquet(D0: np.ndarray, D1: np.ndarray, D2: np.ndarray, ndof: int, harmonics: int,
            nu: float, damping_trace: float | None = None) -> FloquetResult:
    """Select the 2 ndof Floquet exponents among Hill's eigenvalues (module docstring).

    ``nu`` is the base frequency w/q, so the response period is 2 pi / nu; ``damping_trace`` is
    tr(M^-1 C) for Liouville's check (NaN reported without it).
    """
    lam, V = hill_eigen(np.asarray(D0, float), np.asarray(D1, float), np.asarray(D2, float),
                        ndof, harmonics)
    return select(lam, V, ndof, harmonics, nu, damping_trace)


def select(lam: np.ndarray, V: np.ndarray, ndof: int, harmonics: int, nu: float,
           damping_trace: float | None = None) -> FloquetResult:
    """The selection of :func:`floquet` among the Hill eigenpairs (lam, displacement parts V)
    given: all of them, or a conjugate-closed few known to contain the selected families
    (:mod:`continuation.hill_tracking`)."""
    score = centring(V, ndof, harmonics)
    order = np.argsort(score, kind="stable")
    period = 2.0 * np.pi / nu
    best = None
    # A family with a negative real multiplier is its own conjugate (Im lambda = nu/2 mod nu);
    # the truncation leaves its two conjugate representatives a little off that line (1.7e-3
    # of nu/2 on NLvib's example 03 at H 21), so they are recognised as copies only with a
    # loose tolerance, which could in turn merge a genuine complex pair with arg(mu) near pi.
    # Every reading is tried, the tight ones first; Liouville's formula decides.
    for tol in (1e-3, 1e-7, 1e-2, 3e-2):
        idx, exps = _select(lam, order, 2 * ndof, nu, tol)
        error = float("nan")
        if damping_trace is not None:
            error = float(abs(np.sum(exps.real) + damping_trace) * period)
        if best is None or (np.isfinite(error) and error < best[2]):
            best = (idx, exps, error)
        if not np.isfinite(error) or error < 1e-8:
            break
    idx, exps, error = best
    mult = np.exp(exps * period)
    sort = np.argsort(-np.abs(mult), kind="stable")
    vectors = np.column_stack([V[:, i] if i >= 0 else V[:, -1 - i].conj() for i in idx])
    scores = np.array([score[i if i >= 0 else -1 - i] for i in idx])
    raw = np.array([lam[i] if i >= 0 else np.conj(lam[-1 - i]) for i in idx], complex)
    return FloquetResult(exps[sort], mult[sort], vectors[:, sort], scores[sort], error,
                         eigenvalues=raw[sort])


def in_strip(z: complex, nu: float) -> complex:
    """The copy z + i j nu of an exponent in the strip -nu/2 <= Im < nu/2 (same multiplier)."""
    return complex(z.real, float(np.mod(z.imag + 0.5 * nu, nu) - 0.5 * nu))


def _select(lam: np.ndarray, order: np.ndarray, count: int, nu: float, tol: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """Greedy selection in order of centring, skipping copies (module docstring); returns the
    chosen eigenvector indices (-1 - i for the conjugate of eigenvector i) and their exponents
    mapped into the strip |Im| <= nu/2.

    The monodromy matrix is real, so its multipliers are closed under conjugation: a complex
    exponent is taken together with its conjugate (two families, two slots), unless the
    conjugate is a copy of it (2 Im / nu within ``tol`` of an integer: a self-conjugate family,
    one real multiplier, one slot, its exponent put exactly on Im = 0 or nu/2). A complex
    candidate that would need two slots when one is left is passed over.
    """
    scale = max(1.0, float(np.max(np.abs(lam.real)))) if lam.size else 1.0
    chosen: list[int] = []
    exps: list[complex] = []
    taken: list[complex] = []  # raw eigenvalues of the chosen families, conjugates included
    used: set[int] = set()  # eigenvalue indices taken (a complex one with its conjugate)

    def is_copy(z: complex) -> bool:
        # a copy sits a nonzero whole number of nu away; two distinct eigenvalues at the same
        # place are two (nearly degenerate) families, e.g. two real multipliers close together
        for w in taken:
            shift = (z.imag - w.imag) / nu
            if abs(z.real - w.real) <= 1e-6 * scale and round(shift) != 0 and \
                    abs(shift - round(shift)) <= tol:
                return True
        return False

    for i in order:
        if len(exps) >= count:
            break
        if int(i) in used:
            continue
        li = complex(lam[i])
        if is_copy(li):
            continue
        e = in_strip(li, nu)
        # its conjugate is a copy of it only at Im = nu/2 (shift -1); near Im = 0 the conjugate
        # is a distinct family (a genuine pair) unless the eigenvalue is real
        half = 2.0 * e.imag / nu
        self_conjugate = e.imag == 0.0 or (round(half) != 0 and abs(half - round(half)) <= tol)
        partner = int(np.argmin(np.abs(lam - li.conjugate())))
        if self_conjugate:
            chosen.append(int(i))
            exps.append(complex(e.real, 0.5 * nu * round(2.0 * e.imag / nu)))
            taken.append(li)
            used.add(int(i))
            if li.imag != 0.0:
                used.add(partner)  # its conjugate is a copy of it
        elif len(exps) + 2 <= count:
            chosen += [int(i), -1 - int(i)]  # -1 - i: the conjugate of eigenvector i
            exps += [e, e.conjugate()]
            taken += [li, li.conjugate()]
            used.update((int(i), partner))
    if len(exps) < count:  # every remaining one looked like a copy: take the best-centred
        for i in order:
            if int(i) not in chosen and -1 - int(i) not in chosen and len(exps) < count:
                chosen.append(int(i))
                exps.append(in_strip(complex(lam[i]), nu))
    return np.array(chosen), np.array(exps)
