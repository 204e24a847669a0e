"""Hill stability of one solution against the exact linear multipliers."""

import math

import numpy as np

from clearance_hbm.point import solve_point
from clearance_hbm.stability import hill_floquet
from formulation.models import SdofModel
from formulation.residual import HBSettings


def test_linear_solution_multipliers_are_exact():
    zeta, w = 0.05, 0.7
    model = SdofModel.normalised(zeta=zeta, alpha=1.0, b=0.1, Fm=0.1, Fp=0.02)
    sol = solve_point(model, w, HBSettings(6, 256))
    T = 2 * math.pi / w
    lam = -zeta + 1j * math.sqrt(1 - zeta ** 2)
    expected = np.exp(np.array([lam, lam.conjugate()]) * T)
    got = hill_floquet(sol).multipliers
    np.testing.assert_allclose(sorted(got, key=lambda m: m.imag), sorted(expected,
                               key=lambda m: m.imag), atol=1e-8)
