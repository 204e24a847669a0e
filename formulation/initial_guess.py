"""Default initial guesses: the linear stage in which the mean point sits (caption of Fig. 2).

For Eq. (6) the mean point is delta_m = F_m/alpha when it stays in the first stage
(F_m <= alpha b) and delta_m = F_m + (1 - alpha) b in the second; the harmonic part is the linear
response with the stiffness of that stage. For chains the same is done element by element: the
static equilibrium of the piecewise-linear system is found by iterating on the stages, and the
harmonic response uses the stiffness of the stages found.
"""

from __future__ import annotations

import numpy as np

from .equations import Model, NumericEquations, numeric_equations
from .residual import HBSettings


def _stage_system(eq: NumericEquations, stages: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness matrix and offset torque of the linear law in the given stages."""
    K = eq.K.copy()
    offset = np.zeros(eq.ndof)
    for c, s in zip(eq.couplings, stages):
        slope, off = c.clearance.stage_law(s)
        K += c.stiffness * slope * np.outer(c.direction, c.selector)
        offset += c.stiffness * off * c.direction
    return K, offset


def static_equilibrium(eq: NumericEquations) -> tuple[np.ndarray, list[int]]:
    """Mean point x_m of K x + sum_e B_e K_e f_e(w_e x) = T_m, and the stages it sits in."""
    stages = [0] * len(eq.couplings)
    seen = []
    x = np.zeros(eq.ndof)
    for _ in range(4 * len(stages) + 8):
        K, offset = _stage_system(eq, stages)
        x = np.linalg.lstsq(K, eq.mean_load - offset, rcond=None)[0]
        new = [c.clearance.stage(float(c.selector @ x)) for c in eq.couplings]
        if new == stages:
            break
        if new in seen:  # a cycle between stage sets: keep the last consistent attempt
            break
        seen.append(stages)
        stages = new
    return x, stages


def linear_guess(model: Model, omega: float, settings: HBSettings) -> np.ndarray:
    """Coefficient vector (dof-major) of the linear-stage response at excitation frequency omega."""
    eq = numeric_equations(model)
    x_m, stages = static_equilibrium(eq)
    K, _ = _stage_system(eq, stages)
    size, q = settings.size, settings.subharmonic
    A = np.zeros((size, eq.ndof))
    A[0] = x_m
    for order, a, b in eq.harmonics:
        w = order * omega
        Z = K - w**2 * eq.M + 1j * w * eq.C
        # load a cos + b sin = Re[(a - i b) e^{i w t}] and x = Re[X e^{i w t}] = Re X cos - Im X sin
        X = np.linalg.lstsq(Z, a - 1j * b, rcond=None)[0]
        k = order * q
        A[2 * k - 1] = X.real
        A[2 * k] = -X.imag
    return A.T.ravel()


def subharmonic_seeds(model: Model, guess: np.ndarray, settings: HBSettings) -> list[np.ndarray]:
    """Guesses with a component at the base frequency w/q added, for q >= 2.

    Started from the period-1 guess alone Newton stays on the period-1 solution (its
    sub-harmonic coefficients are a fixed point at zero), so the sub-harmonic motion is seeded
    with amplitudes of the order of the transitions and phases around the circle.
    """
    if settings.subharmonic < 2:
        return []
    eq = numeric_equations(model)
    size = settings.size
    scale = max([max(c.b_plus, c.b_minus) for c in eq.couplings] + [1e-3])
    selector = model.output_selector()
    direction = selector / float(selector @ selector)
    seeds = []
    for amplitude in (1.0, 0.5, 2.0):
        for phase in np.arange(8) * np.pi / 4:
            A = guess.reshape(eq.ndof, size).copy()
            A[:, 1] += amplitude * scale * np.cos(phase) * direction
            A[:, 2] += amplitude * scale * np.sin(phase) * direction
            seeds.append(A.ravel())
    return seeds
