"""Shooting: periodic orbits of the strong form (Eq. 8) by Newton on the period map.

This is the time-domain oracle for harmonic-balance results. For the forced system

    M x'' + C x' + K x + sum_e B_e K_e f_e(w_e . x) = T_m + sum_j [A_j cos(j w t) + B_j sin(j w t)]

the period is fixed, T_q = q 2 pi / w, so no phase condition is needed: an orbit of period q is a
fixed point of the map P: y(t0) -> y(t0 + T_q), y = (x, v), and Newton is applied to

    F(y) = P(y) - y,        dF/dy = Phi - I,

with Phi = dP/dy, the monodromy matrix, obtained exactly (to integration accuracy) from the
variational equations Phi' = A(t) Phi, Phi(t0) = I, integrated alongside the state in the same
event-located segments as :func:`simulation.integrate` (see ``_run(..., variational=True)`` in
:mod:`simulation.timedomain`). Unlike simulation to a steady state this finds unstable orbits
as well as stable ones, and the eigenvalues of Phi, the Floquet multipliers, say which they are.

Why Phi needs nothing at the transitions. On a segment where every exact clearance is frozen in
one stage, the field is y' = A y + c(t) with constant A (:meth:`_System.linear_part`), so Phi' =
A Phi there. Where the motion crosses a transition w . x = b at time t*(y0), the general rule
for a switching surface h(y) = 0 is Phi+ = S Phi- with the saltation matrix

    S = I + (f+ - f-) grad(h)^T / (grad(h) . f-),

f-/f+ the fields just before/after. f_s is continuous, so the acceleration, and with it the
whole field, is the same on both sides: f+ = f-, S = I, and Phi carries over unchanged (the
crossing time does depend on y0, but both stages then advance the state at the same rate). The
kink only shows in A, which jumps with the stiffness slope. For a smoothed (tanh) law the field
is smooth and A(t) = A - B K_e f_e'(w . x) w^T depends on the state through the force slope
(:meth:`formulation.clearance.Clearance.slope`); state and Phi are integrated together.

The one place where this is not exact is grazing (w . v = 0 on a transition), where P is not
differentiable: an excursion shallower than the displacement tolerance is skipped by the event
logic, missing a contribution to Phi of the order of the square root of its depth.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from formulation import fourier
from formulation.equations import Model
from formulation.errors import InputError, check_finite, check_int, check_positive
from formulation.summary import Regime, ResponseSummary

from .timedomain import SimulationOptions, _prepare, _record_orbit, _run, _System

_ARMIJO = 1e-4  # sufficient decrease of the backtracking line search
_MIN_STEP = 2.0 ** -12  # smallest line-search step before giving up
_REPEAT = 1e-6  # relative mismatch below which the orbit counts as repeating after fewer periods


@dataclass(frozen=True)
class ShootingOptions:
    """Settings of :func:`shoot` (validated when built).

    Parameters
    ----------
    tol : convergence test on the relative mismatch |P(y) - y|, in the scaled norm of
        :func:`simulation.simulate`'s Poincare test (max(|dx|, |dv| / w) relative to the larger
        of the state's size and the largest clearance transition). In (0, 1); it should stay
        well above the integrator's ``rtol``, which bounds how well P is known.
    max_iter : Newton steps allowed; 0 only evaluates the map and its monodromy at the start.
    simulation : integrator settings (method, rtol, atol); its steady-state fields are unused.
    record_samples : uniform samples per excitation period of the recorded orbit (>= 8).
    """

    tol: float = 1e-10
    max_iter: int = 20
    simulation: SimulationOptions = SimulationOptions()
    record_samples: int = 2048

    def __post_init__(self) -> None:
        tol = check_positive("tol", self.tol)
        if tol >= 1.0:
            raise InputError(f"tol must be in (0, 1) (got {tol:g})")
        object.__setattr__(self, "tol", tol)
        object.__setattr__(self, "max_iter", check_int("max_iter", self.max_iter, 0))
        if not isinstance(self.simulation, SimulationOptions):
            raise InputError("simulation must be a SimulationOptions")
        object.__setattr__(self, "record_samples",
                           check_int("record_samples", self.record_samples, 8))


@dataclass(frozen=True, eq=False)
class ShootingResult:
    """Periodic orbit (or the last Newton iterate) found by :func:`shoot`.

    ``state0`` = (x, v) at ``t0``; ``mismatch`` is its relative |P(y) - y| (see
    :class:`ShootingOptions`). ``monodromy`` is the Jacobian of the q-period map at ``state0``
    and ``multipliers`` its eigenvalues by decreasing modulus; ``stable`` means all inside the
    unit circle (meaningful when ``converged``). ``t``, ``x``, ``v`` and ``output`` sample one
    response period q T from ``t0`` uniformly (``record_samples`` per excitation period, end
    point excluded); when Newton did not converge they show the motion from the last iterate.
    ``summary`` is that of the primary output (``model.output_selector() @ x``), its extremes
    located as zero-velocity events as in :func:`simulation.simulate`.
    """

    omega: float
    q: int
    t0: float
    state0: np.ndarray
    converged: bool
    iterations: int
    mismatch: float
    message: str
    monodromy: np.ndarray
    multipliers: np.ndarray
    stable: bool
    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    output: np.ndarray
    summary: ResponseSummary
    coordinate_summaries: list[ResponseSummary]
    regime: Regime | None

    @property
    def max_multiplier(self) -> float:
        """Largest |Floquet multiplier|."""
        return float(np.abs(self.multipliers).max())

    def coefficients(self, harmonics: int = 12) -> np.ndarray:
        """Fourier coefficients [c0, c1, s1, ..., cH, sH] of the recorded primary output in
        harmonics of w / q, time from ``t0``: with t0 = 0 they compare directly with a
        harmonic-balance solution of sub-harmonic index q."""
        harmonics = check_int("harmonics", harmonics, 1)
        if self.output.size < 2 * harmonics + 1:
            raise InputError(f"harmonics must be <= {(self.output.size - 1) // 2} for "
                             f"{self.output.size} recorded samples (got {harmonics})")
        return fourier.project(self.output, harmonics)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: the orbit's facts, its multipliers as [re, im] pairs, and the summary."""
        s = self.summary
        out: dict[str, Any] = {
            "omega": float(self.omega), "q": int(self.q), "t0": float(self.t0),
            "state0": [float(v) for v in self.state0],
            "converged": bool(self.converged), "iterations": int(self.iterations),
            "mismatch": float(self.mismatch), "message": self.message,
            "multipliers": [[float(m.real), float(m.imag)] for m in self.multipliers],
            "max_multiplier": self.max_multiplier, "stable": bool(self.stable),
            **s.as_dict(),
            "regime": None if self.regime is None else self.regime.regime,
            "mean_stage": None if self.regime is None else self.regime.mean_stage,
        }
        if len(self.coordinate_summaries) > 1:
            out["dof_summaries"] = [c.as_dict() for c in self.coordinate_summaries]
        return out


