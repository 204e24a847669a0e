"""Stability of one harmonic-balance solution by Hill's method (Eqs. 25-27), for users of the
single-frequency solve; the frequency-response continuation computes the same along its curves
(reusing the corrector's Jacobian)."""

from __future__ import annotations

import numpy as np

from continuation.floquet import FloquetResult, floquet
from formulation.equations import numeric_equations
from formulation.residual import build_residual
from formulation.solution import HBMSolution


def hill_matrices(solution: HBMSolution
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """(Delta0, Delta1, Delta2, nu, tr(M^-1 C)) of a solution: Hill's matrices (Eq. 27) from
    the symbolic linearisation, the base frequency w / q and the damping trace of Liouville's
    check."""
    hb = build_residual(solution.model, solution.settings)
    p = hb.parameter_vector(solution.model)
    D0, D1, D2 = (m.full() for m in hb.hill(solution.coefficients.ravel(), solution.omega, p))
    eq = numeric_equations(solution.model)
    return D0, D1, D2, solution.omega / solution.q, float(np.trace(np.linalg.solve(eq.M, eq.C)))


def hill_floquet(solution: HBMSolution) -> FloquetResult:
    """Floquet exponents and multipliers (over the response period q 2 pi / w) of a solution,
    from the quadratic eigenvalue problem of its variational equation."""
    D0, D1, D2, nu, trace = hill_matrices(solution)
    return floquet(D0, D1, D2, solution.model.ndof, solution.settings.harmonics, nu, trace)
