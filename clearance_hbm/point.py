"""Solve the harmonic balance at one frequency: residual -> Newton -> solution object."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from continuation.newton import NewtonOptions, NewtonResult, NewtonSolver
from continuation.problem import REACHED_BOUND, ContinuationOptions, ContinuationProblem
from continuation.pseudo_arclength import PseudoArclength
from formulation import fourier
from formulation.cache import BoundedCache
from formulation.equations import Model, numeric_equations
from formulation.errors import InputError, is_real
from formulation.initial_guess import linear_guess, mean_point, subharmonic_seeds
from formulation.residual import HarmonicBalance, HBSettings, build_residual
from formulation.solution import HBMSolution

#: Newton solvers per residual (keyed by its structure key, not by object identity) and options;
#: bounded like the residual cache it sits on
_SOLVERS: "BoundedCache[NewtonSolver]" = BoundedCache(32)

#: the amplitude homotopy's steps: the excitation factor lam and unscaled coefficients
HOMOTOPY = ContinuationOptions(step=0.05, min_step=1e-5, max_step=0.5, max_corrections=12,
                               max_points=2000)


def _solver(hb: HarmonicBalance, options: NewtonOptions) -> NewtonSolver:
    key = (getattr(hb, "key", None) or id(hb), options)
    return _SOLVERS.get(key, lambda: NewtonSolver(hb.scaled, options, hb.scaled_jacobian))


def _homotopy_residual(hb: HarmonicBalance, wps0: np.ndarray):
    """(x, lam) -> R / s and [dR/dx, dR/dlam] / s at fixed w and p. lam scales the harmonic
    excitation, which enters R linearly and alone: dR/dlam = R(0, 1) - R(0, 0), a constant."""
    one = wps0.copy()
    one[-1] = 1.0
    zero = np.zeros(hb.nvar)
    dlam = (np.asarray(hb.scaled(zero, one), dtype=float)
            - np.asarray(hb.scaled(zero, wps0), dtype=float)).ravel()

    def evaluate(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        wps = wps0.copy()
        wps[-1] = y[-1]
        J, r = hb.scaled_jacobian(y[:-1], wps)
        return np.asarray(r, dtype=float).ravel(), np.column_stack([np.asarray(J, float), dlam])
    return evaluate


def amplitude_homotopy(model: Model, hb: HarmonicBalance, omega: float, p: np.ndarray,
                       start: np.ndarray, options: ContinuationOptions = HOMOTOPY
                       ) -> NewtonResult:
    """From the static equilibrium (no harmonic excitation, lam = 0) to the full excitation
    (lam = 1) by pseudo-arc-length continuation in lam (the package's one engine), through any
    folds in the amplitude.

    With only odd excitation orders, lam = -1 is the same problem half an excitation period
    later, so a path that turns back and reaches lam = -1 is as good: the solution is shifted.
    Otherwise the path is abandoned there.
    """
    wps0 = hb.solver_parameters(omega, p, 0.0)
    orders = [order for order, _, _ in numeric_equations(model).harmonics]
    odd = all(order % 2 == 1 for order in orders)
    problem = ContinuationProblem(_homotopy_residual(hb, wps0), np.ones(hb.nvar + 1),
                                  bounds={-1: (-1.0, 1.0)}, names={-1: "lam"})
    engine = PseudoArclength(problem, options)
    # the static equilibrium start: correct it at lam = 0 first (it is a guess)
    y0 = engine.correct_fixed(np.append(np.asarray(start, float), 0.0))
    if y0 is None:
        return NewtonResult(np.asarray(start, float), False, engine.evaluations, float("inf"),
                            "amplitude-homotopy", "the static equilibrium did not converge")
    path = engine.run(y0[0], direction=1.0)
    last = path.points[-1] if path.points else None
    reached = path.status == REACHED_BOUND and last is not None and (
        last.y[-1] == 1.0 or (odd and last.y[-1] == -1.0))
    x = last.y[:-1] if last is not None else np.asarray(start, float)
    if reached and last.y[-1] < 0:
        x = _half_period_shift(x, hb)
    message = "reached the end of the path" if reached else path.message or path.status
    return NewtonResult(x, reached, path.evaluations + y0[1],
                        last.residual if reached else float("inf"), "amplitude-homotopy",
                        message)


@dataclass(frozen=True)
class PointOptions:
    """Options of :func:`solve_point`.

    newton : solver options. homotopy : the excitation-amplitude homotopy tried when Newton from
    the linear guess fails (None: not tried). simulation_guess : then start Newton from the
    Fourier coefficients of a simulated steady state, if it has period q (slower, about a
    second, but it finds the stable orbit the other guesses can miss). min_subharmonic_content :
    share of the amplitude outside the multiples of q above which a q >= 2 solution counts as a
    genuine sub-harmonic."""

    newton: NewtonOptions = NewtonOptions()
    homotopy: ContinuationOptions | None = HOMOTOPY
    simulation_guess: bool = True
    min_subharmonic_content: float = 1e-4

    def __post_init__(self) -> None:
        if not isinstance(self.newton, NewtonOptions):
            raise InputError(f"newton must be a NewtonOptions (got {self.newton!r})")
        if self.homotopy is not None and not isinstance(self.homotopy, ContinuationOptions):
            raise InputError(f"homotopy must be a ContinuationOptions or None (got "
                             f"{self.homotopy!r})")
        if not isinstance(self.simulation_guess, (bool, np.bool_)):
            raise InputError(f"simulation_guess must be True or False (got "
                             f"{self.simulation_guess!r})")


def solve_point(model: Model, omega: float, settings: HBSettings = HBSettings(),
                options: PointOptions = PointOptions(),
                initial: np.ndarray | None = None) -> HBMSolution:
    """Periodic response at excitation frequency ``omega`` (rad/s) by Newton-Raphson.

    Tries, in order: Newton (CasADi rootfinder) from ``initial`` or from the linear stage of the
    mean point (:func:`formulation.initial_guess.linear_guess`); for q >= 2 first from seeded
    sub-harmonic guesses, keeping the first genuine sub-harmonic; a homotopy in the excitation
    amplitude from the static equilibrium; the Fourier coefficients of a simulated steady state;
    and last IPOPT least squares. The result's message lists the attempts.
    """
    if not isinstance(model, Model):
        raise InputError(f"model must be a model object (got {model!r})")
    if not isinstance(settings, HBSettings):
        raise InputError(f"settings must be an HBSettings (got {settings!r})")
    if not isinstance(options, PointOptions):
        raise InputError(f"options must be a PointOptions (got {options!r})")
    if not is_real(omega) or not math.isfinite(omega) or omega <= 0:
        raise InputError(f"omega must be a finite number > 0 (got {omega!r})")
    hb = build_residual(model, settings)
    p = hb.parameter_vector(model)
    wps = hb.solver_parameters(float(omega), p)
    quick = _solver(hb, replace(options.newton, fallback=False))
    q = settings.subharmonic
    attempts: list[str] = []
    iterations = 0
    best: HBMSolution | None = None

    def record(res, how: str) -> HBMSolution:
        nonlocal iterations, best
        iterations += res.iterations
        attempts.append(f"{how}: {res.method} {'converged' if res.converged else res.message}")
        sol = HBMSolution(model, settings, float(omega), hb.coefficients(res.x), res.converged,
                          iterations, res.residual_norm, res.method)
        if best is None or (sol.converged and not best.converged) or (
                sol.converged == best.converged and sol.residual_norm < best.residual_norm):
            best = sol
        return sol

    def genuine(sol: HBMSolution) -> bool:
        return sol.converged and (q == 1 or sol.subharmonic_content()
                                  >= options.min_subharmonic_content)

    def finish(sol: HBMSolution) -> HBMSolution:
        if sol.converged and not genuine(sol):
            sol.note = f"no genuine period-{q} solution found; this is the period-1 solution"
        sol.iterations = iterations
        sol.message = "; ".join(([sol.note] if sol.note else []) + attempts)
        return sol

    if initial is not None:
        try:
            initial = np.asarray(initial, dtype=float).ravel()
        except (TypeError, ValueError):
            raise InputError(f"initial must be an array of numbers (got {initial!r})") from None
        if not np.all(np.isfinite(initial)):
            raise InputError("initial must be finite")
        if initial.size != hb.nvar:
            raise InputError(f"initial guess must have {hb.nvar} entries (got {initial.size})")
        sol = record(_solver(hb, options.newton).solve(initial, wps), "given guess")
        return finish(sol)

    base = linear_guess(model, float(omega), settings)
    for k, seed in enumerate(subharmonic_seeds(model, base, settings)):
        sol = record(quick.solve(seed, wps), f"sub-harmonic seed {k + 1}")
        if genuine(sol):
            return finish(sol)
    sol = record(quick.solve(base, wps), "linear guess")
    if sol.converged:
        return finish(sol)
    if options.homotopy is not None:
        start = np.zeros((model.ndof, settings.size))
        start[:, 0] = mean_point(model)[0]
        sol = record(amplitude_homotopy(model, hb, float(omega), p, start.ravel(),
                                        options.homotopy), "amplitude homotopy")
        if sol.converged:
            return finish(sol)
    if options.simulation_guess:
        guess = simulated_guess(model, float(omega), settings)
        if guess is not None:
            sol = record(quick.solve(guess, wps), "simulated steady state")
            if sol.converged:
                return finish(sol)
    if options.newton.fallback:
        sol = record(_solver(hb, options.newton).solve(base, wps), "fallbacks")
        if sol.converged:
            return finish(sol)
    assert best is not None
    return finish(best)


def simulated_guess(model: Model, omega: float, settings: HBSettings) -> np.ndarray | None:
    """Coefficients of the steady state reached by time integration from rest, if its period is
    q excitation periods (else None)."""
    from simulation import SimulationOptions, simulate

    sim = simulate(model, omega, options=SimulationOptions(max_periods=1000))
    if sim.period != settings.subharmonic:
        return None
    return fourier.project(sim.x, settings.harmonics).ravel()


def _half_period_shift(x: np.ndarray, hb: HarmonicBalance) -> np.ndarray:
    """Coefficients of x(t + pi/w): harmonic k of w/q turns by k pi/q."""
    q, H = hb.settings.subharmonic, hb.settings.harmonics
    A = hb.coefficients(x).copy()
    for k in range(1, H + 1):
        c, s = A[:, 2 * k - 1].copy(), A[:, 2 * k].copy()
        ang = k * np.pi / q
        A[:, 2 * k - 1] = c * np.cos(ang) + s * np.sin(ang)
        A[:, 2 * k] = -c * np.sin(ang) + s * np.cos(ang)
    return A.ravel()

