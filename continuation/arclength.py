"""Path following of r(x, mu) = 0 through turning points (Eq. 24 of the reference paper).

Generic: r is any CasADi Function r(x, p) and the path parameter enters linearly,
p(mu) = p0 + mu dp (mu may be the excitation amplitude of a homotopy or the frequency).
Predictor: the tangent, the null vector of the augmented Jacobian A = [dr/dx, dr/dmu] from a
QR factorisation of A', oriented to continue the previous one. Corrector: Moore-Penrose Newton
y <- y - A^+ r(y), the minimum-norm correction, which moves normal to the path and so passes
folds where a fixed-mu Newton cannot.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.linalg

from formulation.errors import check_positive


@dataclass(frozen=True)
class ArclengthOptions:
    """Steps in the scaled arclength: start ``step``, bounded by ``min_step``/``max_step``, grown
    after quick corrections and halved after failed ones. ``tol`` applies to ||r||_inf."""

    step: float = 0.05
    min_step: float = 1e-5
    max_step: float = 0.5
    tol: float = 1e-10
    max_corrections: int = 12
    max_points: int = 2000

    def __post_init__(self) -> None:
        for name in ("step", "min_step", "max_step", "tol"):
            check_positive(name, getattr(self, name))


@dataclass
class PathPoint:
    x: np.ndarray
    mu: float
    residual_norm: float
    corrections: int


@dataclass
class PathResult:
    points: list[PathPoint] = field(default_factory=list)
    reached: bool = False
    message: str = ""
    evaluations: int = 0


class PathFollower:
    """Follow r(x, p0 + mu dp) = 0 in (x, mu); build once per Function, call per path."""

    def __init__(self, fun: ca.Function, options: ArclengthOptions = ArclengthOptions(),
                 jacobian: ca.Function | None = None) -> None:
        """``jacobian`` (optional): (x, p) -> (dr/dx, r) in a cheaper form than CasADi would
        derive from ``fun``; dr/dmu is one directional derivative of ``fun`` either way."""
        x = ca.MX.sym("x", fun.size1_in(0))
        p = ca.MX.sym("p", fun.size1_in(1))
        dp = ca.MX.sym("dp", fun.size1_in(1))
        if jacobian is None:
            r = fun(x, p)
            r_x = ca.jacobian(r, x)
        else:
            r_x, r = jacobian(x, p)
        r_mu = ca.jtimes(fun(x, p), p, dp)  # dr/dmu along the path direction
        self._rA = ca.Function("rA", [x, p, dp], [r, ca.horzcat(r_x, r_mu)])
        self.options = options

    def _eval(self, y: np.ndarray, p0: np.ndarray, dp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r, A = self._rA(y[:-1], p0 + y[-1] * dp, dp)
        return np.asarray(r, dtype=float).ravel(), np.asarray(A, dtype=float)

    @staticmethod
    def _tangent(A: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
        Q, _ = scipy.linalg.qr(A.T, mode="full")
        t = Q[:, -1]
        if previous is None:
            return t if t[-1] >= 0 else -t
        return t if t @ previous >= 0 else -t

    def _correct(self, y: np.ndarray, p0, dp, result: PathResult):
        for k in range(1, self.options.max_corrections + 1):
            r, A = self._eval(y, p0, dp)
            result.evaluations += 1
            norm = float(np.max(np.abs(r)))
            if not np.isfinite(norm):
                return None
            if norm <= self.options.tol:
                return y, norm, k - 1, A
            # minimum-norm solution of A dy = -r via QR of A' (A has full row rank on a path)
            Q, R = scipy.linalg.qr(A.T, mode="economic")
            dy = -Q @ scipy.linalg.solve_triangular(R, r, trans="T")
            y = y + dy
        r, A = self._eval(y, p0, dp)
        norm = float(np.max(np.abs(r)))
        return (y, norm, self.options.max_corrections, A) if norm <= self.options.tol else None

    def follow(self, x0: np.ndarray, mu0: float, mu_end: float, p0: np.ndarray,
               dp: np.ndarray, other_end: float | None = None) -> PathResult:
        """From a solution x0 at mu0 until mu reaches mu_end (or ``other_end``, on the far side
        of mu0, if given); the last point sits on the end reached. The path is abandoned when it
        leaves the interval between the two ends."""
        o = self.options
        p0, dp = np.asarray(p0, dtype=float), np.asarray(dp, dtype=float)
        result = PathResult()
        y = np.append(np.asarray(x0, dtype=float), mu0)
        first = self._correct(y, p0, dp, result)
        if first is None:
            result.message = "the start point is not a solution"
            return result
        y, norm, k, A = first
        result.points.append(PathPoint(y[:-1].copy(), float(y[-1]), norm, k))
        direction = np.sign(mu_end - mu0) or 1.0
        t = self._tangent(A, None) * direction
        step = o.step
        stalls = 0
        while len(result.points) < o.max_points and result.evaluations < 20 * o.max_points:
            trial = self._correct(y + step * t, p0, dp, result)
            if trial is None:
                step *= 0.5
                if step < o.min_step:
                    result.message = f"step below {o.min_step:g} at mu = {y[-1]:.6g}"
                    return result
                continue
            y_new, norm, k, A = trial
            if (y_new - y) @ t < 0.5 * step:
                # Pulled back: y sits on a kink of a piecewise-smooth path (an orbit starting
                # to touch a transition), and the one-sided tangent points along the old
                # piece. Take the tangent on the far side of the kink and retry.
                _, A_ahead = self._eval(y + step * t, p0, dp)
                result.evaluations += 1
                t_ahead = self._tangent(A_ahead, t)
                stalls += 1
                if stalls % 2 == 0 or np.allclose(t_ahead, t, atol=1e-9):
                    step *= 0.5  # the far-side tangent did not help either: shorten
                    if step < o.min_step:
                        result.message = f"no progress at mu = {y[-1]:.6g}"
                        return result
                t = t_ahead
                continue
            stalls = 0
            end = mu_end if (y_new[-1] - mu_end) * direction >= 0 else other_end if (
                other_end is not None and (y_new[-1] - other_end) * direction <= 0) else None
            if end is not None:  # crossed an end: land on it, or come closer with a shorter step
                if self._land(y, y_new, end, p0, dp, result):
                    return result
                step *= 0.5
                if step < o.min_step:
                    return result
                continue
            if other_end is None and (y_new[-1] - mu0) * direction < -abs(mu_end - mu0):
                result.message = f"the path turned back beyond mu = {y_new[-1]:.6g}"
                return result
            t_new = self._tangent(A, t)
            y, t = y_new, t_new
            result.points.append(PathPoint(y[:-1].copy(), float(y[-1]), norm, k))
            step = min(o.max_step, step * (1.5 if k <= 3 else 1.0 if k <= 6 else 0.6))
        result.message = (f"stopped after {len(result.points)} points and {result.evaluations} "
                          f"evaluations at mu = {y[-1]:.6g}")
        return result

    def _land(self, y0, y1, mu_end, p0, dp, result: PathResult) -> bool:
        """Newton at fixed mu = mu_end from the interpolation between y0 and y1."""
        s = (mu_end - y0[-1]) / (y1[-1] - y0[-1])
        x = y0[:-1] + s * (y1[:-1] - y0[:-1])
        norm = float("inf")
        for k in range(self.options.max_corrections):
            r, A = self._eval(np.append(x, mu_end), p0, dp)
            result.evaluations += 1
            norm = float(np.max(np.abs(r)))
            if norm <= self.options.tol:
                result.points.append(PathPoint(x, float(mu_end), norm, k))
                result.reached = True
                result.message = "reached the end of the path"
                return True
            x = x - np.linalg.lstsq(A[:, :-1], r, rcond=None)[0]
        result.message = f"could not land on mu = {mu_end:g} (residual {norm:.3g})"
        return False
