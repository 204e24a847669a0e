"""Newton-Raphson on a residual r(x, p) = 0 given as a CasADi Function (Eqs. 10, 21, 22).

Generic: nothing here knows about clearances or harmonic balance. The first attempt is CasADi's
``rootfinder`` (plain Newton with the exact Jacobian CasADi derives from the Function); if that
fails, a damped Newton with backtracking on ||r|| (same exact Jacobian, through
:func:`newton`, the package's one Newton loop), and last a least-squares minimisation of
||r||^2 with IPOPT. Every result is checked on the residual itself
before it is called converged.
"""

from __future__ import annotations

import contextlib
import os
import sys
from dataclasses import dataclass, field
from typing import Callable, Protocol, Sequence

import casadi as ca
import numpy as np
from scipy.linalg import get_lapack_funcs

from formulation.errors import InputError, check_int, check_positive

from .interrupts import checkpoint

_METHODS = ("newton", "kinsol")


@dataclass(frozen=True)
class NewtonOptions:
    """tol : convergence on ||r||_inf (Eq. 22); the residual is expected to be scaled.
    max_iter : iterations of each method. method : CasADi rootfinder plugin.
    fallback : also try IPOPT least squares when the rootfinder and damped Newton fail."""

    tol: float = 1e-10
    max_iter: int = 50
    method: str = "newton"
    fallback: bool = True

    def __post_init__(self) -> None:
        check_positive("tol", self.tol)
        check_int("max_iter", self.max_iter, 1)
        if self.method not in _METHODS:
            raise InputError(f"method must be one of {', '.join(_METHODS)} (got {self.method!r})")


@dataclass
class NewtonResult:
    x: np.ndarray
    converged: bool
    iterations: int
    residual_norm: float
    method: str
    message: str = ""
    attempts: list[str] = field(default_factory=list)


