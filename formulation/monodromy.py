"""Monodromy matrix of a harmonic-balance orbit, exact for the piecewise-linear law.

Hill's method (Kim, Rook & Singh 2005, Eqs. 25-27; :mod:`continuation.floquet`) turns the
variational equation (Eq. 26) into an eigenvalue problem of size 2 ndof (2H + 1) and has to pick
2 ndof exponents out of the truncation's copies; on chains that choice goes wrong at isolated
points. Here the variational equation is integrated along the HBM orbit x(t) itself (the
truncated Fourier series, not samples of it):

    M y'' + C y' + K_t(t) y = 0,   K_t = K + sum_e K_e f_e'(u_e(t)) B_e w_e^T,   u_e = w_e . x,

in first-order form z' = A(t) z, z = (y, y'), A = [[0, I], [-M^-1 K_t, -M^-1 C]].

Exact clearances (Eq. 1). f_e' is alpha inside [-b_minus, b_plus] and 1 outside, so A is
constant between the instants where some u_e(t) crosses +b_plus or -b_minus. f_e is continuous,
so the field is continuous at a crossing and the saltation matrix is the identity (the argument
is spelled out in :mod:`simulation.shooting`). The monodromy over T = q 2 pi / w is then

    Phi = expm(A_J dt_J) ... expm(A_2 dt_2) expm(A_1 dt_1),

2 ndof x 2 ndof with nothing to select, and det Phi = exp(-tr(M^-1 C) T) (Liouville) holds by
construction, to rounding. The only approximation is the orbit: Phi is exact for the HBM series,
which differs from the true orbit by the truncation (crossing times move by the orbit error
over |u_e'|).

Locating the crossings (:func:`series_roots`). g(tau) = u_e(tau) - level is a trigonometric
polynomial of degree H in tau = w t / q. It is sampled on 16 (2H + 1) points per response period
(16 points per shortest wavelength; the series already spans the whole q-period, so no further
factor q is needed) and every cell [a, b] of width h is classified with certified bounds: by
Taylor's theorem f differs from its chord by at most h^2/8 max|f''|, and max|g''| <= sum k^2
|X_k|, max|g'''| <= sum k^3 |X_k| (X_k the harmonics of u_e). A cell is

- *monotone* if g' has one sign at both ends and exceeds the g'''-bound there: then it holds a
  root exactly when g changes sign across it, and that root is unique;
- *empty* if g has one sign at both ends and exceeds the g''-bound there;
- otherwise unresolved, and bisected.

Grazing. A shallow excursion past a transition (a pair of roots closer than a cell, with no
sign change on the grid) leaves every cell around it unresolved, so the bisection homes in on
it until the pair is split by a sample or the cell is certified empty. The bisection stops when
the g''-bound falls below the rounding level of the series (16 eps (|c0 - level| + sum |X_k|)):
an excursion shallower than that cannot be told from none in floating point. Such a cell
without a sign change is counted as a (near-)tangency, reported in ``grazing`` and adds no
interval; the interval it may hide is at most sqrt(8 rounding / |g''|) long (about 1e-7 in tau
for a series whose size and curvature are comparable), the inherent conditioning of a double
root, and changes Phi by that length times (1 - alpha) K_e / M. Every bracketed root is then
refined by Newton's method on the series, safeguarded by bisection, to machine precision.

What this does not remove. (i) Truncation: the HBM series is not the true orbit. The third
derivative of u_e jumps at every crossing, so the series' error there falls like H^-3, and so
does the error of the multipliers against shooting (measured: Case 2 at Omega 0.45, largest
|mu| off by 7e-4, 7e-5, 1e-5 at H = 12, 24, 48; the 10-inertia chain at Omega 1.5 by 1e-3,
1e-4, 1.5e-5). Where Hill's selection is right its multipliers are often closer to shooting's
at the same H; where it is wrong (Liouville's product off) this one still has the 2 ndof
multipliers of the orbit. (ii) Sub-sample excursions: the AFT residual sees the law only at its
N samples (crossings between samples enter through the kink correction), while this monodromy
sees every excursion of the series. Near grazing the two can disagree about a shallow
excursion, and a grazing orbit is not differentiable in its initial state anyway (square-root
sensitivity): there neither is to be trusted more than shooting with event location.

Uncertainty of the largest |multiplier| (``uncertainty=True``). For the exact law Phi depends on
the orbit only through its crossing times, so the truncation's whole effect on the multipliers
is that of the crossings' displacements. Moving crossing t_i (between intervals with stages A_b
before and A_a after) changes Phi at the rate dPhi/dt_i = L_i (A_b - A_a) R_i (R_i the product of
the exponentials up to t_i, L_i of those after it), and a simple multiplier at the rate
dmu/dt_i = w^H (dPhi/dt_i) v / (w^H v) (w, v its left and right eigenvectors). A crossing moves
by dt_i = du / |u_e'(t_i)| when the coupling's series is off by du there; du is estimated from
the series' tail: the third derivative of u_e jumps at every crossing, so its harmonics fall
like k^-4 and those beyond H add up to about (H / 3) |X_H| (|X_H| the larger of the last two
harmonics' amplitudes, as the last alone vanishes on orbits with half-wave symmetry). The
uncertainty is sum_i |d|mu|/dt_i| dt_i: a first-order estimate, not a bound. A shallow
crossing (small |u_e'|) or a nearly double largest multiplier (w^H v small) makes it large,
which is where the orbit monodromy is not to be trusted to its digits. Against shooting (the
largest |mu| of the true orbit) at 350 points where shooting converged (the samples of
``validate`` on the default curves of Fig. 14, two_dof.toml, clutch_and_gear.toml and the
10-inertia chain at H 12 and H 24, and of Case 2 and Fig. 12 at H 12, period-2 and period-4
branches included) the difference exceeded the estimate at 14 points, by at most 5.3 times; at
117 of the 118 points where the estimate was at most 1e-3 the difference was at most 8.4e-4.
The exception is the chain's fold at Omega 0.78095 at H 24 (estimate 7.6e-4, difference 4.0e-3;
5.3 times): at a fold the orbit is not isolated, so a truncation error moves it by much more
than its crossing times say. Next come Fig. 14's Omega 0.50129 (|mu| 1.004, second period-2
branch; 3.3 times) and the grazing point 0.48929 beside it (3.1 times). On the chain at H 12
every orbit with contacts is estimated above 1e-3 (at the same fold, 1.2e-2 against a
difference of 2.3e-2). :mod:`clearance_hbm.validate` reports both at every point it checks.
It is a test of resolution rather than an error bar: the contributions are summed in absolute
value, and at a shallow crossing the first-order displacement can exceed the interval it
bounds, so it is mostly pessimistic. For the critical multiplier at the nine period doublings
of Fig. 14, Case 2 and Fig. 12 (H 12) it was 0.4 to 25 times shooting's distance from -1 at the
located point; on clutch_and_gear.toml's curve it reached 10 where shooting's |mu| differed by
3e-2 (Omega 0.64142, a period-2 branch).

Regularised law (``sharpness``: sgn ~ tanh, :mod:`formulation.clearance`). f_e' varies
continuously, there are no intervals of constant A, and Phi' = A(t) Phi is integrated by the
fourth-order Magnus method with two Gauss points (global error O(h^4); its order is tested by
halving h), on fixed steps that also stop at the exact couplings' crossings if a model mixes
both laws:

    A_1,2 = A(t + (1/2 -+ sqrt(3)/6) h),   Omega = h/2 (A_1 + A_2) + sqrt(3)/12 h^2 [A_2, A_1],

    Phi <- expm(Omega) Phi.

tr Omega = -h tr(M^-1 C), so Liouville's product is exact here as well.
"""

