"""Evaluation and bracketed roots of trigonometric series (formulation/fourier.py) against
independent references: the cos/sin sums written out, and scipy's Brent method on the series."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings, strategies as st
from scipy.optimize import brentq

from formulation import fourier


def direct(c: np.ndarray, tau: float) -> tuple[float, float]:
    """c0 + sum c_k cos k tau + s_k sin k tau and its derivative, term by term."""
    H = (c.size - 1) // 2
    k = np.arange(1, H + 1)
    value = c[0] + np.sum(c[1::2] * np.cos(k * tau) + c[2::2] * np.sin(k * tau))
    slope = np.sum(k * (c[2::2] * np.cos(k * tau) - c[1::2] * np.sin(k * tau)))
    return float(value), float(slope)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 24), st.integers(0, 2**32 - 1))
def test_rows_of_series_agree_with_the_written_out_sums(H, seed):
    rng = np.random.default_rng(seed)
    c = rng.normal(size=(7, 2 * H + 1)) / np.repeat(np.r_[1.0, np.arange(1, H + 1)], 2)[:-1]
    tau = rng.uniform(-10.0, 10.0, size=7)
    value, slope = fourier.series_at(c, tau, derivative=True)
    for i in range(7):
        v, d = direct(c[i], tau[i])
        assert abs(value[i] - v) <= 1e-13 * (1 + np.abs(c[i]).sum())
        assert abs(slope[i] - d) <= 1e-13 * (1 + np.abs(c[i]).sum() * H)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 16), st.integers(0, 2**32 - 1))
def test_bracketed_roots_are_brents_roots(H, seed):
    """Brackets of every sign change on a grid of a random series (some wide, holding several
    inflections, where plain Newton can leave them): each root returned lies in its bracket
    and is the root Brent's method finds there, to 1e-12."""
    rng = np.random.default_rng(seed)
    c = rng.normal(size=2 * H + 1)
    level = float(rng.uniform(-0.5, 0.5))
    grid = np.linspace(0.0, 2.0 * np.pi, int(rng.integers(3 * H + 3, 20 * H + 20)))
    g = np.array([direct(c, t)[0] - level for t in grid])
    cells = np.flatnonzero((g[:-1] > 0) != (g[1:] > 0))
    if not cells.size:
        return
    lo, hi = grid[cells], grid[cells + 1]
    roots = fourier.bracketed_roots(c, np.full(cells.size, level), lo.copy(), hi.copy(),
                                    g[cells], g[cells + 1])
    for r, a, b in zip(roots, lo, hi):
        assert a - 1e-14 <= r <= b + 1e-14
        # one root per bracket is not guaranteed on a coarse grid: the one returned is a root
        assert abs(direct(c, r)[0] - level) <= 1e-12 * (1 + np.abs(c).sum())
        if np.sign(direct(c, a + 1e-9)[1]) == np.sign(direct(c, b - 1e-9)[1]) and \
                all(np.sign(direct(c, t)[1]) == np.sign(direct(c, a)[1])
                    for t in np.linspace(a, b, 50)):
            # monotone on the bracket: its only root, which Brent's method finds too
            assert abs(r - brentq(lambda t: direct(c, t)[0] - level, a, b, xtol=1e-15)) < 1e-12


def test_a_newton_step_leaving_the_bracket_falls_back_to_the_safeguard():
    """sin on [0.5, 4] (root pi): from the chord's zero at 1.86 Newton jumps to 5.3 and heads
    for 2 pi, outside the bracket; the safeguarded iteration still returns pi."""
    c = np.array([0.0, 0.0, 1.0])
    lo, hi = np.array([0.5]), np.array([4.0])
    root = fourier.bracketed_roots(c, np.zeros(1), lo, hi, np.sin(lo), np.sin(hi))
    assert abs(root[0] - np.pi) < 1e-14
