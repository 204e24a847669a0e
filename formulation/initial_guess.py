"""Default initial guesses: the linear stage in which the mean point sits (caption of Fig. 2).

For Eq. (6) the mean point is delta_m = F_m/alpha when it stays in the first stage
(F_m <= alpha b) and delta_m = F_m + (1 - alpha) b in the second; the harmonic part is the linear
response with the stiffness of that stage. For chains the same is done element by element: the
static equilibrium of the piecewise-linear system is the minimum of its convex potential, and
the harmonic response uses the stiffness of the stages it sits in.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.optimize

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


@lru_cache(maxsize=64)
def mean_point(model: Model) -> tuple[np.ndarray, tuple[int, ...]]:
    """:func:`static_equilibrium` of a model, computed once per model (values included)."""
    x, stages = static_equilibrium(numeric_equations(model))
    x.setflags(write=False)
    return x, tuple(stages)


def static_equilibrium(eq: NumericEquations) -> tuple[np.ndarray, list[int]]:
    """Mean point x_m of K x + sum_e B_e K_e f_e(w_e x) = T_m, and the stages it sits in.

    f_e is monotone (alpha >= 0), so the statics are the minimum of the convex potential
    V = x'Kx/2 + sum_e K_e Phi_e(w_e x) - T_m'x with Phi_e' = f_e; the minimiser is then
    polished by solving the linear system of the stages it sits in. For Eq. (6) this is the
    caption of Fig. 2: delta_m = F_m/alpha inside the first stage, else F_m + (1 - alpha) b,
    and for alpha = 0 a load always closes the clearance.
    """
    def potential(x: np.ndarray) -> tuple[float, np.ndarray]:
        v = 0.5 * x @ eq.K @ x - eq.mean_load @ x
        g = eq.K @ x - eq.mean_load
        for c in eq.couplings:
            u = float(c.selector @ x)
            v += c.stiffness * c.clearance.potential(u)
            g = g + c.stiffness * float(c.clearance.force(u)) * c.direction
        return v, g

    # K is symmetric for chains and sdof models; the potential exists because the couplings
    # act along their own selectors (direction = selector up to the mass-weighted reduction).
    res = scipy.optimize.minimize(potential, np.zeros(eq.ndof), jac=True, method="BFGS",
                                  options={"gtol": 1e-14, "maxiter": 500})
    x = res.x
    stages = [c.clearance.stage(float(c.selector @ x)) for c in eq.couplings]
    K, offset = _stage_system(eq, stages)
    polished = np.linalg.lstsq(K, eq.mean_load - offset, rcond=None)[0]
    if [c.clearance.stage(float(c.selector @ polished)) for c in eq.couplings] == stages and \
            np.allclose(K @ polished, eq.mean_load - offset, rtol=1e-10, atol=1e-14):
        x = polished
    return x, stages


def linear_guess(model: Model, omega: float, settings: HBSettings) -> np.ndarray:
    """Coefficient vector (dof-major) of the linear-stage response at excitation frequency omega."""
    eq = numeric_equations(model)
    x_m, stages = mean_point(model)
    K, _ = _stage_system(eq, list(stages))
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
    scale = max([c.clearance.gap_scale for c in eq.couplings] + [1e-3])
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