from __future__ import annotations

import math
import threading
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from functools import lru_cache
from typing import Iterator

import numpy as np
from scipy.linalg import eig, expm, get_lapack_funcs
from threadpoolctl import ThreadpoolController

from . import fourier
from .clearance import exact_slope
from .equations import Model, NumericEquations, numeric_equations
from .errors import InputError, check_int, check_positive

_EPS = np.finfo(float).eps
_GRID_PER_HARMONIC = 16  # grid points per 2H + 1: 16 per shortest wavelength of the series
_MAX_CELLS = 1 << 16  # safety cap on unresolved cells (a nearly constant g at the level)
_GAUSS = (0.5 - math.sqrt(3.0) / 6.0, 0.5 + math.sqrt(3.0) / 6.0)
_MAGNUS_PER_TRANSITION = 12  # Magnus steps across the tanh slope's transition (default steps)
_EIGEN_CONDITION = 1e4  # largest cond(V) of a stage's eigenvectors used for its exponentials
_EIGEN_STAGES = 256  # stages whose eigendecompositions are kept, per model (about 13 kB each
# at 10 DOF); further stages take scipy's expm
_ZERO, _TWO_PI = np.zeros(1), np.full(1, 2.0 * np.pi)  # a period's ends, for the edges
_CODED_COUPLINGS = 10  # stages looked up by code up to this many couplings
# LAPACK's eigenvalues without numpy.linalg.eigvals' checks and conversions (about 15 us
# of its 85 on the 10-inertia chain's 20 x 20 monodromy)
_GEEV = get_lapack_funcs("geev", dtype=np.float64)
_THREADS: list[ThreadpoolController] = []  # built on first use, once the BLAS libraries are loaded


