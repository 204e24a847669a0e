"""The harmonic-balance residual as CasADi Functions (Eqs. 11-17, AFT form).

Unknowns: per degree of freedom the coefficients [c0, c1, s1, ..., cH, sH] of the base frequency
w/q (q = 1 ordinary, q >= 2 sub-harmonic with period q 2 pi / w, the excitation then sits at
harmonic q), stacked degree of freedom after degree of freedom into ``a``. With A the (2H+1) x n
matrix whose columns are those blocks and nu = w/q,

    R(a, w, p) = nu^2 Xi^2 A M' + nu Xi A C' + A K' + Gamma^+ sum_e f_e(Gamma A w_e) K_e B_e' - Q

(Eq. 16 with the sign turned, R = 0 at a solution): Xi = d/dtau (Eq. 12b), Gamma and Gamma^+
the collocation and projection matrices (Eqs. 11, 13), f_e evaluated at the N samples (the
"alternating frequency/time" step of Eq. 14), Q the excitation coefficients (Eq. 13).

The expression is built once from MX symbols with dense matrix products. CasADi's automatic
differentiation gives the Jacobians: dR/da (Eq. 17) is assembled from the Kronecker structure of
the linear part and CasADi's derivative of each clearance's harmonic map (Eq. 19's
Gamma^+ diag(f') Gamma), dR/dw and dR/dp are CasADi's derivatives of the expression. Functions
are cached by what changes their structure.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import cached_property
from typing import Callable, Sequence

import casadi as ca
import numpy as np

from . import fourier
from .aft import harmonic_map
from .equations import Equations, Model, column, symbols
from .errors import InputError, check_int
from .cache import BoundedCache
from .resources import check_memory


@dataclass(frozen=True)
class HBSettings:
    """Discretisation of the harmonic balance.

    harmonics : H, the number of harmonics of the base frequency w/q (the paper's n_max).
    samples : N, time samples per base period for the AFT step; N >= 2H+1 is required and
        N >= 10 (2H+1) recommended for the nonsmooth clearance (the kink falls between samples).
    subharmonic : q, the period of the sought response in excitation periods.
    kink_correction : correct the AFT quadrature at every transition crossing of an exact
        clearance (:mod:`formulation.aft`); False gives the plain rectangle rule of Eq. (14).
    """

    harmonics: int = 12
    samples: int = 256
    subharmonic: int = 1
    kink_correction: bool = True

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
        if not isinstance(self.kink_correction, bool):
            raise InputError("kink_correction must be True or False "
                             f"(got {self.kink_correction!r})")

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
                   solver's amplitude homotopy starts at lam = 0, the static equilibrium);
                   ``scaled_jacobian`` -> (dR/da / s, R / s) of the same.
    """

    def __init__(self, model: Model, settings: HBSettings) -> None:
        H, N, q = settings.harmonics, settings.samples, settings.subharmonic
        p, named = symbols(model)
        eq = model.equations(named)
        for order, _, _ in eq.harmonics:
            if order * q > H:
                raise InputError(f"harmonics must be >= {order * q} to hold excitation order "
                                 f"{order} with subharmonic={q} (got {H})")
        if N < 10 * (2 * H + 1) and any(c.clearance.exact for c in eq.couplings):
            warnings.warn(f"samples={N} < 10*(2*harmonics+1) = {10 * (2 * H + 1)}: the AFT "
                          "evaluation of a nonsmooth clearance may be inaccurate", stacklevel=3)
        self.settings = settings
        self.ndof = model.ndof
        self.parameter_names = tuple(model.parameters())
        self.nvar = self.ndof * settings.size

        a = ca.MX.sym("a", self.nvar)
        w = ca.MX.sym("w")
        lam = ca.MX.sym("lam")
        R_lam, J_a, J_w = self._expression(eq, a, w, lam)
        # one graph for R and its Jacobians, evaluated at lam = 1 through a call, so that R and
        # dR/da share the clearances' harmonic maps instead of evaluating them twice
        full = ca.Function("RJ_lam", [a, w, p, lam], [R_lam, J_a, J_w])
        R, J_a1, J_w1 = full(a, w, p, 1.0)
        R_only = self._expression(eq, a, w, lam, jacobians=False)[0]
        self.R = ca.Function("R", [a, w, p], [ca.Function("R_lam", [a, w, p, lam], [R_only])(
            a, w, p, 1.0)], ["a", "w", "p"], ["R"])
        self.RJ = ca.Function("RJ", [a, w, p], [R, J_a1, J_w1], ["a", "w", "p"],
                              ["R", "dR_da", "dR_dw"])
        self._sensitivity_terms = (a, w, p, R, J_a1, J_w1)
        self._directions: BoundedCache[ca.Function] = BoundedCache(8)  # by dp
        self._equations = eq
        s = ca.MX.sym("s")
        wps = ca.vertcat(w, p, s, lam)
        scaled = R_lam / s
        self.scaled = ca.Function("R_scaled", [a, wps], [scaled], ["a", "wps"], ["R"])
        # For CasADi's rootfinder (option jacobian_function): the structured dR/da of
        # _expression instead of one AD direction per unknown through the dense AFT products.
        self.scaled_jacobian = ca.Function("jac_R_scaled", [a, wps], [J_a / s, scaled],
                                           ["a", "wps"], ["dR_da", "R"])
        self.load_scale = ca.Function("Q", [p], [ca.norm_inf(self._load(eq))])

    @cached_property
    def RJp(self) -> ca.Function:
        """(a, w, p) -> R, dR/da, dR/dw, dR/dp; built on first use (parameter sensitivities
        cost more to build than the rest and only optimisation needs them)."""
        a, w, p, R, J_a, J_w = self._sensitivity_terms
        return ca.Function("RJp", [a, w, p], [R, J_a, J_w, ca.jacobian(R, p)],
                           ["a", "w", "p"], ["R", "dR_da", "dR_dw", "dR_dp"])

    @cached_property
    def RJ_dense(self) -> ca.Function:
        """(a, w, p) -> [R, dR/da, dR/dw] as one dense (nvar, nvar + 2) matrix: the same graph
        as :attr:`RJ` with one output, for :func:`buffered` (the continuation's evaluations)."""
        a, w, p, R, J_a, J_w = self._sensitivity_terms
        return ca.Function("RJ_dense", [a, w, p], [ca.densify(ca.horzcat(R, J_a, J_w))],
                           ["a", "w", "p"], ["RJ"])

    def RJ_direction_dense(self, dp: Sequence[float]) -> ca.Function:
        """(a, w, p) -> [R, dR/da, dR/dw, dR/dp dp] as one dense (nvar, nvar + 3) matrix, for
        :func:`buffered`: the Jacobian along one fixed direction dp of the parameters (a curve
        in a model parameter, a locus in (w, mu)), one forward derivative instead of the whole
        dR/dp of :attr:`RJp`. Built once per direction (a few are kept).

        dp is a constant of the Function, with its zeros structural, so that CasADi drops
        every path that does not depend on the parameters it moves: along a load amplitude
        the last column costs nothing, where a symbolic direction costs a forward sweep
        through every clearance (0.23 against 0.39 ms per call at H = 12, N = 256, Case 2,
        measured). The forward derivative is taken through the Jacobian-free graph of R:
        through the shared graph it would also differentiate dR/da's kink terms, whose outputs
        it then drops (0.41 against 0.88 ms for a clearance parameter, measured)."""
        dp = np.asarray(dp, dtype=float).ravel()

        def build() -> ca.Function:
            a, w, p, R, J_a, J_w = self._sensitivity_terms
            R_only = self._expression(self._equations, a, w, 1.0, jacobians=False)[0]
            R_dp = ca.jtimes(R_only, p, ca.sparsify(ca.DM(dp)))
            return ca.Function("RJ_direction_dense", [a, w, p],
                               [ca.densify(ca.horzcat(R, J_a, J_w, R_dp))], ["a", "w", "p"],
                               ["RJ"])

        return self._directions.get(dp.tobytes(), build)

    @cached_property
    def hill(self) -> ca.Function:
        """(a, w, p) -> Delta0, Delta1, Delta2: the Hill matrices of Eqs. (25)-(27), built on
        first use by symbolic linearisation.

        The variational equation about a solution, M y'' + C y' + K_t(t) y = 0, is solved by
        y = e^(lambda t) sum_k (c_k cos k nu t + s_k sin k nu t); d/dt then acts on the
        coefficients as nu Xi + lambda I. Its residual is the harmonic-balance residual with nu Xi
        replaced by nu Xi + lambda I, linearised in the coefficients. That Jacobian is a quadratic
        polynomial in lambda, lambda^2 Delta2 + lambda Delta1 + Delta0, and CasADi gives its
        coefficients as derivatives in lambda at lambda = 0. Delta0 is dR/da of the residual itself
        (Eq. 17); the clearance's tangent stiffness enters only there.
        """
        a, w, p, _, J_a, _ = self._sensitivity_terms
        eq = self._equations
        H, q, n = self.settings.harmonics, self.settings.subharmonic, self.ndof
        size = self.settings.size
        lam = ca.MX.sym("lam")
        nu = w / q
        Dl = nu * ca.DM(fourier.derivative(H)) + lam * ca.DM.eye(size)
        A = ca.reshape(a, size, n)
        shifted = ca.vec(ca.mtimes([Dl, Dl, A, eq.M.T]) + ca.mtimes([Dl, A, eq.C.T]))
        J_shift = ca.jacobian(shifted, a)
        d1 = ca.jacobian(ca.vec(J_shift), lam)
        d2 = ca.jacobian(d1, lam)
        at0 = ca.Function("hill_lam", [a, w, p, lam], [ca.reshape(d1, self.nvar, self.nvar),
                                                       0.5 * ca.reshape(d2, self.nvar, self.nvar)])
        D1, D2 = at0(a, w, p, 0.0)
        # Delta1 and Delta2 come from the linear part alone and do not depend on a
        L1, L2 = at0(ca.DM.zeros(self.nvar), w, p, 0.0)
        self._hill_linear = ca.Function("hill_linear", [w, p], [ca.densify(L1), ca.densify(L2)],
                                        ["w", "p"], ["Delta1", "Delta2"])
        return ca.Function("hill", [a, w, p], [J_a, D1, D2], ["a", "w", "p"],
                           ["Delta0", "Delta1", "Delta2"])

    @property
    def hill_linear(self) -> ca.Function:
        """(w, p) -> Delta1, Delta2 of :attr:`hill`, for callers that already hold
        Delta0 = dR/da (the continuation's last corrector step)."""
        self.hill  # noqa: B018 - builds both
        return self._hill_linear

    def solver_parameters(self, omega: float, p: Sequence[float], lam: float = 1.0) -> np.ndarray:
        """The parameter vector [w; p; s; lam] of :attr:`scaled`."""
        p = np.asarray(p, dtype=float)
        return np.concatenate([[omega], p, [self.residual_scale(p), lam]])

    def _load(self, eq: Equations, lam: ca.MX | float = 1.0) -> ca.MX:
        """Q of Eq. (13): the excitation's coefficients, harmonic order j at index j q."""
        q, n = self.settings.subharmonic, self.ndof
        Q = {0: ca.reshape(eq.mean_load, 1, n)}
        for order, c, s in eq.harmonics:
            k = order * q
            Q[2 * k - 1] = lam * ca.reshape(c, 1, n)
            Q[2 * k] = lam * ca.reshape(s, 1, n)
        zero = ca.MX.zeros(1, n)
        return ca.vertcat(*[Q.get(i, zero) for i in range(self.settings.size)])

    def _expression(self, eq: Equations, a: ca.MX, w: ca.MX, lam: ca.MX,
                    jacobians: bool = True) -> tuple[ca.MX, ca.MX | None, ca.MX | None]:
        """(R, dR/da, dR/dw). With A = reshape(a) and vec(X A Y') = (Y kron X) vec(A):

            dR/da = nu^2 M kron Xi^2 + nu C kron Xi + K kron I
                    + sum_e (K_e B_e w_e') kron dg_e/du_e,

        g_e(u_e) = Gamma^+ f_e(Gamma u_e) the clearance's harmonic map of its own coefficient
        vector u_e = A w_e (Eqs. 14, 19), differentiated by CasADi: one derivative per harmonic
        of each clearance rather than one per unknown of the whole chain. Only the linear part
        depends on w, so dR/dw is CasADi's derivative of that part.
        """
        H, N, q, n = (self.settings.harmonics, self.settings.samples, self.settings.subharmonic,
                      self.ndof)
        size = self.settings.size
        D = fourier.derivative(H)
        D1, D2 = ca.DM(D), ca.DM(D @ D)
        nu = w / q
        A = ca.reshape(a, size, n)
        linear = nu**2 * ca.mtimes([D2, A, eq.M.T]) + nu * ca.mtimes([D1, A, eq.C.T]) \
            + ca.mtimes(A, eq.K.T)
        R = linear
        J = nu**2 * ca.kron(eq.M, D2) + nu * ca.kron(eq.C, D1) + ca.kron(eq.K, ca.DM.eye(size))
        for c in eq.couplings:
            sel = column(c.selector, n)
            coupling = c.stiffness * column(c.direction, n)
            out = harmonic_map(c.clearance, H, N, jacobians, self.settings.kink_correction).call(
                [ca.mtimes(A, sel), c.alpha, c.b_plus, c.b_minus])
            R = R + ca.mtimes(out[0], ca.reshape(coupling, 1, n))
            if jacobians:
                J = J + ca.kron(ca.mtimes(coupling, sel.T), out[1])
        R = ca.vec(R - self._load(eq, lam))
        if not jacobians:
            return R, None, None
        return R, J, ca.jacobian(ca.vec(linear), w)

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


def buffered(f: ca.Function) -> Callable[..., np.ndarray]:
    """f's numeric evaluation through CasADi's function buffer, for a Function with one dense
    output evaluated many times: inputs and output live in numpy arrays bound to f once, so no
    DM is built or converted per call (that was a third of an evaluation's time for the
    residual and its Jacobian at H = 12, N = 256, measured). The result is a view of the
    buffer, overwritten by the next call: copy it (or compute from it) before calling again.
    One per caller (a buffer is not to be shared between threads)."""
    buf, trigger = f.buffer()
    args = [np.zeros(f.numel_in(i)) for i in range(f.n_in())]
    out = np.zeros((f.size2_out(0), f.size1_out(0)))  # CasADi stores column by column
    for i, x in enumerate(args):
        buf.set_arg(i, memoryview(x))
    buf.set_res(0, memoryview(out))

    def evaluate(*values) -> np.ndarray:
        for x, v in zip(args, values):
            x[:] = v
        trigger()
        return out.T
    evaluate.buffers = (buf, args, out)  # kept alive with the closure
    return evaluate


#: residuals kept per process (formulation.cache)
_CACHE: "BoundedCache[HarmonicBalance]" = BoundedCache(16)


def residual_key(model: Model, settings: HBSettings) -> tuple:
    """What identifies a residual's Functions: the model's structure, its parameter names and
    the settings (parameter values are inputs)."""
    return (model.structure_key(), model.ndof, tuple(model.parameters()), settings)


def build_residual(model: Model, settings: HBSettings = HBSettings()) -> HarmonicBalance:
    """The residual Functions for ``model``, built once per structure and settings.

    The key holds the model's structure (element topology, law type, excitation orders), its
    parameter names and the settings; parameter values are inputs, so changing b or alpha
    reuses the same Functions.
    """
    key = residual_key(model, settings)

    def build() -> HarmonicBalance:
        check_memory(settings.harmonics, settings.samples)
        hb = HarmonicBalance(model, settings)
        hb.key = key
        return hb

    return _CACHE.get(key, build)
