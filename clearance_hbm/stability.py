"""Stability of one harmonic-balance solution by Hill's method (Eqs. 25-27), for users of the
single-frequency solve; the frequency-response continuation computes the same along its curves
(reusing the corrector's Jacobian)."""

from __future__ import annotations

import numpy as np

from continuation.floquet import FloquetResult, floquet
from formulation.equations import numeric_equations
from formulation.residual import build_residual
from formulation.solution import HBMSolution


def hill_floquet(solution: HBMSolution) -> FloquetResult:
    """Floquet exponents and multipliers (over the response period q 2 pi / w) of a solution,
    from the quadratic eigenvalue problem of its variational equation."""
    hb = build_residual(solution.model, solution.settings)
    p = hb.parameter_vector(solution.model)
    D0, D1, D2 = (m.full() for m in hb.hill(solution.coefficients.ravel(), solution.omega, p))
    eq = numeric_equations(solution.model)
    return floquet(D0, D1, D2, solution.model.ndof, solution.settings.harmonics,
                   solution.omega / solution.q, float(np.trace(np.linalg.solve(eq.M, eq.C))))