_HELD = [0]  # how many one_blas_thread contexts are open (BLAS is limited process-wide)


def _one_blas_thread():
    """A context with BLAS limited to one thread. The matrices here are 2 ndof square (a few
    dozen rows at most), where threads only cost: on a loaded machine, OpenBLAS threads that
    wait for a core made a 2 x 2 Magnus run 100 times slower (measured). A cached controller
    switches in about 10 us (threadpool_limits itself takes about 1 ms)."""
    if not _THREADS:
        _THREADS.append(ThreadpoolController())
    return _THREADS[0].limit(limits=1, user_api="blas")


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """BLAS limited to one thread for a whole computation (a frequency response), within which
    :func:`orbit_monodromy` does not switch again: on the 10-inertia chain's curve its own
    switch cost 75 us an orbit, 0.08 s over 1080 orbits (measured)."""
    with _one_blas_thread():
        _HELD[0] += 1
        try:
            yield
        finally:
            _HELD[0] -= 1


@dataclass(frozen=True)
class MonodromyResult:
    """Monodromy matrix of one HBM orbit over its response period T = q 2 pi / w.

    ``monodromy`` is Phi(T, 0) in the state (x, v) of the model's coordinates (the same matrix
    shooting returns at t0 = 0 on the true orbit); ``multipliers`` its eigenvalues, sorted by
    decreasing modulus. ``crossings`` are the times in [0, T) where an exact coupling crosses a
    transition, sorted, with ``crossing_coupling`` (index into the model's couplings) and
    ``crossing_level`` (+1: +b_plus, -1: -b_minus). ``grazing`` are times of near-tangencies
    closer to a transition than the series' rounding (no interval added; module docstring).
    ``liouville_error`` is |log|det Phi| + tr(M^-1 C) T|. ``method`` is "piecewise-exact" (one
    exponential per interval) or "magnus4" (regularised law present); ``steps`` the number of
    matrix exponentials multiplied. ``uncertainty`` is the estimated error of the largest
    |multiplier| against the true orbit's (module docstring), NaN where not asked for or not
    computed (the Magnus quadrature).
    """

    multipliers: np.ndarray
    monodromy: np.ndarray
    crossings: np.ndarray
    crossing_coupling: np.ndarray
    crossing_level: np.ndarray
    grazing: np.ndarray
    period: float
    liouville_error: float
    method: str
    steps: int
    uncertainty: float = math.nan

    @property
    def max_abs(self) -> float:
        """Largest |Floquet multiplier|."""
        return float(np.abs(self.multipliers).max())

    @property
    def stable(self) -> bool:
        """All multipliers strictly inside the unit circle."""
        return self.max_abs < 1.0

    @property
    def exponents(self) -> np.ndarray:
        """Floquet exponents log(mu) / T (principal branch: Im in (-pi/T, pi/T])."""
        return np.log(self.multipliers.astype(complex)) / self.period


# -- roots of a trigonometric polynomial ----------------------------------------------------------
@lru_cache(maxsize=32)
def _grid(H: int) -> tuple[np.ndarray, np.ndarray]:
    """(T, dT), (2H+1, n+1): coefficients @ T are the series on the classification grid, with
    the first sample repeated at the end (so that the last cell wraps round to it exactly), and
    @ dT its tau-derivative; n = _GRID_PER_HARMONIC (2H + 1). One small product per orbit
    instead of an inverse FFT and a roll for each."""
    n = _GRID_PER_HARMONIC * (2 * H + 1)
    G = fourier.collocation(H, n)[0].T
    T = np.concatenate([G, G[:, :1]], axis=1)
    dT = fourier.derivative(H).T @ T
    T.setflags(write=False)
    dT.setflags(write=False)
    return T, dT


@lru_cache(maxsize=64)
def _cells(H: int, count: int) -> tuple[np.ndarray, np.ndarray]:
    """(start of every grid cell, its level) for ``count`` levels: the first pass's cells,
    the same for every orbit with that many reachable levels."""
    n = _GRID_PER_HARMONIC * (2 * H + 1)
    a = np.tile(np.arange(n) * (2.0 * np.pi / n), count)
    which = np.repeat(np.arange(count), n)
    a.setflags(write=False)
    which.setflags(write=False)
    return a, which


