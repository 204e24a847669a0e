"""Minimally augmented defining systems of bifurcations of the harmonic-balance residual, for
continuing a fold or a period doubling in two parameters: the excitation frequency w and one
model parameter mu.

Each system is a map G(y) = 0 of n equations in n + 1 unknowns y = [a, w, mu] (a the
harmonic-balance coefficients, nvar of them), whose solution curve is the locus of the
bifurcation in the (w, mu) plane; a pseudo-arclength engine follows it with :meth:`evaluate`
(G and its exact Jacobian dG/dy, n x (n + 1)) and calls :meth:`refresh` after each accepted
point. The equations are

    R(a, w, p(mu)) / s = 0          (the harmonic balance, Eq. 16; s a fixed force scale)
    g(a, w, mu) = 0                 (a matrix A(a, w, mu) is singular)

with g the bordered test function of :mod:`continuation.bordered` (Govaerts 2000, Ch. 4): for
borders b, c, [[A, b], [c', 0]] [v; g] = [0; 1]; g = 0 exactly where A is singular, and its
derivative along every unknown z is g_z = -w' A_z v, w the adjoint solution. The second parameter
enters affinely, p(mu) = p_base + (mu - mu_base) dp.

- :class:`FoldSystem`: A = dR/da / s, the Jacobian of Eq. (17) (with the kink-corrected AFT map
  of :mod:`formulation.aft`). Singular at a turning point of the frequency response: a real
  Floquet multiplier +1, Hill's Delta0 (Eq. 27 at lambda = 0) singular.
- :class:`PeriodDoublingSystem`: a period-q branch written in harmonics of w/(2q) (2H harmonics,
  2N samples, :func:`clearance_hbm.frf.embed`) is an exact solution of the period-2q residual,
  whose Jacobian at the embedded point is block diagonal between the even harmonics (the
  period-q Jacobian itself) and the odd harmonics of w/(2q) (the samples of the doubled period
  repeat the original ones, so the tangent stiffness has period T_q, and a T_q-periodic function
  times an odd harmonic has odd harmonics only). A = the odd block / s: it is singular where a
  perturbation of period 2 T_q that changes sign over T_q, e^(i nu t/2) p(t), solves the
  variational equation (Eq. 26): a Floquet multiplier -1.
- :class:`NeimarkSackerSystem` (multi-DOF): A = P(i theta) / s, Hill's pencil of Eq. (27),
  P(lambda) = Delta0 + lambda Delta1 + lambda^2 Delta2, singular for a Floquet exponent
  lambda = i theta on the imaginary axis (a complex pair of multipliers on the unit circle),
  with a complex bordering; theta is an extra unknown and g gives two real equations.

Exact Jacobians. The rows of R come from the residual's own Function (R, dR/da, dR/dw and
dR/dp dp, CasADi's forward derivative along dp, in one call). The row of g needs the
second-derivative term w' (dA/dz) v for every unknown z: for the fold and the period doubling
it is one CasADi forward derivative of the residual's Jacobian along v, contracted with w (the
symmetry of second derivatives, :func:`_second_function`), and two scalar forward derivatives
along w and dp; for Neimark-Sacker CasADi's derivative of [Re, Im] of the complex form. For
the exact clearance, A contains the hand-written derivative of the
kink-corrected AFT map (:func:`formulation.aft.harmonic_map`); CasADi differentiates that
expression as written, so the result is the exact derivative of the A that the residual uses --
where it is defined. A is continuous, but its derivative jumps where a transition crossing
passes a time sample, or a sample passes a transition (the tangent-stiffness slope of Eq. (20)
is piecewise constant in a; the kink correction's terms carry the crossings' motion between
samples). So dG/dy is exact piecewise, with jumps on a set of measure zero in y; Newton and
pseudo-arclength steps that straddle one behave like a semismooth Newton method. The
uncorrected rule (kink_correction=False) has a second derivative that is zero in a almost
everywhere: its fold system is well defined but has the wrong Jacobian row in a, and is not
recommended.

Functions are built once per structure (kind, settings, model structure_key, parameter names),
not per model instance, and reused for every parameter value.

References: Kim, Rook & Singh, J. Sound Vib. 281 (2005) 965-993 (Eq. 16 residual, Eq. 17
Jacobian, Eqs. 25-27 Hill's method); W. Govaerts, Numerical Methods for Bifurcations of
Dynamical Equilibria, SIAM 2000; Yu. A. Kuznetsov, Elements of Applied Bifurcation Theory,
Springer 2004, Ch. 10.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import casadi as ca
import numpy as np

from continuation.bordered import BorderedSolution, Borders
from continuation.floquet import FloquetResult, floquet
from continuation.newton import newton
from formulation import fourier
from formulation.cache import BoundedCache
from formulation.equations import Model, numeric_equations
from formulation.errors import InputError
from formulation.residual import HBSettings, buffered, build_residual


# -- CasADi Functions, one set per structure --------------------------------------------------
#: sets kept per process (formulation.cache): a set is per structure and parameter direction,
#: so a sweep over directions must not grow it
_FUNCTIONS: "BoundedCache[dict[str, ca.Function]]" = BoundedCache(16)


def _key(kind: str, model: Model, *settings: HBSettings) -> tuple:
    """What the built Functions depend on: the residual's structure (as build_residual keys
    it) and the kind of system; never the model instance or its parameter values."""
    return (kind, model.structure_key(), model.ndof, tuple(model.parameters())) + settings


def _second_function(x: ca.MX, w: ca.MX, p: ca.MX, J: ca.MX, dp: np.ndarray,
                     name: str) -> ca.Function:
    """(x, w, p, u, v) -> [d_x; d_w; d_mu], one dense column: the derivatives of the bilinear
    form u' J(x, w, p) v in x (a vector), in w, and in p along the fixed direction ``dp``, for
    J = dR/dx the Jacobian of a residual R(x, w, p).

    Forward mode, by the symmetry of second derivatives: d/dx_k (u' J v) = sum_ij u_i
    d2R_i/dx_j dx_k v_j = [d/de J(x + e v)]' u, one forward derivative of J along v, where the
    gradient of the form is a reverse sweep through J's graph (measured at H = 12, N = 256,
    Case 2: 0.31 ms along a load amplitude and 0.62 ms along alpha, against 1.45 ms for the
    reverse sweep; the kink terms of formulation.aft make J's graph long). The
    symmetry holds because J is the exact derivative of R (the hand-written kink-correction
    Jacobian included; tests compare it with differences of J). ``dp`` is a constant of the
    Function: CasADi then drops every path that does not depend on that parameter (a load
    amplitude leaves J alone, and its term is structurally zero)."""
    u = ca.MX.sym("u", J.shape[0])
    v = ca.MX.sym("v", J.shape[1])
    phi = ca.dot(u, ca.mtimes(J, v))
    d_x = ca.jtimes(ca.mtimes(J.T, u), x, v)
    d_w = ca.jtimes(phi, w, ca.DM(1.0))
    d_mu = ca.jtimes(phi, p, ca.sparsify(ca.DM(np.asarray(dp, dtype=float))))
    return ca.Function(name, [x, w, p, u, v], [ca.densify(ca.vertcat(d_x, d_w, d_mu))],
                       ["x", "w", "p", "u", "v"], ["d_x_w_mu"])


def fold_functions(model: Model, settings: HBSettings, dp: Sequence[float]
                   ) -> dict[str, ca.Function]:
    """Functions of :class:`FoldSystem` (cached per structure and direction dp): ``second``,
    (a, w, p, u, v) -> the derivatives of u' dR/da v in a, w and along dp (unscaled), one
    column (:func:`_second_function`)."""
    dp = np.asarray(dp, dtype=float)
    key = _key("fold", model, settings) + (dp.tobytes(),)

    def build() -> dict[str, ca.Function]:
        hb = build_residual(model, settings)
        a, w, p, _, _, _ = hb._sensitivity_terms
        # a fresh expression of dR/da (not the lam-call in hb.RJ): the same graph, one level
        # of Function calls less to differentiate through
        J_a = hb._expression(hb._equations, a, w, 1.0)[1]
        return {"second": _second_function(a, w, p, J_a, dp, "fold_second")}

    return _FUNCTIONS.get(key, build)


def doubled_settings(settings: HBSettings) -> HBSettings:
    """The period-2q discretisation that holds a period-q solution exactly: 2H harmonics of
    w/(2q) and 2N samples per doubled period (as frf.py's branch switching uses)."""
    return replace(settings, harmonics=2 * settings.harmonics, samples=2 * settings.samples,
                   subharmonic=2 * settings.subharmonic)


def embedding_matrix(ndof: int, harmonics: int) -> np.ndarray:
    """E (ndof (4H+1) x ndof (2H+1)): the coefficients of base frequency nu re-written in
    harmonics of nu/2 (harmonic k -> 2k), the matrix of :func:`clearance_hbm.frf.embed`."""
    size, size2 = fourier.size(harmonics), fourier.size(2 * harmonics)
    E = np.zeros((ndof * size2, ndof * size))
    for d in range(ndof):
        E[d * size2, d * size] = 1.0
        for k in range(1, harmonics + 1):
            E[d * size2 + 4 * k - 1, d * size + 2 * k - 1] = 1.0
            E[d * size2 + 4 * k, d * size + 2 * k] = 1.0
    return E


def odd_indices(ndof: int, harmonics2: int) -> np.ndarray:
    """Indices of the odd-harmonic coefficients (c_k, s_k, k odd) in a coefficient vector of
    ``harmonics2`` harmonics per degree of freedom (the doubled discretisation)."""
    size2 = fourier.size(harmonics2)
    k = np.arange(1, harmonics2 + 1, 2)
    per_dof = np.sort(np.concatenate([2 * k - 1, 2 * k]))
    return np.concatenate([d * size2 + per_dof for d in range(ndof)])


def even_indices(ndof: int, harmonics2: int) -> np.ndarray:
    """The complement of :func:`odd_indices`: c0 and the even harmonics (the embedded ones)."""
    mask = np.ones(ndof * fourier.size(harmonics2), dtype=bool)
    mask[odd_indices(ndof, harmonics2)] = False
    return np.flatnonzero(mask)


def period_doubling_functions(model: Model, settings: HBSettings, dp: Sequence[float]
                              ) -> dict[str, ca.Function]:
    """Functions of :class:`PeriodDoublingSystem` (cached per structure and direction dp):
    ``odd`` (a, w, p) -> the odd block of dR2/da2 at (E a, w, p), unscaled, of the period-q
    coefficients a; ``second`` (x2, w, p, u2, v2) -> the derivatives of u2' dR2/dx2 v2 in the
    doubled coefficients x2, in w and along dp (:func:`_second_function`): with u2, v2 the odd
    vectors u, v put in their places and x2 = E a, the derivative in a of u' odd(a) v is
    E' d_x2."""
    st2 = doubled_settings(settings)
    dp = np.asarray(dp, dtype=float)
    key = _key("period_doubling", model, settings, st2) + (dp.tobytes(),)

    def build() -> dict[str, ca.Function]:
        hb, hb2 = build_residual(model, settings), build_residual(model, st2)
        _, w, p, _, _, _ = hb2._sensitivity_terms  # p of hb2's equations
        a = ca.MX.sym("a", hb.nvar)
        E = ca.sparsify(ca.DM(embedding_matrix(model.ndof, settings.harmonics)))
        J2 = hb2._expression(hb2._equations, ca.mtimes(E, a), w, 1.0)[1]
        odd = [int(i) for i in odd_indices(model.ndof, st2.harmonics)]
        x2 = ca.MX.sym("x2", hb2.nvar)
        J2x = hb2._expression(hb2._equations, x2, w, 1.0)[1]
        return {
            "odd": ca.Function("pd_odd_block", [a, w, p], [ca.densify(J2[odd, odd])],
                               ["a", "w", "p"], ["A"]),
            "second": _second_function(x2, w, p, J2x, dp, "pd_second"),
        }

    return _FUNCTIONS.get(key, build)


def hill_pencil_functions(model: Model, settings: HBSettings, dp: Sequence[float]
                          ) -> dict[str, ca.Function]:
    """Functions of :class:`NeimarkSackerSystem` (cached per structure and direction dp):
    ``hill`` (a, w, p) -> Delta0, Delta1, Delta2 (Eq. 27), and ``second`` (a, w, p, theta, U,
    V) -> the derivatives of [Re, Im] of w^H P(i theta) v for U = [Re w, Im w], V = [Re v,
    Im v] in a, in w and along dp: one dense (nvar + 2) x 2 matrix, a column each for Re and
    Im.

    Delta1 = 2 nu M kron Xi + C kron I and Delta2 = M kron I are written out here (the
    lambda- and lambda^2-coefficients of the residual with nu Xi replaced by nu Xi + lambda I,
    as in HarmonicBalance.hill, which the tests compare them with), so that their derivatives
    in w and p are plain products instead of derivatives of derivatives. Only Delta0 = dR/da
    depends on a: its part is two forward derivatives of Delta0, along Re v and Im v,
    contracted with Re w and Im w (the symmetry of second derivatives, as in
    :func:`_second_function`)."""
    dp = np.asarray(dp, dtype=float)
    key = _key("neimark_sacker", model, settings) + (dp.tobytes(),)

    def build() -> dict[str, ca.Function]:
        hb = build_residual(model, settings)
        a, w, p, _, _, _ = hb._sensitivity_terms
        eq = hb._equations
        H, q = settings.harmonics, settings.subharmonic
        nu = w / q
        I = ca.DM.eye(settings.size)
        D0 = hb._expression(eq, a, w, 1.0)[1]
        D1 = 2.0 * nu * ca.kron(eq.M, ca.DM(fourier.derivative(H))) + ca.kron(eq.C, I)
        D2 = ca.kron(eq.M, I)
        theta = ca.MX.sym("theta")
        n = hb.nvar
        U, V = ca.MX.sym("U", n, 2), ca.MX.sym("V", n, 2)
        Q = D0 - theta**2 * D2      # real part of P(i theta)
        T = theta * D1              # imaginary part
        wr, wi, vr, vi = U[:, 0], U[:, 1], V[:, 0], V[:, 1]

        def form(x: ca.MX, Mx: ca.MX, y: ca.MX) -> ca.MX:
            return ca.dot(x, ca.mtimes(Mx, y))

        # w^H (Q + i T) v with w = wr + i wi, v = vr + i vi
        re = form(wr, Q, vr) + form(wi, Q, vi) - form(wr, T, vi) + form(wi, T, vr)
        im = form(wr, Q, vi) - form(wi, Q, vr) + form(wr, T, vr) + form(wi, T, vi)
        phi = ca.horzcat(re, im)
        # d/da of x' D0 y = [d/de D0(a + e y)]' x
        Dr, Di = (ca.reshape(ca.jtimes(ca.vec(D0), a, y), n, n) for y in (vr, vi))
        d_re = ca.mtimes(Dr.T, wr) + ca.mtimes(Di.T, wi)
        d_im = ca.mtimes(Di.T, wr) - ca.mtimes(Dr.T, wi)
        d_w = ca.jtimes(phi, w, ca.DM(1.0))
        d_mu = ca.jtimes(phi, p, ca.sparsify(ca.DM(dp)))
        second = ca.densify(ca.vertcat(ca.horzcat(d_re, d_im), d_w, d_mu))
        return {
            "hill": ca.Function("hill_pencil", [a, w, p], [D0, ca.densify(D1), ca.densify(D2)],
                                ["a", "w", "p"], ["Delta0", "Delta1", "Delta2"]),
            "linear": ca.Function("hill_pencil_linear", [w, p], [ca.densify(D1), ca.densify(D2)],
                                  ["w", "p"], ["Delta1", "Delta2"]),
            "second": ca.Function("ns_second", [a, w, p, theta, U, V], [second],
                                  ["a", "w", "p", "theta", "U", "V"], ["d_a_w_mu"]),
        }

    return _FUNCTIONS.get(key, build)


# -- the systems -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Critical:
    """What is critical at a point of a bifurcation system: the bordered test function ``g``,
    the right null-vector approximation ``vector`` (unit 2-norm; for the period doubling in the
    odd harmonics of w/(2q), for Neimark-Sacker complex), and, if computed, the critical
    Floquet multiplier(s) from Hill's method at the period-q solution and all of them."""

    g: float | complex
    vector: np.ndarray
    multiplier: complex | None = None
    multipliers: np.ndarray | None = None


@dataclass(frozen=True)
class NewtonResult:
    """Result of :meth:`BifurcationSystem.solve`: the point, Newton steps, max |G|."""

    y: np.ndarray
    iterations: int
    residual: float
    converged: bool


class BifurcationSystem:
    """Common part: unknowns y = [a (nvar), w, mu] (+ extra unknowns of a subclass), equations
    [R / s; test function(s)], R the harmonic-balance residual at p(mu) = p_base +
    (mu - mu_base) dp with the residual scale s fixed at p_base.

    Parameters
    ----------
    model, settings : the model (its parameter values are p_base) and the discretisation.
    parameter : name of the model parameter that is mu (dp its unit vector, mu_base its value),
        or None with ``dp`` (and ``mu_base``, default 0) for any affine direction.
    """

    kind = ""
    #: number of unknowns after a, w, mu and of test-function equations
    extra_unknowns = 0
    test_equations = 1

    def __init__(self, model: Model, settings: HBSettings = HBSettings(),
                 parameter: str | None = None, dp: Sequence[float] | None = None,
                 mu_base: float | None = None) -> None:
        self.model, self.settings = model, settings
        self.hb = hb = build_residual(model, settings)
        self.nvar = hb.nvar
        self.p_base = hb.parameter_vector(model)
        names = hb.parameter_names
        if (parameter is None) == (dp is None):
            raise InputError("give either parameter (a name among "
                             f"{', '.join(names)}) or dp (a direction in parameter space)")
        if parameter is not None:
            if parameter not in names:
                raise InputError(f"parameter must be one of {', '.join(names)} "
                                 f"(got {parameter!r})")
            dp_vec = np.zeros(len(names))
            dp_vec[names.index(parameter)] = 1.0
            base = float(self.p_base[names.index(parameter)]) if mu_base is None \
                else float(mu_base)
            if mu_base is not None and base != float(self.p_base[names.index(parameter)]):
                raise InputError("mu_base must be the model's own value of the parameter")
        else:
            dp_vec = np.asarray(dp, dtype=float).ravel()
            if dp_vec.shape != (len(names),) or not np.all(np.isfinite(dp_vec)):
                raise InputError(f"dp must be {len(names)} finite numbers (the parameters "
                                 f"{', '.join(names)})")
            base = 0.0 if mu_base is None else float(mu_base)
        self.parameter, self.dp, self.mu_base = parameter, dp_vec, base
        # fixed once, from p_base, so that G does not change its scale along the curve
        self.s = hb.residual_scale(self.p_base)
        eq = numeric_equations(model)
        self._damping_trace = float(np.trace(np.linalg.solve(eq.M, eq.C)))
        self.borders: Borders | None = None
        #: s_min / s_max of A where start() took the borders (how singular A was there)
        self.start_singularity = float("nan")
        self._last: tuple[bytes, BorderedSolution] | None = None
        self.evaluations = 0
        self._rows = buffered(hb.RJ_direction_dense(dp_vec))

    # -- sizes and parameters ----------------------------------------------------------------
    @property
    def size(self) -> int:
        """n, the number of equations (y has n + 1 entries)."""
        return self.nvar + self.test_equations

    def p(self, mu: float) -> np.ndarray:
        return self.p_base + (float(mu) - self.mu_base) * self.dp

    def model_at(self, mu: float) -> Model:
        """The model with p(mu) (only for a named parameter)."""
        if self.parameter is None:
            raise InputError("model_at needs a named parameter")
        return self.model.with_parameters(**{self.parameter: float(mu)})

    def split(self, y: np.ndarray) -> tuple[np.ndarray, float, float]:
        y = np.asarray(y, dtype=float)
        if y.shape != (self.size + 1,):
            raise InputError(f"y must have {self.size + 1} entries (got {y.shape})")
        return y[:self.nvar], float(y[self.nvar]), float(y[self.nvar + 1])

    # -- to be provided by subclasses ----------------------------------------------------------
    def matrix(self, y: np.ndarray) -> np.ndarray:
        """A at y (scaled by 1/s), the matrix that is singular on the bifurcation."""
        raise NotImplementedError

    def _borders_solution(self, y: np.ndarray, A: np.ndarray | None = None
                          ) -> BorderedSolution:
        if self.borders is None:
            raise InputError("no borders yet: call start(a, w, mu) at a located point first")
        sol = self.borders.solve(self.matrix(y) if A is None else A)
        self._last = (np.asarray(y, float).tobytes(), sol)
        return sol

    # -- common API ---------------------------------------------------------------------------
    def evaluate(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """G(y) (n) and its exact Jacobian dG/dy (n x (n + 1))."""
        raise NotImplementedError

    def _residual_rows(self, a: np.ndarray, w: float, p: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """R / s, its Jacobian rows [dR/da, dR/dw, dR/dp dp] / s, and dR/da (unscaled)."""
        out = self._rows(a, w, p)  # [R, dR/da, dR/dw, dR/dp dp], a buffer
        J = np.zeros((self.nvar, self.size + 1))  # R does not depend on the extra unknowns
        J[:, :self.nvar + 2] = out[:, 1:] / self.s
        return out[:, 0] / self.s, J, out[:, 1:self.nvar + 1].copy()

    def start(self, a: np.ndarray, w: float, mu: float | None = None) -> np.ndarray:
        """y0 = [a, w, mu] at a located special point (mu defaults to mu_base), and initial
        borders from the SVD of A there (b, c = the left and right singular vectors of its
        smallest singular value; Borders.from_svd)."""
        mu = self.mu_base if mu is None else float(mu)
        y0 = np.concatenate([np.asarray(a, float).ravel(), [float(w), mu]])
        self.split(y0)
        self.borders, self.start_singularity = Borders.from_svd(self.matrix(y0))
        self._last = None
        return y0

    def refresh(self, y: np.ndarray) -> None:
        """Borders from the normalised null vectors v, w at y (an accepted point)."""
        y = np.asarray(y, dtype=float)
        if self._last is not None and self._last[0] == y.tobytes():
            sol = self._last[1]
        else:
            sol = self._borders_solution(y)
        self.borders.refresh(sol)
        self._last = None

    def critical(self, y: np.ndarray, multipliers: bool = True) -> Critical:
        """g, the null vector and (``multipliers``) Hill's Floquet multipliers at y."""
        sol = self._borders_solution(np.asarray(y, float))
        vec = sol.v / np.linalg.norm(sol.v)
        if not multipliers:
            return Critical(sol.g, vec)
        f = self.floquet(y)
        return Critical(sol.g, vec, self._critical_multiplier(f), f.multipliers)

    def floquet(self, y: np.ndarray) -> FloquetResult:
        """Floquet multipliers (Hill's method, Eq. 27) of the period-q solution at y."""
        a, w, mu = self.split(y)
        D0, D1, D2 = (m.full() for m in self.hb.hill(a, w, self.p(mu)))
        return floquet(D0, D1, D2, self.model.ndof, self.settings.harmonics,
                       w / self.settings.subharmonic, self._damping_trace)

    def _critical_multiplier(self, f: FloquetResult) -> complex:
        raise NotImplementedError

    def scale(self, y: np.ndarray) -> np.ndarray:
        """Suggested scales of the unknowns for a continuation in scaled variables: per degree
        of freedom the largest coefficient (not below 1e-3 of the largest clearance or of the
        largest coefficient, as frf.py scales its curves), w_r for w, max(|mu|, 1e-3) for mu,
        w_r for theta (an angular frequency)."""
        a, w, mu = self.split(y)
        eq = numeric_equations(self.model)
        b = max([c.clearance.gap_scale for c in eq.couplings] + [0.0]) or 1.0
        size = np.abs(self.hb.coefficients(a)).max(axis=1)
        xs = np.maximum(size, max(1e-3 * b, 1e-3 * float(size.max())))
        wr = self.model.reference_frequency()
        extra = np.full(self.extra_unknowns, wr)
        return np.concatenate([np.repeat(xs, self.settings.size), [wr, max(abs(mu), 1e-3)],
                               extra])

    def solve(self, y0: np.ndarray, fix_mu: bool = True, tol: float = 1e-11,
              max_iter: int = 25) -> NewtonResult:
        """Newton on G = 0 with mu fixed (the mu column dropped: a square system in a, w and
        the extra unknowns), borders fixed during the iteration and refreshed at the end.
        ``fix_mu=False`` is not a square system and is refused (use a continuation)."""
        if not fix_mu:
            raise InputError("solve() fixes mu; a free mu needs a continuation")
        y = np.array(y0, dtype=float)
        keep = np.r_[0:self.nvar + 1, self.nvar + 2:self.size + 1]

        def fixed(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            z = y.copy()
            z[keep] = x
            G, J = self.evaluate(z)
            return G, J[:, keep]

        try:  # the package's one Newton loop
            it = newton(fixed, y[keep], tol, max_iter)
        except np.linalg.LinAlgError:  # the bordered matrix is singular: borders lost
            return NewtonResult(y, 0, float("inf"), False)
        y[keep] = it.x
        if it.converged:
            self.refresh(y)
        return NewtonResult(y, it.iterations, it.norm, it.converged)


class FoldSystem(BifurcationSystem):
    """A fold (turning point in w) of the frequency response: dR/da singular.

    Unknowns y = [a, w, mu]; equations G = [R / s; g] with g the bordered test function of
    A = dR/da / s (Eq. 17). Exact Jacobian

        dG/dy = [[R_a, R_w, R_p dp] / s;  -w' (d(R_a v)/d(a, w, mu)) / s],

    the second-derivative row from CasADi's reverse mode through the MX expression of R_a
    (module docstring)."""

    kind = "fold"

    def __init__(self, model: Model, settings: HBSettings = HBSettings(),
                 parameter: str | None = None, dp: Sequence[float] | None = None,
                 mu_base: float | None = None) -> None:
        super().__init__(model, settings, parameter, dp, mu_base)
        self._second = buffered(fold_functions(model, settings, self.dp)["second"])

    def matrix(self, y: np.ndarray) -> np.ndarray:
        a, w, mu = self.split(y)
        return self.hb.RJ(a, w, self.p(mu))[1].full() / self.s

    def second_term(self, y: np.ndarray, u: np.ndarray, v: np.ndarray
                    ) -> tuple[np.ndarray, float, float]:
        """u' (dA/dz) v for z = a (vector), w and mu (along dp), A = dR/da unscaled: the
        second-derivative term, exposed for the tests."""
        a, w, mu = self.split(y)
        out = self._second(a, w, self.p(mu), u, v).ravel()
        return out[:self.nvar].copy(), float(out[self.nvar]), float(out[self.nvar + 1])

    def evaluate(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.evaluations += 1
        a, w, mu = self.split(y)
        p = self.p(mu)
        r, J, J_a = self._residual_rows(a, w, p)
        sol = self._borders_solution(y, J_a / self.s)
        row = self._second(a, w, p, sol.w, sol.v).ravel()  # [d_a, d_w, d_mu]
        return np.append(r, sol.g), np.vstack([J, -row / self.s])

    def _critical_multiplier(self, f: FloquetResult) -> complex:
        return complex(f.multipliers[int(np.argmin(np.abs(f.multipliers - 1.0)))])


class PeriodDoublingSystem(BifurcationSystem):
    """A period doubling of a period-q branch: a Floquet multiplier -1.

    Unknowns y = [a (period q), w, mu]; equations G = [R / s; g], g the bordered test function
    of A = the odd-harmonic block of dR2/da2 / s at (E a, w, p(mu)), R2 the period-2q residual
    (2H harmonics, 2N samples) and E the embedding of :func:`embedding_matrix` (module
    docstring). The block's null vector is the critical perturbation of period 2 T_q (the
    direction that frf.py's branch switching steps along)."""

    kind = "period_doubling"

    def __init__(self, model: Model, settings: HBSettings = HBSettings(),
                 parameter: str | None = None, dp: Sequence[float] | None = None,
                 mu_base: float | None = None) -> None:
        super().__init__(model, settings, parameter, dp, mu_base)
        self.settings2 = doubled_settings(settings)
        functions = period_doubling_functions(model, settings, self.dp)
        self._odd_block = buffered(functions["odd"])
        self._second = buffered(functions["second"])
        self._E = embedding_matrix(model.ndof, settings.harmonics)
        self._odd = odd_indices(model.ndof, self.settings2.harmonics)

    def matrix(self, y: np.ndarray) -> np.ndarray:
        a, w, mu = self.split(y)
        return self._odd_block(a, w, self.p(mu)) / self.s  # a copy of the buffer

    def second_term(self, y: np.ndarray, u: np.ndarray, v: np.ndarray
                    ) -> tuple[np.ndarray, float, float]:
        """u' (dA/dz) v for z = a (period-q coefficients), w and mu (along dp); A the unscaled
        odd block."""
        a, w, mu = self.split(y)
        n2 = self._E.shape[0]
        u2, v2 = np.zeros(n2), np.zeros(n2)
        u2[self._odd], v2[self._odd] = u, v
        out = self._second(self._E @ a, w, self.p(mu), u2, v2).ravel()
        return self._E.T @ out[:n2], float(out[n2]), float(out[n2 + 1])

    def evaluate(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.evaluations += 1
        a, w, mu = self.split(y)
        r, J, _ = self._residual_rows(a, w, self.p(mu))
        sol = self._borders_solution(y)
        d_a, d_w, d_mu = self.second_term(y, sol.w, sol.v)
        row = np.concatenate([d_a, [d_w, d_mu]])
        return np.append(r, sol.g), np.vstack([J, -row / self.s])

    def critical_direction(self, y: np.ndarray) -> np.ndarray:
        """The critical perturbation as coefficients (ndof, 4H+1) in harmonics of w/(2q) (odd
        harmonics only), unit max-norm: the null vector of the odd block."""
        sol = self._borders_solution(np.asarray(y, float))
        n2 = self.model.ndof * self.settings2.size
        out = np.zeros(n2)
        out[odd_indices(self.model.ndof, self.settings2.harmonics)] = sol.v
        out = out.reshape(self.model.ndof, self.settings2.size)
        return out / np.abs(out).max()

    def _critical_multiplier(self, f: FloquetResult) -> complex:
        return complex(f.multipliers[int(np.argmin(np.abs(f.multipliers + 1.0)))])


class NeimarkSackerSystem(BifurcationSystem):
    """A Neimark-Sacker point (multi-DOF): a complex pair of Floquet exponents lambda =
    +- i theta, Hill's pencil P(i theta) = Delta0 - theta^2 Delta2 + i theta Delta1 (Eq. 27)
    singular.

    Unknowns y = [a, w, mu, theta]; equations G = [R / s; Re g; Im g], g the complex bordered
    test function of A = P(i theta) / s. Exact Jacobian: g_z = -w^H P_z v / s, with
    P_theta = -2 theta Delta2 + i Delta1 (numeric) and the a, w, p parts from CasADi's
    derivative of Re/Im of the bilinear form.

    theta is defined modulo nu = w/q (lambda and lambda + i j nu are the same family), so the
    system is local: start it at a located Neimark-Sacker point with the well-centred exponent
    (``start`` takes it from the Floquet selection if not given). theta = 0 would be a fold and
    theta = nu/2 a period doubling; a Neimark-Sacker curve ends where it meets one of them
    (strong resonances), and this system does not detect that.
    """

    kind = "neimark_sacker"
    extra_unknowns = 1
    test_equations = 2

    def __init__(self, model: Model, settings: HBSettings = HBSettings(),
                 parameter: str | None = None, dp: Sequence[float] | None = None,
                 mu_base: float | None = None) -> None:
        super().__init__(model, settings, parameter, dp, mu_base)
        if model.ndof < 2:
            raise InputError("a Neimark-Sacker point needs ndof >= 2 (one DOF has a single "
                             "pair of multipliers whose product is exp(-C/I T) < 1)")
        self._functions = hill_pencil_functions(model, settings, self.dp)
        self._second = buffered(self._functions["second"])

    def theta(self, y: np.ndarray) -> float:
        return float(np.asarray(y, float)[self.nvar + 2])

    def _pencil(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        a, w, mu = self.split(y)
        D0, D1, D2 = (m.full() for m in self._functions["hill"](a, w, self.p(mu)))
        th = self.theta(y)
        return D0 - th**2 * D2 + 1j * th * D1, D0, D1, D2

    def matrix(self, y: np.ndarray) -> np.ndarray:
        return self._pencil(y)[0] / self.s

    def start(self, a: np.ndarray, w: float, mu: float | None = None,
              theta: float | None = None) -> np.ndarray:
        """y0 = [a, w, mu, theta]; theta defaults to |Im| of the Floquet exponent (Hill's
        selection, strip |Im| <= nu/2) whose multiplier is nearest the unit circle among the
        complex ones. Borders from the SVD of P(i theta)."""
        mu = self.mu_base if mu is None else float(mu)
        a = np.asarray(a, float).ravel()
        if theta is None:
            f = self.floquet(np.concatenate([a, [float(w), mu, 0.0]]))
            complex_ones = [i for i, e in enumerate(f.exponents) if abs(e.imag) > 1e-9]
            if not complex_ones:
                raise InputError("no complex Floquet exponent here: not a Neimark-Sacker point")
            i = min(complex_ones, key=lambda i: abs(abs(f.multipliers[i]) - 1.0))
            theta = abs(float(f.exponents[i].imag))
        y0 = np.concatenate([a, [float(w), mu, float(theta)]])
        self.split(y0)
        self.borders, self.start_singularity = Borders.from_svd(self.matrix(y0))
        self._last = None
        return y0

    def second_term(self, y: np.ndarray, u: np.ndarray, v: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """[Re, Im] of u^H (dP(i theta)/dz) v for z = a, w and mu (along dp), unscaled, shapes
        (2, nvar), (2,), (2,); u, v complex."""
        a, w, mu = self.split(y)
        U = np.concatenate([u.real, u.imag])  # [Re, Im] columns, stored column by column
        V = np.concatenate([v.real, v.imag])
        out = self._second(a, w, self.p(mu), self.theta(y), U, V)  # (nvar + 2) x 2, a buffer
        return out[:self.nvar].T.copy(), out[self.nvar].copy(), out[self.nvar + 1].copy()

    def evaluate(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.evaluations += 1
        y = np.asarray(y, float)
        a, w, mu = self.split(y)
        p = self.p(mu)
        th = self.theta(y)
        r, J, J_a = self._residual_rows(a, w, p)
        D1, D2 = (m.full() for m in self._functions["linear"](w, p))
        P = J_a - th**2 * D2 + 1j * th * D1
        sol = self._borders_solution(y, P / self.s)
        da, dw, dmu = self.second_term(y, sol.w, sol.v)
        # d/dz [w^H P v] for real z; g_z = minus that / s
        d_theta = np.vdot(sol.w, (-2.0 * th * D2 + 1j * D1) @ sol.v)
        rows = np.zeros((2, self.size + 1))
        rows[:, :self.nvar] = da
        rows[:, self.nvar] = dw
        rows[:, self.nvar + 1] = dmu
        rows[:, self.nvar + 2] = [d_theta.real, d_theta.imag]
        G = np.concatenate([r, [sol.g.real, sol.g.imag]])
        return G, np.vstack([J, -rows / self.s])

    def _critical_multiplier(self, f: FloquetResult) -> complex:
        cands = [m for m in f.multipliers if abs(m.imag) > 1e-12] or list(f.multipliers)
        return complex(min(cands, key=lambda m: abs(abs(m) - 1.0)))


__all__ = ["BifurcationSystem", "FoldSystem", "PeriodDoublingSystem", "NeimarkSackerSystem",
           "Critical", "NewtonResult", "doubled_settings", "embedding_matrix", "odd_indices",
           "even_indices", "fold_functions", "period_doubling_functions",
           "hill_pencil_functions"]
