"""The reduced model (Eq. 5) against the full semi-definite 2-dof model (Eq. 4)."""

import numpy as np
from scipy.integrate import solve_ivp

from clearance_hbm.point import solve_point
from formulation import Clearance, Excitation, TwoDofModel

# Fig. 14's normalised case written as a 2-dof system: I = I1 I2/(I1+I2) = 1, F_p = T_p/I1.
TWO = TwoDofModel(I1=2.0, I2=2.0, C=0.05, K=1.0, clearance=Clearance.symmetric(0.25, 0.1745),
                  excitation=Excitation.single(0.05, 0.02))


def test_reduction_matches_chain_harmonic_balance():
    omega = 0.9
    reduced = solve_point(TWO.reduce(), omega)
    full = solve_point(TWO.to_chain(), omega)
    assert reduced.converged and full.converged
    assert np.allclose(reduced.output_coefficients, full.output_coefficients, atol=1e-12)


def test_reduced_hbm_matches_full_absolute_simulation():
    """Integrate Eq. (4) in absolute angles th1, th2 (rigid-body motion included) and compare
    th1 - th2 with the reduced model's harmonic-balance solution."""
    omega = 0.9
    sol = solve_point(TWO.reduce(), omega)
    I1, I2, C, K, Tm, Tp = 2.0, 2.0, 0.05, 1.0, 0.05, 0.02
    law = TWO.clearance

    def rhs(t, y):
        th1, th2, v1, v2 = y
        torque = C * (v1 - v2) + K * law.force(th1 - th2)
        return [v1, v2, (Tm + Tp * np.sin(omega * t) - torque) / I1, (torque - Tm) / I2]

    d0, v0 = sol.state(0.0)
    # any rigid-body motion may be superposed; give it a drift to show it does not matter
    y0 = [0.3 + I2 / (I1 + I2) * d0, 0.3 - I1 / (I1 + I2) * d0,
          0.1 + I2 / (I1 + I2) * v0, 0.1 - I1 / (I1 + I2) * v0]
    T = 2 * np.pi / omega
    t_eval = np.linspace(20 * T, 21 * T, 400)
    res = solve_ivp(rhs, (0, 21 * T), y0, method="DOP853", rtol=1e-11, atol=1e-12,
                    t_eval=t_eval, max_step=T / 200)
    delta = res.y[0] - res.y[1]
    assert np.max(np.abs(delta - sol.evaluate(t_eval))) < 1e-4


def test_two_dof_model_is_a_model():
    """The 2-dof dataclass can be solved directly, changed by parameter name, and its
    reference frequency is that of the reduced model."""
    assert np.isclose(TWO.reference_frequency(), TWO.reduce().reference_frequency())
    assert np.isclose(TWO.reference_frequency(), TWO.to_chain().reference_frequency())
    direct = solve_point(TWO, 0.9)
    assert np.allclose(direct.output_coefficients, solve_point(TWO.reduce(), 0.9)
                       .output_coefficients, atol=1e-12)
    changed = TWO.with_parameters(**{"clutch.b": 0.2, "I2": 3.0, "drag.Tm": -0.04})
    assert isinstance(changed, TwoDofModel)
    assert (changed.clearance.b_plus, changed.I2, changed.drag_torque) == (0.2, 3.0, 0.04)