def _crossings(c: np.ndarray, levels: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(roots, their level's index, grazing, its level's index) of c(tau) = level for each of
    ``levels``, unsorted: all levels in one pass of the certified classification (module
    docstring) and one vectorised Newton. ``c`` is one series (2H+1,) for every level or one
    row per level (L, 2H+1), so that every crossing of an orbit takes one pass (a pass per
    coupling cost about twice as much on the 10-inertia chain's three clearances, measured)."""
    H = (c.shape[-1] - 1) // 2
    L = levels.size
    none = np.empty(0), np.empty(0, int), np.empty(0), np.empty(0, int)
    if H == 0 or L == 0:
        return none
    rows = c if c.ndim == 2 else np.broadcast_to(c, (L, c.shape[-1]))  # the series per level
    amp = fourier.amplitudes(rows)
    reach = np.abs(rows[:, 0] - levels)
    total = np.add.reduce(amp, axis=1)
    # what one evaluation of the series can resolve, per level
    rounding = 16.0 * _EPS * (reach + total)
    # |g - c0| <= sum |X_k|: a level farther than that (and the rounding) is never reached
    # (an orbit inside its clearances: most of a chain's curve away from resonances)
    near = (reach <= total + rounding).nonzero()[0]
    if not near.size:
        return none
    if near.size < L:
        rows, levels, amp, rounding = rows[near], levels[near], amp[near], rounding[near]
    k = np.arange(1, H + 1, dtype=float)
    m2 = amp @ k**2  # >= max |g''|, per level
    m3 = amp @ k**3  # >= max |g'''|
    T, dT = _grid(H)
    n = T.shape[1] - 1
    h = 2.0 * np.pi / n
    g = rows @ T - levels[:, None]
    dg = rows @ dT
    a, which = _cells(H, near.size)
    # cell i is [tau_i, tau_(i+1)], the last one wrapping round to 2 pi
    ga, gb = g[:, :-1].ravel(), g[:, 1:].ravel()
    da, db = dg[:, :-1].ravel(), dg[:, 1:].ravel()
    found: list[tuple[np.ndarray, ...]] = []
    grazing: list[tuple[np.ndarray, np.ndarray]] = []
    while True:
        b = a + h
        bound2, bound3 = 0.125 * h * h * m2[which], 0.125 * h * h * m3[which]
        change = (ga > 0.0) != (gb > 0.0)
        monotone = (np.sign(da) == np.sign(db)) & (np.minimum(np.abs(da), np.abs(db)) > bound3)
        empty = ~change & (np.minimum(np.abs(ga), np.abs(gb)) > bound2)
        take = change & monotone
        found.append((a[take], b[take], ga[take], gb[take], which[take]))
        rest = ~(take | empty | monotone)
        if not rest.any():
            break
        leaf = rest & ((bound2 <= rounding[which]) | (np.count_nonzero(rest) > _MAX_CELLS))
        # nothing more to certify in floating point: a sign change still brackets a root (an
        # odd number of them within one rounding-sized cell), no sign change is a tangency
        final = leaf & change
        found.append((a[final], b[final], ga[final], gb[final], which[final]))
        touch = leaf & ~change
        grazing.append((a[touch] + 0.5 * h, which[touch]))
        rest &= ~leaf
        if not rest.any():
            break
        a, ga, gb, da, db, which = (v[rest] for v in (a, ga, gb, da, db, which))
        h *= 0.5
        mid = a + h
        gm, dm = fourier.series_at(rows[which], mid, derivative=True)
        gm = gm - levels[which]
        a, which = np.concatenate([a, mid]), np.concatenate([which, which])
        ga, gb = np.concatenate([ga, gm]), np.concatenate([gm, gb])
        da, db = np.concatenate([da, dm]), np.concatenate([dm, db])
    lo, hi, glo, ghi, owner = found[0] if len(found) == 1 else \
        (np.concatenate(v) for v in zip(*found))
    roots = np.mod(fourier.bracketed_roots(rows[owner], levels[owner], lo, hi, glo, ghi),
                   2.0 * np.pi) if lo.size else lo
    gz, gz_owner = (np.concatenate(v) for v in zip(*grazing)) if grazing else none[2:]
    return roots, near[owner], gz, near[gz_owner]


def _level_roots(c: np.ndarray, levels: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """(roots, grazing) of c(tau) = level for each of ``levels``, each sorted
    (:func:`_crossings`)."""
    roots, owner, gz, gz_owner = _crossings(c, levels)
    return [(np.sort(roots[owner == i]), np.sort(gz[gz_owner == i]))
            for i in range(levels.size)]


def series_roots(coefficients: np.ndarray, level: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Every tau in [0, 2 pi) where the series [c0, c1, s1, ..., cH, sH] equals ``level``.

    Certified grid classification and bisection near tangencies, then safeguarded Newton on the
    series (module docstring). Returns (roots, grazing): roots sorted, to machine precision;
    grazing the centres of cells where the series comes within its rounding level of ``level``
    without a sign change (a tangency the arithmetic cannot resolve; no root reported there).
    """
    c = np.array(coefficients, dtype=float).ravel()
    if c.size % 2 != 1:
        raise InputError(f"coefficients must have 2H+1 entries (got {c.size})")
    return _level_roots(c, np.array([float(level)]))[0]


# -- the monodromy matrix -------------------------------------------------------------------------
@lru_cache(maxsize=16)
def _identity(n: int) -> np.ndarray:
    out = np.eye(n)[None]
    out.setflags(write=False)
    return out


def _ordered_product(E: np.ndarray) -> np.ndarray:
    """E[-1] @ ... @ E[1] @ E[0] by pairwise products (log2 of the count numpy calls)."""
    while E.shape[0] > 1:
        if E.shape[0] % 2:
            E = np.concatenate([E, _identity(E.shape[1])])
        E = E[1::2] @ E[0::2]
    return E[0]


class _Stages:
    """A(t) of the variational equation for one model: the constant part and one rank-one term
    per coupling, A = base + sum_e slope_e(t) [[0, 0], [-M^-1 K_e B_e w_e^T, 0]], so that A at
    many instants is one broadcast sum. Built once per model (:func:`_stages`): it does not
    depend on the orbit, nor do the exact law's stages (constant slopes), whose eigen-
    decompositions are kept so that an interval's exponential is V diag(exp(lambda dt)) V^-1,
    one small product instead of a scaling-and-squaring Pade (on the 10-inertia chain's orbits
    with 10 crossings, 0.02 ms against 0.23 ms for scipy's expm of the 11 intervals)."""

    def __init__(self, eq: NumericEquations) -> None:
        n = self.n = eq.ndof
        Minv = np.linalg.inv(eq.M)
        self.base = np.zeros((2 * n, 2 * n))
        self.base[:n, n:] = np.eye(n)
        self.base[n:, :n] = -Minv @ eq.K
        self.base[n:, n:] = -Minv @ eq.C
        self.damping_trace = float(np.trace(Minv @ eq.C))
        self.couplings = eq.couplings
        # -M^-1 K_e B_e w_e^T: the stiffness slope multiplies it
        self.terms = np.array([-np.outer(Minv @ cp.direction * cp.stiffness, cp.selector)
                               for cp in eq.couplings]).reshape(len(eq.couplings), n, n)
        self.selectors = np.array([cp.selector for cp in eq.couplings]
                                  ).reshape(len(eq.couplings), n)
        # (coupling, side, level) of every transition of an exact clearance; the open side of
        # a one-sided contact (an infinite gap) has nothing to cross
        self.crossed = [(e, lev, level) for e, cp in enumerate(eq.couplings)
                        if cp.clearance.exact
                        for lev, level in ((1, cp.b_plus), (-1, -cp.b_minus))
                        if math.isfinite(level)]
        self.levels = np.array([level for _, _, level in self.crossed])
        self.crossed_coupling = np.array([e for e, _, _ in self.crossed], dtype=int)
        self._bits = 1 << np.arange(min(len(eq.couplings), 62), dtype=np.int64)
        self.crossed_side = np.array([lev for _, lev, _ in self.crossed], dtype=int)
        self.smooth = [e for e, cp in enumerate(eq.couplings) if not cp.clearance.exact]
        # the exact law's parameters as columns, one row per coupling (clearance.exact_slope)
        self._alpha, self._b_plus, self._b_minus = (
            np.array([getattr(cp.clearance, name) for cp in eq.couplings], dtype=float
                     ).reshape(-1, 1) for name in ("alpha", "b_plus", "b_minus"))
        self._eigen: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray] | None] = {}
        # decompositions by stage code, for up to _CODED_COUPLINGS couplings (2^couplings codes;
        # -1 not met yet, -2 none)
        coded = len(eq.couplings) <= _CODED_COUPLINGS
        self._slot = np.full(1 << len(eq.couplings), -1) if coded else None
        self._count = 0
        self._lock = threading.Lock()
        self._lam = np.empty((4, 2 * n), complex)
        self._V, self._Vinv = np.empty((4, 2 * n, 2 * n), complex), np.empty((4, 2 * n, 2 * n),
                                                                           complex)

    def slopes(self, u: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """(k, couplings) stiffness slopes at the instants tau (k,) of the orbit whose
        couplings' series are u (couplings, 2H+1)."""
        values = fourier.evaluate(u, tau)
        if not self.smooth:  # every law exact: all couplings at once
            return exact_slope(values, self._alpha, self._b_plus, self._b_minus).T
        return np.array([cp.clearance.slope(v) for cp, v in zip(self.couplings, values)]
                        ).reshape(len(self.couplings), tau.size).T

    def at(self, slopes: np.ndarray) -> np.ndarray:
        """A for each row of slopes (k, couplings) -> (k, 2n, 2n)."""
        n = self.n
        A = np.broadcast_to(self.base, (slopes.shape[0], 2 * n, 2 * n)).copy()
        A[:, n:, :n] += np.einsum("ke,eij->kij", slopes, self.terms)
        return A

    def _decomposition(self, slopes: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(lambda, V, V^-1) of the stage with these slopes; None where V is too ill-
        conditioned for V diag(exp) V^-1 to be accurate (a nearly defective stage) or the
        decomposition does not give the stage back to 1e-13: that stage takes scipy's expm."""
        key = slopes.tobytes()
        if key not in self._eigen:
            if len(self._eigen) >= _EIGEN_STAGES:
                return None  # decomposing a stage used once costs more than its expm
            A = self.at(slopes[None])[0]
            lam, V = np.linalg.eig(A)
            got = None
            if np.linalg.cond(V) <= _EIGEN_CONDITION:
                Vinv = np.linalg.inv(V)
                # the decomposition must give A back (LAPACK's balancing made one stage of a
                # 3-inertia chain with alpha = 0 come back off by 4e-9 at cond(V) = 45)
                if np.abs((V * lam) @ Vinv - A).max() <= 1e-13 * max(1.0, np.abs(A).max()):
                    got = (lam, V, Vinv)
            self._eigen[key] = got
        return self._eigen[key]

    def exponentials(self, slopes: np.ndarray, dt: np.ndarray) -> np.ndarray:
        """expm(A_i dt_i) for the exact law's constant stages, slopes (k, couplings) (each
        alpha or 1), over dt (k,)."""
        # one stage per distinct row; the exact law's slopes are alpha or 1, so a bit per
        # coupling (slope not 1) tells the rows apart (np.unique over rows cost more than the
        # rest of this)
        if slopes.shape[1] < 63:
            code = (slopes != 1.0) @ self._bits
        else:
            code = np.unique(slopes, axis=0, return_inverse=True)[1].ravel()
        if self._slot is not None:
            # the stages met so far, by code: their decompositions gathered by one index
            # (no np.unique or stacking per orbit: a third of this on the 10-inertia chain)
            slot = self._slot[code]
            if (slot == -1).any():
                with self._lock:  # a table filed in steps: one writer (the reads need none)
                    for c in np.unique(code[self._slot[code] == -1]):
                        self._keep(int(c),
                                   self._decomposition(slopes[int(np.argmax(code == c))]))
                slot = self._slot[code]
            if (slot >= 0).all():
                return self._batched(self._lam[slot], self._V[slot], self._Vinv[slot], dt)
        _, first, which = np.unique(code, return_index=True, return_inverse=True)
        decs = [self._decomposition(slopes[i]) for i in first]
        if all(d is not None for d in decs):
            return self._batched(*(np.stack([d[j] for d in decs])[which] for j in range(3)), dt)
        n2 = 2 * self.n
        E = np.empty((dt.size, n2, n2))
        for j, dec in enumerate(decs):
            rows = np.flatnonzero(which == j)
            if dec is None:
                E[rows] = expm(self.at(slopes[first[j]][None]) * dt[rows, None, None])
                continue
            E[rows] = self._batched(*(np.broadcast_to(m, (rows.size,) + m.shape) for m in dec),
                                    dt[rows])
        return E

    @staticmethod
    def _batched(lam: np.ndarray, V: np.ndarray, Vinv: np.ndarray, dt: np.ndarray
                 ) -> np.ndarray:
        """V diag(exp(lambda dt)) V^-1 of every interval at once, one batched product (a
        product per stage cost four times as much on the 10-inertia chain)."""
        return ((V * np.exp(dt[:, None] * lam)[:, None, :]) @ Vinv).real

    def _keep(self, code: int, dec: tuple[np.ndarray, np.ndarray, np.ndarray] | None) -> None:
        """File a stage's decomposition under its code (-2: none, the stage takes expm)."""
        if dec is None:
            self._slot[code] = -2
            return
        i = self._count
        if i == self._lam.shape[0]:  # grow the tables
            self._lam, self._V, self._Vinv = (np.concatenate([t, np.empty_like(t)])
                                              for t in (self._lam, self._V, self._Vinv))
        self._lam[i], self._V[i], self._Vinv[i] = dec
        self._slot[code] = i
        self._count += 1


@lru_cache(maxsize=16)
def _stages(model: Model) -> _Stages:
    return _Stages(numeric_equations(model))


def _check_coefficients(model: Model, coefficients: np.ndarray) -> np.ndarray:
    a = np.array(coefficients, dtype=float)
    n = int(model.ndof)
    if a.ndim == 1 and n == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[0] != n or a.shape[1] % 2 != 1 or a.shape[1] < 3:
        raise InputError(f"coefficients must have shape (ndof, 2H+1) = ({n}, 2H+1), H >= 1 "
                         f"(got {np.shape(coefficients)})")
    if not np.all(np.isfinite(a)):
        raise InputError("coefficients must be finite")
    return a


def orbit_monodromy(model: Model, omega: float, coefficients: np.ndarray, subharmonic: int = 1,
                    steps: int | None = None, uncertainty: bool = False) -> MonodromyResult:
    """Monodromy matrix and Floquet multipliers of the HBM orbit ``coefficients`` (module
    docstring).

    Parameters
    ----------
    model : any model (sdof, 2-dof, chain); exact and regularised clearances, asymmetric
        transitions, one-sided contacts and alpha = 0 alike.
    omega : excitation frequency w (rad/s, the model's time unit).
    coefficients : (ndof, 2H+1) Fourier coefficients [c0, c1, s1, ..., cH, sH] in harmonics of
        w / q, as :class:`formulation.solution.HBMSolution` holds them (1-D allowed for ndof 1).
    subharmonic : q, the response period in excitation periods.
    steps : Magnus steps per response period when a regularised clearance is present (ignored
        otherwise). Default: enough for ``_MAGNUS_PER_TRANSITION`` steps across the tanh
        slope's transition at the orbit's fastest crossing, at least 16 (2H + 1).
    uncertainty : also estimate the error of the largest |multiplier| (module docstring; about
        as much again as the monodromy itself; exact clearances only, NaN otherwise).

    Returns
    -------
    MonodromyResult; Phi(T, 0) with T = q 2 pi / w.
    """
    omega = check_positive("omega", omega)
    q = check_int("subharmonic", subharmonic, 1)
    a = _check_coefficients(model, coefficients)
    if steps is not None:
        steps = check_int("steps", steps, 1)
    with nullcontext() if _HELD[0] else _one_blas_thread():
        return _monodromy(_stages(model), omega, a, q, steps, bool(uncertainty))


class OrbitMonodromy:
    """:func:`orbit_monodromy` of one model's orbits, many of them: the model's stages found
    once, and the orbit's coefficients taken as they come from the caller that solved for
    them, (ndof, 2H+1) and finite (a curve's corrector). Along the 10-inertia chain's curve
    the per-orbit checks and the model's cache lookup (it hashes the model) cost 60 us of an
    orbit's 0.9 ms (measured)."""

    def __init__(self, model: Model) -> None:
        self._stages = _stages(model)

    def __call__(self, omega: float, coefficients: np.ndarray, subharmonic: int = 1,
                 uncertainty: bool = False) -> MonodromyResult:
        with nullcontext() if _HELD[0] else _one_blas_thread():
            return _monodromy(self._stages, float(omega), coefficients, int(subharmonic), None,
                              uncertainty)


def _monodromy(st: _Stages, omega: float, a: np.ndarray, q: int,
               steps: int | None, uncertainty: bool = False) -> MonodromyResult:
    u = st.selectors @ a  # the couplings' series
    H = (a.shape[1] - 1) // 2
    period = q * 2.0 * np.pi / omega
    dt_dtau = q / omega

    # crossings of the exact couplings, in tau, merged over couplings and levels
    if st.crossed:
        tau_x, level, graze, _ = _crossings(u[st.crossed_coupling], st.levels)
        order = np.lexsort((level, tau_x))  # by time, coincident ones by level
        tau_x, level = tau_x[order], level[order]
        owner_x, side_x = st.crossed_coupling[level], st.crossed_side[level]
        graze.sort()
    else:
        tau_x = graze = np.empty(0)
        owner_x = side_x = np.empty(0, int)
    # tau_x is sorted within [0, 2 pi): coincident crossings give empty intervals, dropped
    edges = np.concatenate([_ZERO, tau_x, _TWO_PI])
    width = edges[1:] - edges[:-1]
    keep = width > 0.0
    left, width = edges[:-1][keep], width[keep]

    smooth = st.smooth
    if not smooth:
        # constant A on each interval: its stage read off the series at the interval's middle
        # (robust to coincident or duplicated crossing times, which give empty intervals)
        slopes = st.slopes(u, left + 0.5 * width)
        E = st.exponentials(slopes, width * dt_dtau)
        method = "piecewise-exact"
    else:
        if steps is None:
            dT = _grid(H)[1]  # |u'| on the roots' grid
            speed = max(float(np.max(np.abs(u[e] @ dT))) * st.couplings[e].clearance.sharpness
                        for e in smooth)
            # the slope's transition lasts ~ 1/(sharpness |u'|) in tau
            steps = max(16 * (2 * H + 1),
                        math.ceil(_MAGNUS_PER_TRANSITION * 2.0 * np.pi * speed))
        # each interval of constant exact stages gets its share of the steps (at least one)
        per = np.maximum(1, np.ceil(steps * width / (2.0 * np.pi)).astype(int))
        h = np.repeat(width / per, per)
        local = np.arange(h.size) - np.repeat(np.cumsum(per) - per, per)  # step within interval
        start = np.repeat(left, per) + h * local
        A1, A2 = (st.at(st.slopes(u, start + g * h)) for g in _GAUSS)
        hd = (h * dt_dtau)[:, None, None]
        Om = 0.5 * hd * (A1 + A2) + (math.sqrt(3.0) / 12.0) * hd**2 * (A2 @ A1 - A1 @ A2)
        E = expm(Om)
        method = "magnus4"
    Phi = _ordered_product(E)
    wr, wi, *_, info = _GEEV(Phi, compute_vl=0, compute_vr=0)
    if info != 0 or not np.isfinite(wr).all():
        mu = np.linalg.eigvals(Phi)  # which raises what went wrong
    else:  # real where all are, as numpy.linalg.eigvals returns them
        mu = wr if not wi.any() else wr + 1j * wi
    size = np.abs(mu)
    mu = mu[(-size).argsort(kind="stable")]
    # Liouville's product of the multipliers themselves (what a selection would be judged by)
    with np.errstate(divide="ignore"):
        liouville = float(abs(np.add.reduce(np.log(size)) + st.damping_trace * period))
    spread = math.nan
    if uncertainty and method == "piecewise-exact":
        spread = _uncertainty(u, omega / q, tau_x, owner_x, left, st.at(slopes), E, Phi)
    return MonodromyResult(mu, Phi, tau_x * dt_dtau, owner_x, side_x, graze * dt_dtau, period,
                           liouville, method, int(E.shape[0]), spread)


def crossing_derivatives(A: np.ndarray, E: np.ndarray) -> np.ndarray:
    """dPhi/dt_j (J-1, n, n) of Phi = E[J-1] ... E[0] at each boundary j between interval j and
    j + 1 (stages A (J, n, n), exponentials E = expm(A_j dt_j)): L (A_j - A_(j+1)) R with R =
    E[j] ... E[0] and L = E[J-1] ... E[j+1] (module docstring)."""
    J, n = E.shape[0], E.shape[1]
    R = np.empty((J, n, n))
    R[0] = E[0]
    for j in range(1, J):
        R[j] = E[j] @ R[j - 1]
    L = np.empty((J, n, n))  # L[j] = E[J-1] ... E[j]
    L[J - 1] = E[J - 1]
    for j in range(J - 2, -1, -1):
        L[j] = L[j + 1] @ E[j]
    return L[1:] @ (A[:-1] - A[1:]) @ R[:-1]


def _uncertainty(u: np.ndarray, nu: float, tau_x: np.ndarray, owner: np.ndarray,
                 left: np.ndarray, A: np.ndarray, E: np.ndarray, Phi: np.ndarray) -> float:
    """sum_i |d|mu|/dt_i| dt_i over the crossings for the largest |mu| (module docstring); nu
    the series' base frequency (d tau / dt)."""
    if not tau_x.size:
        return 0.0  # the linear system's orbit: Phi is exact
    mu, W, V = eig(Phi, left=True, right=True)
    k = int(np.argmax(np.abs(mu)))
    w, v = W[:, k], V[:, k]
    overlap = np.vdot(w, v)
    if abs(overlap) <= _EPS * np.linalg.norm(w) * np.linalg.norm(v):
        return math.inf  # a defective largest multiplier: no first-order rate
    # each crossing's boundary among the kept intervals (coincident crossings share one)
    boundary = np.searchsorted(left, tau_x, side="right") - 1
    inner = boundary >= 1
    dPhi = crossing_derivatives(A, E)
    rate = np.einsum("i,jik,k->j", w.conj(), dPhi, v) / overlap
    d_abs = np.abs((np.conj(mu[k]) * rate).real) / abs(mu[k])  # d|mu|/dt per boundary
    H = (u.shape[1] - 1) // 2
    amp = fourier.amplitudes(u)
    tail = (H / 3.0) * amp[:, -2:].max(axis=1) if H > 1 else amp[:, -1]
    speed = np.abs(fourier.series_at(u[owner] @ fourier.derivative(H).T, tau_x)) * nu
    with np.errstate(divide="ignore"):
        dt = tail[owner] / speed
    return float(np.sum(d_abs[boundary[inner] - 1] * dt[inner]))


def solution_monodromy(solution, steps: int | None = None, uncertainty: bool = False
                       ) -> MonodromyResult:
    """:func:`orbit_monodromy` of an :class:`formulation.solution.HBMSolution`."""
    return orbit_monodromy(solution.model, solution.omega, solution.coefficients, solution.q,
                           steps, uncertainty)


__all__ = ["MonodromyResult", "OrbitMonodromy", "crossing_derivatives", "one_blas_thread",
           "orbit_monodromy", "series_roots", "solution_monodromy"]