class NewtonSolver:
    """Solver for one residual Function r(x, p) with x of fixed size; build once, call often."""

    def __init__(self, fun: ca.Function, options: NewtonOptions = NewtonOptions(),
                 jacobian: ca.Function | None = None) -> None:
        """``jacobian`` (optional): (x, p) -> (dr/dx, r), the exact Jacobian in a cheaper form
        than CasADi would derive from ``fun``; used by the rootfinder and the damped Newton."""
        self.fun = fun
        self.options = options
        if jacobian is None:
            jacobian = fun.factory("rJ", fun.name_in(),
                                   [f"jac:{fun.name_out(0)}:{fun.name_in(0)}", fun.name_out(0)])
        self._jac = jacobian
        opts = {"abstol": options.tol, "max_iter": options.max_iter, "error_on_fail": False,
                # divergence shows as inf/NaN iterates, which we detect on the result ourselves
                "show_eval_warnings": False, "jacobian_function": jacobian}
        if options.method == "kinsol":
            opts["disable_internal_warnings"] = True
        self._root = ca.rootfinder("root", options.method, fun, opts)
        self._nlp: ca.Function | None = None

    def norm(self, x: np.ndarray, p: Sequence[float]) -> float:
        r = np.asarray(self.fun(x, p), dtype=float).ravel()
        return float(np.max(np.abs(r))) if r.size else 0.0

    def solve(self, x0: np.ndarray, p: Sequence[float]) -> NewtonResult:
        """Rootfinder, then damped Newton from the better of its end point and x0; with
        ``fallback`` also IPOPT least squares. The first converged result is returned."""
        x0 = np.asarray(x0, dtype=float).ravel()
        if not np.all(np.isfinite(x0)):
            raise InputError("initial guess must be finite")
        attempts = []
        result = self._rootfinder(x0, p)
        attempts.append(f"{result.method}: {result.message}")
        steps = [self._damped] + ([self._least_squares] if self.options.fallback else [])
        for step in steps:
            if result.converged:
                break
            start = result.x if np.all(np.isfinite(result.x)) and \
                result.residual_norm < self.norm(x0, p) else x0
            trial = step(start, p)
            attempts.append(f"{trial.method}: {trial.message}")
            trial.iterations += result.iterations
            result = trial
        result.attempts = attempts
        return result

    def _rootfinder(self, x0: np.ndarray, p: Sequence[float]) -> NewtonResult:
        # KINSOL and CasADi's interface to it print return flags whatever the options; the
        # outcome is in stats() and is checked on the residual below.
        quiet = _silenced_output() if self.options.method == "kinsol" else contextlib.nullcontext()
        with quiet:
            x = np.asarray(self._root(x0, p), dtype=float).ravel()
        stats = self._root.stats()
        iters = int(stats.get("iter_count", 0))
        norm = self.norm(x, p) if np.all(np.isfinite(x)) else float("inf")
        ok = np.isfinite(norm) and norm <= self.options.tol
        return NewtonResult(x, bool(ok), iters, norm, f"rootfinder-{self.options.method}",
                            str(stats.get("return_status", "")))

    def _damped(self, x: np.ndarray, p: Sequence[float]) -> NewtonResult:
        def fun(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            J, r = self._jac(x, p)
            return np.asarray(r, dtype=float).ravel(), np.asarray(J, dtype=float)

        it = newton(fun, x, self.options.tol, self.options.max_iter, lstsq=True,
                    line_search=True)
        return NewtonResult(it.x, it.converged, it.iterations, it.norm, "damped-newton",
                            it.message)

    def _least_squares(self, x0: np.ndarray, p: Sequence[float]) -> NewtonResult:
        if self._nlp is None:
            x = ca.MX.sym("x", self.fun.size1_in(0))
            par = ca.MX.sym("p", self.fun.size1_in(1))
            r = self.fun(x, par)
            self._nlp = ca.nlpsol("lsq", "ipopt", {"x": x, "p": par, "f": 0.5 * ca.sumsqr(r)}, {
                "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.tol": self.options.tol**2, "ipopt.max_iter": 10 * self.options.max_iter,
                "error_on_fail": False,
            })
        sol = self._nlp(x0=x0, p=p)
        x = np.asarray(sol["x"], dtype=float).ravel()
        stats = self._nlp.stats()
        norm = self.norm(x, p)
        return NewtonResult(x, bool(norm <= self.options.tol), int(stats.get("iter_count", 0)),
                            norm, "ipopt-least-squares", str(stats.get("return_status", "")))


def _max_norm(rows: int | None) -> Callable[[np.ndarray], float]:
    """r -> ||r[:rows]||_inf (0 for no rows): the convergence measure of the Newton loops."""
    part = slice(None, rows)

    def measure(r: np.ndarray) -> float:
        r = r[part]
        return float(np.max(np.abs(r))) if r.size else 0.0

    return measure


@dataclass
class NewtonIterate:
    """Where :func:`newton` ended: the iterate, its residual's max-norm and Jacobian there."""

    x: np.ndarray
    converged: bool
    iterations: int
    norm: float
    jacobian: np.ndarray | None
    message: str


def newton(fun: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], x0: np.ndarray,
           tol: float, max_iter: int, *, lstsq: bool = False, line_search: bool = False,
           norm_rows: int | None = None) -> NewtonIterate:
    """Newton-Raphson on fun(x) = (r, dr/dx) with a square Jacobian: the one iteration loop of
    the package (the continuation's correctors and the damped fallback above use it).

    Converged when ||r||_inf <= tol (checked before each step, so at most ``max_iter`` steps).
    A singular Jacobian ends the iteration unless ``lstsq`` (then the least-squares step).
    ``line_search`` halves the step until ||r|| decreases (Armijo on the max-norm). Not
    CasADi's rootfinder: the correctors change the system at every call (the hyperplane of the
    pseudo-arc-length step, a fixed coordinate) and need the Jacobian at the converged point for
    the next tangent, which the rootfinder does not return. ``norm_rows``: only r[:norm_rows]
    counts for convergence (rows that are linear and hold anyway, like the hyperplane's).
    """
    measure = _max_norm(norm_rows)
    x = np.array(x0, dtype=float)
    r, J = fun(x)
    norm = measure(r)
    for k in range(max_iter + 1):
        checkpoint()
        if not np.isfinite(norm):
            return NewtonIterate(x, False, k, norm, None, "residual not finite")
        if norm <= tol:
            return NewtonIterate(x, True, k, norm, J, "converged")
        if k == max_iter:
            break
        try:
            dx = np.linalg.solve(J, -r)
        except np.linalg.LinAlgError:
            if not lstsq:
                return NewtonIterate(x, False, k, norm, J, "singular Jacobian")
            dx = np.linalg.lstsq(J, -r, rcond=None)[0]
        if not line_search:
            x = x + dx
            r, J = fun(x)
            norm = measure(r)
            continue
        lam = 1.0
        while lam > 1e-6:
            xt = x + lam * dx
            rt, Jt = fun(xt)
            nt = measure(rt)
            if np.isfinite(nt) and nt < (1.0 - 1e-4 * lam) * norm:
                break
            lam *= 0.5
        else:
            return NewtonIterate(x, False, k + 1, norm, J, "line search failed")
        x, r, J, norm = xt, rt, Jt, nt
    return NewtonIterate(x, False, max_iter, norm, J, "maximum iterations reached")


