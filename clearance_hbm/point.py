"""Solve the harmonic balance at one frequency: residual -> Newton -> solution object."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from continuation.newton import NewtonOptions, NewtonSolver
from formulation.equations import Model
from formulation.errors import InputError
from formulation.initial_guess import linear_guess, subharmonic_seeds
from formulation.residual import HarmonicBalance, HBSettings, build_residual
from formulation.solution import HBMSolution

_SOLVERS: dict[tuple[int, NewtonOptions], NewtonSolver] = {}


def _solver(hb: HarmonicBalance, options: NewtonOptions) -> NewtonSolver:
    key = (id(hb), options)
    if key not in _SOLVERS:
        _SOLVERS[key] = NewtonSolver(hb.scaled, options)
    return _SOLVERS[key]


@dataclass(frozen=True)
class PointOptions:
    """newton : solver options. min_subharmonic_content : share of the amplitude outside the
    multiples of q above which a q >= 2 solution counts as a genuine sub-harmonic."""

    newton: NewtonOptions = NewtonOptions()
    min_subharmonic_content: float = 1e-4


def solve_point(model: Model, omega: float, settings: HBSettings = HBSettings(),
                options: PointOptions = PointOptions(),
                initial: np.ndarray | None = None) -> HBMSolution:
    """Periodic response at excitation frequency ``omega`` (rad/s) by Newton-Raphson.

    Without ``initial`` the guess is the linear stage of the mean point
    (:func:`formulation.initial_guess.linear_guess`); for q >= 2 seeded guesses are tried until
    one converges to a genuine sub-harmonic, else the period-1 solution is returned with a
    message saying so.
    """
    if not (isinstance(omega, (int, float)) and math.isfinite(omega) and omega > 0):
        raise InputError(f"omega must be a finite number > 0 (got {omega!r})")
    hb = build_residual(model, settings)
    p = hb.parameter_vector(model)
    wps = np.concatenate([[omega], p, [hb.residual_scale(p)]])
    solver = _solver(hb, options.newton)
    if initial is not None:
        initial = np.asarray(initial, dtype=float).ravel()
        if initial.size != hb.nvar:
            raise InputError(f"initial guess must have {hb.nvar} entries (got {initial.size})")
        guesses = [initial]
    else:
        base = linear_guess(model, omega, settings)
        guesses = subharmonic_seeds(model, base, settings) + [base]
    # Seeds are cheap tries: only the last guess gets the (slower) fallback methods.
    quick = _solver(hb, replace(options.newton, fallback=False))

    best = None
    iterations = 0
    for k, guess in enumerate(guesses):
        res = (solver if k == len(guesses) - 1 else quick).solve(guess, wps)
        iterations += res.iterations
        sol = HBMSolution(model, settings, float(omega), hb.coefficients(res.x), res.converged,
                          iterations, res.residual_norm, res.method, "; ".join(res.attempts))
        if res.converged and (settings.subharmonic == 1 or initial is not None
                              or sol.subharmonic_content() >= options.min_subharmonic_content):
            return sol
        if best is None or (res.converged and not best.converged) or \
                (res.converged == best.converged and res.residual_norm < best.residual_norm):
            best = sol
    assert best is not None
    if best.converged and settings.subharmonic > 1:
        best.message = (f"no genuine period-{settings.subharmonic} solution found from "
                        f"{len(guesses)} guesses; this is the period-1 solution")
    return best