def _check(model: Model, omega: float, state0: np.ndarray, q: int, t0: float,
           options: ShootingOptions) -> tuple[float, np.ndarray, int, float]:
    if not isinstance(options, ShootingOptions):
        raise InputError("options must be a ShootingOptions")
    if state0 is None:
        raise InputError(f"state0 must be 2 n = {2 * int(model.ndof)} finite numbers (x then v); "
                         "shooting needs a start near the orbit, e.g. an HBM solution's state()")
    omega, y = _prepare(model, omega, state0, options.simulation)
    return omega, y, check_int("q", q, 1), check_finite("t0", t0)


def _period_map(system: _System, y: np.ndarray, t0: float, q: int
                ) -> tuple[np.ndarray, np.ndarray]:
    run = _run(system, y, t0, t0 + q * system.period, False, None, variational=True)
    return run.state, run.jacobian


def monodromy(model: Model, omega: float, state0: np.ndarray, q: int = 1, t0: float = 0.0,
              options: ShootingOptions = ShootingOptions()) -> tuple[np.ndarray, np.ndarray]:
    """The q-period map and its Jacobian at ``state0``: (y(t0 + q T), Phi(t0 + q T, t0)).

    Phi comes from the variational equations (module docstring), not from differences; at a
    periodic state its eigenvalues are the Floquet multipliers. Only ``options.simulation`` is
    used.
    """
    omega, y, q, t0 = _check(model, omega, state0, q, t0, options)
    return _period_map(_System(model, omega, options.simulation), y, t0, q)


