"""The trigonometric sums of the AFT step (Eqs. 12-14) as CasADi expressions that use the
symmetry of equispaced samples, instead of one dense product with the N-column matrix of
cosines and sines.

On N samples tau_i = 2 pi i / N a harmonic m = 2^s r (r odd) is periodic over N / 2^s samples
and changes sign over half of that: sum_i v_i c(m tau_i) (c = cos or sin) equals
sum_(i < N/2^(s+1)) d_i c(m tau_i), d = u[:L/2] - u[L/2:] of the sequence u folded s times
(u <- u[:L/2] + u[L/2:], L its length). Half the orders are odd and take N/2 samples, a quarter
take N/4, and so on: (2M + 1) N / 3 multiply-adds for the orders up to M, plus the folds,
against (2M + 1) N for the dense product. The identity is exact; the sums agree with the dense
product to rounding (tests/test_folded_dft.py). It is the fold of a decimation-in-frequency
FFT without its twiddle factors: the odd orders keep their dense half, which keeps every step a
real product that CasADi evaluates as a dense matrix times a block, and derivatives of every
order through it as through the dense product.

Why: the Jacobian's Gram sums (:func:`formulation.aft.gram`, 13 columns) were three quarters
of an evaluation of R and its Jacobian, and CasADi's product of a dense constant with an
expression has no BLAS behind it. Folded, one evaluation of R with its Jacobian took 0.127
against 0.211 ms at H 12 / N 256, 0.48 against 0.90 ms at H 24 / N 512, 2.06 against 3.97 ms at
H 48 / N 1024 and 0.62 against 0.90 ms on the 10-inertia chain; with the Gram sums in ten
columns instead of thirteen (formulation.aft) 0.135 against 0.270, 0.46 against 0.94, 1.79
against 4.06 and 0.58 against 0.86 ms (benchmarks/bench_evaluation.py against the previous
main, 4b4e6e2, same values to 1e-12).

``rows`` lists (order, kind) pairs, kind 0 for cos and 1 for sin; :func:`basis_rows` gives the
order of :func:`formulation.fourier.basis`'s columns.
"""

from __future__ import annotations

from typing import Sequence

import casadi as ca
import numpy as np

Rows = Sequence[tuple[int, int]]


def basis_rows(harmonics: int) -> list[tuple[int, int]]:
    """(order, kind) of the columns of fourier.basis: 1, cos tau, sin tau, ..., sin H tau."""
    out = [(0, 0)]
    for k in range(1, harmonics + 1):
        out += [(k, 0), (k, 1)]
    return out


def _levels(rows: Rows, N: int) -> list[tuple[int, list[int]]]:
    """[(L, row indices)]: the sequence length at each fold and the rows taken there; a row is
    taken at the first fold where its order, divided by the folds so far, is odd, and every row
    left when L is odd (or 1) is taken from the full folded sequence (the last entry, L odd)."""
    pending = list(range(len(rows)))
    out: list[tuple[int, list[int]]] = []
    L, s = N, 0
    while pending:
        if L % 2:
            out.append((L, pending))
            break
        here = [j for j in pending if (rows[j][0] >> s) % 2 == 1]
        out.append((L, here))
        pending = [j for j in pending if (rows[j][0] >> s) % 2 == 0]
        L //= 2
        s += 1
    return out


def _matrix(rows: Rows, picks: list[int], N: int, count: int) -> np.ndarray:
    """c(m tau_i) for the picked rows and the first ``count`` samples."""
    tau = 2.0 * np.pi * np.arange(count) / N
    return np.array([np.cos(rows[j][0] * tau) if rows[j][1] == 0 else
                     np.sin(rows[j][0] * tau) for j in picks]).reshape(len(picks), count)


_CONSTANTS: dict[tuple, tuple[ca.DM, ca.MX]] = {}


def _constant(rows: Rows, picks: list[int], N: int, count: int, transpose: bool,
              like: ca.MX | ca.DM) -> ca.MX | ca.DM:
    """:func:`_matrix` (or its transpose) as one MX constant (a DM where ``like``, the operand,
    is numeric), made once per process: every series and sum of a harmonic map (x, x', x'', the
    force, the kink terms, the Gram sums) and every map of the same H and N share it, instead of
    converting the same matrix to a DM for each. Building Fig. 14's maps took 0.110 against
    0.124 s at H 24 / N 512 and 0.067 against 0.073 s at H 12 / N 256 (min of 7 fresh processes
    each, alternated), with the same values to the bit."""
    key = (tuple(rows), tuple(picks), N, count, transpose)
    if key not in _CONSTANTS:
        m = _matrix(rows, picks, N, count)
        dm = ca.DM(m.T if transpose else m)
        _CONSTANTS[key] = (dm, ca.MX(dm))
    return _CONSTANTS[key][1 if isinstance(like, ca.MX) else 0]


def trig_sums(rows: Rows, N: int, V: ca.MX) -> ca.MX:
    """len(rows) x k: sum_i V[i, :] c(m tau_i) for every (m, kind) of ``rows`` (V is N x k)."""
    blocks, order = [], []
    u = V
    for L, picks in _levels(rows, N):
        if L % 2:  # folded as far as it goes: the remaining rows on all L samples
            if picks:
                blocks.append(ca.mtimes(_constant(rows, picks, N, L, False, u), u))
                order += picks
            break
        half = L // 2
        lo, hi = u[:half, :], u[half:, :]
        if picks:
            blocks.append(ca.mtimes(_constant(rows, picks, N, half, False, u), lo - hi))
            order += picks
        u = lo + hi
    stacked = ca.vertcat(*blocks)
    where = np.empty(len(rows), dtype=int)
    where[order] = np.arange(len(order))
    return stacked[[int(i) for i in where], :]


def trig_series(rows: Rows, N: int, A: ca.MX) -> ca.MX:
    """N x k: sum_j A[j, :] c(m_j tau_i) at every sample (A is len(rows) x k, one row per
    (m, kind) of ``rows``): the transpose of :func:`trig_sums`, unfolded from the last level."""
    levels = _levels(rows, N)
    z = None
    for L, picks in reversed(levels):
        if L % 2:
            z = ca.mtimes(_constant(rows, picks, N, L, True, A), A[picks, :]) if picks else \
                ca.MX.zeros(L, A.shape[1])
            continue
        half = L // 2
        if z is None:  # N a power of two: the deepest level is a single sample
            z = ca.MX.zeros(half, A.shape[1])
        if picks:
            y = ca.mtimes(_constant(rows, picks, N, half, True, A), A[picks, :])
            z = ca.vertcat(z + y, z - y)
        else:
            z = ca.vertcat(z, z)
    return z
