"""Arc-length continuation of R(a, w) = 0 in y = (a, w) with adaptive steps (Section 3, Eq. 24).

Generic: the residual comes as a callable y -> (R, [dR/da, dR/dw]) with the exact augmented
Jacobian (for the harmonic balance, the CasADi Function ``RJ``); nothing here knows what a or w
mean. Work is done in scaled variables z = y / scale so that coefficients and frequency of very
different size count alike in the arc length.

Predictor: the unit tangent, the null vector of the augmented Jacobian J_z = [dR/da dR/dw] diag(
scale) (Eq. 24), oriented to keep the direction of the previous one, so the path turns at folds
without any special treatment. At the start it comes from a QR factorisation of J_z'; along the
branch from the bordered system [J_z; t_prev] t = [0; 1], the same null vector at the cost of one
LU (QR again if that system is singular). Corrector: Newton on the bordered
system [R(z); t . (z - z_pred)] = 0 (pseudo-arc-length, the hyperplane normal to the tangent).

Step control: a step is rejected and retried shorter when the corrector fails, when it moved the
point far from the prediction, or when the tangent turned by more than ``max_angle``; an accepted
step is grown or shrunk so that the corrector needs about ``target_corrections`` iterations and the
tangent turns by about half of ``max_angle``. Narrow overhangs (folds close together in w) turn the
tangent quickly, so the angle criterion shortens the step there before the path can jump across.
A point is recorded only when its residual is within ``tol``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np
import scipy.linalg

from formulation.errors import InputError, check_int, check_positive

Evaluate = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class ContinuationOptions:
    """Step sizes are in the scaled arc length (scaled coefficients and w / w_scale).

    tol : max |R| (as returned by the evaluator, which should scale it) of a recorded point.
    max_angle : largest accepted turn of the tangent between two points (rad).
    max_displacement : largest accepted corrector move, relative to the step.
    corner_step : steps this short are accepted whatever the tangent's turn. The AFT residual
        of an exact clearance is only piecewise smooth (a kink wherever a time sample crosses a
        transition), so its solution path has corners where the tangent jumps however short the
        step; without this the step would shrink to nothing there.
    """

    step: float = 0.01
    min_step: float = 1e-7
    max_step: float = 0.1
    tol: float = 1e-10
    max_corrections: int = 8
    target_corrections: int = 3
    max_angle: float = 0.25
    max_displacement: float = 0.5
    corner_step: float = 1e-5
    growth: float = 2.0
    max_points: int = 5000

    def __post_init__(self) -> None:
        for name in ("step", "min_step", "max_step", "tol", "max_angle", "max_displacement",
                     "corner_step"):
            check_positive(name, getattr(self, name))
        check_int("max_corrections", self.max_corrections, 1)
        check_int("target_corrections", self.target_corrections, 1)
        check_int("max_points", self.max_points, 2)
        if not self.min_step <= self.step <= self.max_step:
            raise InputError(f"need min_step <= step <= max_step (got {self.min_step:g}, "
                             f"{self.step:g}, {self.max_step:g})")
        if self.growth <= 1.0:
            raise InputError(f"growth must be > 1 (got {self.growth:g})")


@dataclass
class ContinuationPoint:
    """A converged point y = (a, w), its unit tangent in scaled variables, and how it was got."""

    y: np.ndarray
    tangent: np.ndarray
    corrections: int
    residual: float
    arclength: float
    jacobian: np.ndarray | None = None  # [dR/da, dR/dw] (unscaled y) at the point

    @property
    def w(self) -> float:
        return float(self.y[-1])


class Continuation:
    """Follow one branch of R(y) = 0. Build once per residual, call :meth:`follow` per branch."""

    def __init__(self, evaluate: Evaluate, scale: np.ndarray,
                 options: ContinuationOptions = ContinuationOptions()) -> None:
        self.evaluate = evaluate
        self.scale = np.asarray(scale, dtype=float)
        if np.any(~np.isfinite(self.scale)) or np.any(self.scale <= 0):
            raise InputError("continuation scales must be finite and > 0")
        self.options = options
        self.evaluations = 0
        self.message = ""

    # -- building blocks --------------------------------------------------------------------
    def _eval(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.evaluations += 1
        r, J = self.evaluate(z * self.scale)
        return np.asarray(r, dtype=float).ravel(), np.asarray(J, dtype=float) * self.scale

    @staticmethod
    def _null_vector(Jz: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
        if previous is not None:
            # [J; t_prev] t = [0; 1]: the null vector with t_prev . t = 1 > 0, one LU instead
            # of a full QR; QR only if the previous tangent is (nearly) normal to the new one
            try:
                t = np.linalg.solve(np.vstack([Jz, previous]),
                                    np.append(np.zeros(Jz.shape[0]), 1.0))
                norm = float(np.linalg.norm(t))
                if np.isfinite(norm) and 0.0 < norm < 1e8:
                    return t / norm
            except np.linalg.LinAlgError:
                pass
        Q, _ = scipy.linalg.qr(Jz.T, mode="full", check_finite=False)
        t = Q[:, -1]
        if previous is not None and t @ previous < 0:
            t = -t
        return t

    def tangent(self, y: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
        """Unit tangent (scaled) at a point, oriented along ``previous`` if given."""
        _, Jz = self._eval(np.asarray(y, float) / self.scale)
        return self._null_vector(Jz, previous)

    def correct(self, z_pred: np.ndarray, normal: np.ndarray
                ) -> tuple[np.ndarray, int, float, np.ndarray] | None:
        """Newton on [R(z); normal . (z - z_pred)] = 0; (z, iterations, |R|, J_z) or None."""
        o = self.options
        z = z_pred.copy()
        for k in range(o.max_corrections + 1):
            r, Jz = self._eval(z)
            norm = float(np.max(np.abs(r))) if r.size else 0.0
            if not np.isfinite(norm):
                return None
            if norm <= o.tol:
                return z, k, norm, Jz
            if k == o.max_corrections:
                break
            B = np.vstack([Jz, normal])
            rhs = np.append(-r, -normal @ (z - z_pred))
            try:
                dz = np.linalg.solve(B, rhs)
            except np.linalg.LinAlgError:
                return None
            z = z + dz
        return None

    def correct_at_w(self, y: np.ndarray) -> tuple[np.ndarray, int, float] | None:
        """Newton in a at the fixed w of ``y`` (start and landing points)."""
        o = self.options
        z = np.asarray(y, float) / self.scale
        for k in range(o.max_corrections + 4):
            r, Jz = self._eval(z)
            norm = float(np.max(np.abs(r)))
            if not np.isfinite(norm):
                return None
            if norm <= o.tol:
                return z * self.scale, k, norm
            try:
                dz = np.linalg.solve(Jz[:, :-1], -r)
            except np.linalg.LinAlgError:
                dz = np.linalg.lstsq(Jz[:, :-1], -r, rcond=None)[0]
            z[:-1] += dz
        return None

    # -- the branch -------------------------------------------------------------------------
    def follow(self, y0: np.ndarray, w_min: float, w_max: float, direction: float = 1.0,
               tangent: np.ndarray | None = None, step: float | None = None
               ) -> Iterator[ContinuationPoint]:
        """Yield the points of the branch through the solution ``y0`` until w leaves
        [w_min, w_max] (the last point lands on the bound), the step falls below ``min_step``, or
        ``max_points`` are recorded; :attr:`message` then says which.

        The start tangent is oriented along ``tangent`` (scaled, e.g. a bifurcating direction) if
        given, else so that w moves with the sign of ``direction``. The caller may stop
        the iteration at any point.
        """
        o = self.options
        if not w_min < w_max:
            raise InputError(f"need w_min < w_max (got {w_min:g}, {w_max:g})")
        y0 = np.asarray(y0, dtype=float)
        r0, Jz0 = self._eval(y0 / self.scale)
        if float(np.max(np.abs(r0))) > o.tol:
            raise InputError(f"the start point is not a solution (|R| = "
                             f"{float(np.max(np.abs(r0))):.3g} > tol {o.tol:g})")
        if tangent is None:
            t = self._null_vector(Jz0, None)
            if t[-1] * direction < 0:
                t = -t
        else:
            t = self._null_vector(Jz0, np.asarray(tangent, float))
        z = y0 / self.scale
        s = 0.0
        count = 1
        yield ContinuationPoint(y0.copy(), t.copy(), 0, float(np.max(np.abs(r0))), s,
                                Jz0 / self.scale)
        h = o.step if step is None else float(step)
        zmin, zmax = w_min / self.scale[-1], w_max / self.scale[-1]
        while count < o.max_points:
            pred = z + h * t
            trial = self.correct(pred, t)
            reason = ""
            if trial is None:
                reason = "corrector failed"
            else:
                z_new, k, norm, Jz = trial
                t_new = self._null_vector(Jz, t)
                angle = float(np.arccos(np.clip(t @ t_new, -1.0, 1.0)))
                moved = float(np.linalg.norm(z_new - pred)) / h
                if angle > o.max_angle and h > o.corner_step:
                    reason = f"tangent turned {angle:.3g} rad"
                elif moved > o.max_displacement:
                    reason = f"corrector moved {moved:.3g} steps"
            if reason:
                if h <= o.min_step:
                    self.message = f"step at its minimum {o.min_step:g} at w = " \
                                   f"{z[-1] * self.scale[-1]:.8g} ({reason})"
                    return
                h = max(o.min_step, 0.5 * h)
                continue
            if not zmin <= z_new[-1] <= zmax:  # crossed a bound: land on it and stop
                bound = zmin if z_new[-1] < zmin else zmax
                frac = (bound - z[-1]) / (z_new[-1] - z[-1])
                guess = (z + frac * (z_new - z)) * self.scale
                guess[-1] = bound * self.scale[-1]
                landed = self.correct_at_w(guess)
                if landed is not None:
                    y_end, k_end, norm_end = landed
                    t_end = self.tangent(y_end, t)
                    s += float(np.linalg.norm(y_end / self.scale - z))
                    yield ContinuationPoint(y_end, t_end, k_end, norm_end, s)
                    self.message = f"reached w = {bound * self.scale[-1]:.8g}"
                    return
                if h <= o.min_step:
                    self.message = f"could not land on w = {bound * self.scale[-1]:.8g}"
                    return
                h = max(o.min_step, 0.5 * h)
                continue
            s += float(np.linalg.norm(z_new - z))
            z, t = z_new, t_new
            count += 1
            yield ContinuationPoint(z * self.scale, t.copy(), k, norm, s, Jz / self.scale)
            factor = min(o.growth, np.sqrt(o.target_corrections / max(k, 1)),
                         0.5 * o.max_angle / max(angle, 1e-12))
            h = float(np.clip(h * max(factor, 0.5), o.min_step, o.max_step))
        self.message = f"stopped after {count} points (max_points)"

    def locate(self, a: ContinuationPoint, b: ContinuationPoint,
               test: Callable[[ContinuationPoint], float], g_a: float, g_b: float,
               xtol: float = 1e-9, max_iter: int = 30) -> ContinuationPoint | None:
        """The point between ``a`` and ``b`` where the continuous ``test`` changes sign (g_a,
        g_b its values there), by the Illinois variant of regula falsi in the step length from
        ``a`` along its tangent; every trial point is corrected onto the branch."""
        h_b = float(a.tangent @ ((b.y - a.y) / self.scale))
        if not h_b > 0 or not g_a * g_b < 0:
            return None
        lo, hi, g_lo, g_hi = 0.0, h_b, g_a, g_b
        best: ContinuationPoint | None = None
        side = 0
        za = a.y / self.scale
        for _ in range(max_iter):
            h = hi - g_hi * (hi - lo) / (g_hi - g_lo)
            if not lo < h < hi:
                h = 0.5 * (lo + hi)
            trial = self.correct(za + h * a.tangent, a.tangent)
            if trial is None:
                return best
            z, k, norm, Jz = trial
            pt = ContinuationPoint(z * self.scale, self._null_vector(Jz, a.tangent), k, norm,
                                   a.arclength + h, Jz / self.scale)
            g = test(pt)
            best = pt
            if g == 0.0 or hi - lo <= xtol:
                return pt
            if g * g_lo < 0:
                hi, g_hi = h, g
                if side == -1:
                    g_lo *= 0.5
                side = -1
            else:
                lo, g_lo = h, g
                if side == 1:
                    g_hi *= 0.5
                side = 1
        return best
