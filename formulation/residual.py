"""The harmonic-balance residual as CasADi Functions (Eqs. 11-17, AFT form).

Unknowns: per degree of freedom the coefficients [c0, c1, s1, ..., cH, sH] of the base frequency
w/q (q = 1 ordinary, q >= 2 sub-harmonic with period q 2 pi / w, the excitation then sits at
harmonic q), stacked degree of freedom after degree of freedom into ``a``. With A the (2H+1) x n
matrix whose columns are those blocks and nu = w/q,

    R(a, w, p) = nu^2 Xi^2 A M' + nu Xi A C' + A K' + Gamma^+ sum_e f_e(Gamma A w_e) K_e B_e' - Q

(Eq. 16 with the sign turned, R = 0 at a solution): Xi = d/dtau (Eq. 12b), Gamma and Gamma^+
the collocation and projection matrices (Eqs. 11, 13), f_e evaluated at the N samples (the
"alternating frequency/time" step of Eq. 14), Q the excitation coefficients (Eq. 13).

The expression is built once from MX symbols with dense matrix products, and CasADi's automatic
differentiation gives dR/da (Eq. 17, with Eq. 19's Gamma^+ diag(f') Gamma appearing
automatically), dR/dw and dR/dp. Functions are cached by what changes their structure.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np

from . import fourier
from .equations import Model, symbols
from .errors import InputError, check_int


@dataclass(frozen=True)
class HBSettings:
    """Discretisation of the harmonic balance.

    harmonics : H, the number of harmonics of the base frequency w/q (the paper's n_max).
    samples : N, time samples per base period for the AFT step; N >= 2H+1 is required and
        N >= 10 (2H+1) recommended for the nonsmooth clearance (the kink falls between samples).
    subharmonic : q, the period of the sought response in excitation periods.
    """

    harmonics: int = 12
    samples: int = 256
    subharmonic: int = 1

    def __post_init__(self) -> None:
        H = check_int("harmonics", self.harmonics, 1)
        N = check_int("samples", self.samples, 1)
        q = check_int("subharmonic", self.subharmonic, 1)
        if N < 2 * H + 1:
            raise InputError(f"samples must be >= 2*harmonics+1 = {2 * H + 1} for harmonics={H} "
                             f"(got {N}); >= {10 * (2 * H + 1)} is recommended")
        object.__setattr__(self, "harmonics", H)
        object.__setattr__(self, "samples", N)
        object.__setattr__(self, "subharmonic", q)

    @property
    def size(self) -> int:
        return fourier.size(self.harmonics)


class HarmonicBalance:
    """Residual Functions for one model structure and one :class:`HBSettings`.

    Functions (all inputs a, w, p):
      ``R``     -> R
      ``RJ``    -> R, dR/da, dR/dw         (Newton and continuation)
      ``RJp``   -> R, dR/da, dR/dw, dR/dp  (parameter sensitivities)
      ``scaled``-> R / s as a function of (a, [w; p; s; lam]) for CasADi's rootfinder, with
                   the harmonic excitation multiplied by lam (1 for the problem itself; the
                   solver's amplitude homotopy starts at lam = 0, the static equilibrium).
    """

    def __init__(self, model: Model, settings: HBSettings) -> None:
        H, N, q = settings.harmonics, settings.samples, settings.subharmonic
        for order in _orders(model):
            if order * q > H:
                raise InputError(f"harmonics must be >= {order * q} to hold excitation order "
                                 f"{order} with subharmonic={q} (got {H})")
        if N < 10 * (2 * H + 1):
            warnings.warn(f"samples={N} < 10*(2*harmonics+1) = {10 * (2 * H + 1)}: the AFT "
                          "evaluation of a nonsmooth clearance may be inaccurate", stacklevel=3)
        self.settings = settings
        self.ndof = model.ndof
        self.parameter_names = tuple(model.parameters())
        self.nvar = self.ndof * settings.size

        a = ca.MX.sym("a", self.nvar)
        w = ca.MX.sym("w")
        p, named = symbols(model)
        lam = ca.MX.sym("lam")
        R_lam = self._expression(model, named, a, w, lam)
        R = ca.substitute(R_lam, lam, 1.0)
        self.R = ca.Function("R", [a, w, p], [R], ["a", "w", "p"], ["R"])
        self.RJ = ca.Function("RJ", [a, w, p], [R, ca.jacobian(R, a), ca.jacobian(R, w)],
                              ["a", "w", "p"], ["R", "dR_da", "dR_dw"])
        self.RJp = ca.Function("RJp", [a, w, p],
                               [R, ca.jacobian(R, a), ca.jacobian(R, w), ca.jacobian(R, p)],
                               ["a", "w", "p"], ["R", "dR_da", "dR_dw", "dR_dp"])
        s = ca.MX.sym("s")
        wps = ca.vertcat(w, p, s, lam)
        self.scaled = ca.Function("R_scaled", [a, wps], [R_lam / s], ["a", "wps"], ["R"])
        self.load_scale = ca.Function("Q", [p], [ca.norm_inf(self._load(model, named))])

    def solver_parameters(self, omega: float, p: Sequence[float], lam: float = 1.0) -> np.ndarray:
        """The parameter vector [w; p; s; lam] of :attr:`scaled`."""
        p = np.asarray(p, dtype=float)
        return np.concatenate([[omega], p, [self.residual_scale(p), lam]])

    def _load(self, model: Model, p: dict, lam: ca.MX | float = 1.0) -> ca.MX:
        eq = model.equations(p)
        H, q, n = self.settings.harmonics, self.settings.subharmonic, self.ndof
        Q = {0: ca.reshape(eq.mean_load, 1, n)}
        for order, c, s in eq.harmonics:
            k = order * q
            Q[2 * k - 1] = lam * ca.reshape(c, 1, n)
            Q[2 * k] = lam * ca.reshape(s, 1, n)
        zero = ca.MX.zeros(1, n)
        return ca.vertcat(*[Q.get(i, zero) for i in range(self.settings.size)])

    def _expression(self, model: Model, p: dict, a: ca.MX, w: ca.MX, lam: ca.MX) -> ca.MX:
        eq = model.equations(p)
        H, N, q, n = (self.settings.harmonics, self.settings.samples, self.settings.subharmonic,
                      self.ndof)
        G, Gp = (ca.DM(m) for m in fourier.collocation(H, N))
        D = fourier.derivative(H)
        D1, D2 = ca.DM(D), ca.DM(D @ D)
        nu = w / q
        A = ca.reshape(a, self.settings.size, n)
        linear = nu**2 * ca.mtimes([D2, A, eq.M.T]) + nu * ca.mtimes([D1, A, eq.C.T]) \
            + ca.mtimes(A, eq.K.T)
        if eq.couplings:
            X = ca.mtimes(G, A)  # N x n time samples
            forces = 0
            for c in eq.couplings:
                u = ca.mtimes(X, _column(c.selector, n))
                f = c.clearance.force(u, c.alpha, c.b_plus, c.b_minus)
                forces = forces + ca.mtimes(f, c.stiffness * ca.reshape(_column(c.direction, n), 1, n))
            linear = linear + ca.mtimes(Gp, forces)
        return ca.vec(linear - self._load(model, p, lam))

    # -- numeric helpers ------------------------------------------------------------------------
    def parameter_vector(self, model: Model) -> np.ndarray:
        values = model.parameters()
        if tuple(values) != self.parameter_names:
            raise InputError("model parameters do not match this residual's structure")
        return np.array(list(values.values()), dtype=float)

    def residual_scale(self, p: Sequence[float]) -> float:
        """A force scale for relative tolerances: the largest excitation coefficient."""
        scale = float(self.load_scale(p))
        return scale if scale > 0 else 1.0

    def coefficients(self, a: np.ndarray) -> np.ndarray:
        """(ndof, 2H+1) view of the unknown vector."""
        return np.asarray(a, dtype=float).reshape(self.ndof, self.settings.size)


def _column(v, n: int):
    if isinstance(v, (ca.MX, ca.SX)):
        return ca.reshape(v, n, 1)
    return ca.DM(np.asarray(v, dtype=float).reshape(n, 1))


def _orders(model: Model) -> tuple[int, ...]:
    _, named = symbols(model)
    return tuple(order for order, _, _ in model.equations(named).harmonics)


_CACHE: dict[tuple, HarmonicBalance] = {}


def build_residual(model: Model, settings: HBSettings = HBSettings()) -> HarmonicBalance:
    """The residual Functions for ``model``, built once per structure and settings.

    The key holds the model's structure (element topology, law type, excitation orders), its
    parameter names and the settings; parameter values are inputs, so changing b or alpha
    reuses the same Functions.
    """
    key = (model.structure_key(), model.ndof, tuple(model.parameters()), settings)
    hb = _CACHE.get(key)
    if hb is None:
        hb = _CACHE[key] = HarmonicBalance(model, settings)
    return hb