# LAPACK's LU itself: scipy.linalg.lu_factor's checks cost as much as the factorisation of the
# one-DOF bordered system's 26 rows
_GETRF, _GETRS = get_lapack_funcs(("getrf", "getrs"), dtype=np.float64)

#: a chord step must cut the residual at least this much, or the Jacobian is evaluated anew
CHORD_CONTRACTION = 0.25


class Solver(Protocol):
    """Solves a fixed linear system: x = A^-1 b for the A it was made for."""

    def solve(self, b: np.ndarray) -> np.ndarray: ...


class Factors:
    """The LU factors of a square matrix, for :func:`chord_newton` (None from :meth:`of` where
    the matrix is singular or not finite)."""

    __slots__ = ("lu", "piv")

    def __init__(self, lu: np.ndarray, piv: np.ndarray) -> None:
        self.lu, self.piv = lu, piv

    @classmethod
    def of(cls, A: np.ndarray) -> "Factors | None":
        lu, piv, info = _GETRF(A)
        if info != 0 or not np.isfinite(lu[-1, -1]):
            return None
        return cls(lu, piv)

    def solve(self, b: np.ndarray) -> np.ndarray:
        return _GETRS(self.lu, self.piv, b)[0]


def chord_newton(residual: Callable[[np.ndarray], np.ndarray],
                 fun: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], x0: np.ndarray,
                 tol: float, max_iter: int, factors: Solver, *,
                 norm_rows: int | None = None) -> NewtonIterate:
    """:func:`newton` with the Jacobian kept from an earlier point while it serves: the chord
    method, from ``factors`` (solving with an approximate Jacobian, e.g. the LU of the previous
    point's in a continuation), with ``residual`` (x -> r alone) at each iterate.

    Where a residual alone costs much less than with its Jacobian (a quarter to a fifth for
    the harmonic balance's, and no factorisation per step), several chord steps cost less than
    the two or three Newton steps they replace. ``fun`` (r and dr/dx) is evaluated instead
    where the iterate is predicted converged (the last step's contraction applied to its
    residual is below tol / 2), so that the result has the Jacobian at its own point as
    :func:`newton`'s has; and where a step cut the residual by less than CHORD_CONTRACTION, or
    the prediction failed, the iteration goes on from that Jacobian (a Newton step, and chord
    steps on its factors after it). Converged when ||r[:norm_rows]||_inf <= tol, as
    :func:`newton`; at most ``max_iter`` steps. Failed ("diverging") where a Newton step ends
    with a residual above the one the iteration started from: Newton is not converging from
    this start, and a continuation step shortened costs less than the wandering (on
    clutch_and_gear.toml's default curve at H 12, 41 correctors that failed after 11 to 16
    Jacobians each, where 6 of 1514 that converged had risen so, measured)."""
    measure = _max_norm(norm_rows)
    x = np.array(x0, dtype=float)
    r, J = residual(x), None
    norm = start = measure(r)
    rate = 1.0
    newton_step = False  # the next step is taken on a Jacobian of its own iterate
    for k in range(max_iter + 1):
        checkpoint()
        if not np.isfinite(norm):
            return NewtonIterate(x, False, k, norm, None, "residual not finite")
        if norm <= tol:
            if J is None:
                r, J = fun(x)
                norm = min(norm, measure(r))
            return NewtonIterate(x, True, k, norm, J, "converged")
        if k == max_iter:
            break
        x = x - factors.solve(r)
        if rate * norm <= 0.5 * tol:
            r, J = fun(x)
        else:
            r, J = residual(x), None
        new = measure(r)
        rate, norm = new / norm, new
        if new <= tol or not np.isfinite(new):
            continue
        if newton_step and new > start:
            return NewtonIterate(x, False, k + 1, norm, J, "diverging")
        newton_step = False
        if J is None and rate > CHORD_CONTRACTION:
            r, J = fun(x)
        if J is not None:
            fresh = Factors.of(J)
            if fresh is None:
                return NewtonIterate(x, False, k + 1, norm, J, "singular Jacobian")
            factors, J, rate, newton_step = fresh, None, 1.0, True
    return NewtonIterate(x, False, max_iter, norm, J, "maximum iterations reached")


@contextlib.contextmanager
def _silenced_output():
    """Send file descriptors 1 and 2 (where compiled code prints) to /dev/null for a moment."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            os.dup2(null.fileno(), 2)
            yield
    finally:
        for fd, copy in zip((1, 2), saved):
            os.dup2(copy, fd)
            os.close(copy)