def shoot(model: Model, omega: float, state0: np.ndarray, q: int = 1, t0: float = 0.0,
          options: ShootingOptions = ShootingOptions()) -> ShootingResult:
    """Periodic orbit of period q 2 pi / omega through a state near ``state0`` at ``t0``.

    Parameters
    ----------
    model : any model of formulation.models / formulation.chain.
    omega : excitation angular frequency (rad/s, the model's time unit).
    state0 : (x, v) at t0, shape (2 n,); e.g. ``HBMSolution.state(t0)``.
    q : period of the sought orbit in excitation periods (>= 1).
    t0 : time of the Poincare section (the excitation phase is the model's at t0).
    options : see :class:`ShootingOptions`.

    Newton on F(y) = P(y) - y with the exact Jacobian Phi - I; each step is halved until the
    scaled residual max(|F_x|, |F_v| / w) decreases by the Armijo factor, so that a rough start
    (the map is only piecewise smooth) does not diverge. From a harmonic-balance state (a
    truncated series, a little off the orbit) it takes two or three steps. Stable and unstable
    orbits converge alike; Newton is in trouble only near a multiplier at +1 (a fold, where
    Phi - I is singular). Failure to converge is reported in ``converged`` and ``message``, not
    raised.

    Raises
    ------
    InputError : bad arguments (state size, non-finite values, q < 1, omega <= 0).
    RuntimeError : the integration from ``state0`` itself fails (e.g. stalled event location);
        a failing trial step later on only shortens the step.
    """
    omega, y, q, t0 = _check(model, omega, state0, q, t0, options)
    system = _System(model, omega, options.simulation)
    n, w = system.n, omega
    eye = np.eye(2 * n)
    size = lambda r: float(max(np.abs(r[:n]).max(), np.abs(r[n:]).max() / w))

    fy, Phi = _period_map(system, y, t0, q)
    mismatch, resid = system.change(fy, y), size(fy - y)
    iterations, failure = 0, None
    while mismatch > options.tol and iterations < options.max_iter:
        try:
            dy = np.linalg.solve(Phi - eye, y - fy)
        except np.linalg.LinAlgError:
            failure = "Phi - I is singular (a Floquet multiplier at +1: a fold of the branch)"
            break
        step, accepted = 1.0, False
        while step >= _MIN_STEP:
            z = y + step * dy
            try:
                fz, Pz = _period_map(system, z, t0, q)
            except RuntimeError:
                step *= 0.5
                continue
            rz = size(fz - z)
            if np.all(np.isfinite(fz)) and rz <= (1.0 - _ARMIJO * step) * resid:
                accepted = True
                break
            step *= 0.5
        iterations += 1
        if not accepted:
            failure = (f"the line search found no decrease of the mismatch along the Newton step "
                       f"(down to step {_MIN_STEP:g})")
            break
        y, fy, Phi, resid = z, fz, Pz, rz
        mismatch = system.change(fy, y)

    multipliers = np.linalg.eigvals(Phi)
    multipliers = multipliers[np.argsort(-np.abs(multipliers), kind="stable")]
    top = float(np.abs(multipliers).max())
    converged = mismatch <= options.tol
    orbit = _record_orbit(model, system, y, t0, q, options.record_samples)
    if converged:
        message = (f"periodic orbit of period {q} T found in {iterations} Newton step"
                   f"{'' if iterations == 1 else 's'} (relative mismatch {mismatch:.3g}); "
                   + (f"stable (largest |Floquet multiplier| {top:.6g})" if top < 1.0 else
                      f"unstable (largest |Floquet multiplier| {top:.6g})"))
        shorter = _shorter_period(system, orbit, y, t0, q)
        if shorter is not None:
            message += (f"; the orbit already repeats after {shorter} T, so its multipliers are "
                        f"those of the {shorter}-period orbit raised to the power {q // shorter}")
    else:
        failure = failure or f"no convergence within max_iter = {options.max_iter} Newton steps"
        message = (f"shooting did not converge: {failure} (relative mismatch {mismatch:.3g} > "
                   f"tol {options.tol:g})")
    return ShootingResult(omega, q, t0, y, converged, iterations, float(mismatch), message, Phi,
                          multipliers, top < 1.0, orbit.t, orbit.x, orbit.v, orbit.output,
                          orbit.summary, orbit.coordinate_summaries, orbit.regime)


def _shorter_period(system: _System, orbit: Any, y: np.ndarray, t0: float, q: int
                    ) -> int | None:
    """Smallest proper divisor p of q after which the orbit repeats, read off the recorded dense
    output (no extra integration), or None: a q >= 2 start from harmonic balance can collapse
    onto the period-1 orbit, and the result should say so."""
    for p in range(1, q):
        if q % p == 0 and system.change(orbit.trajectory(t0 + p * system.period), y) <= _REPEAT:
            return p
    return None


__all__ = ["ShootingOptions", "ShootingResult", "shoot", "monodromy"]
