"""CasADi's Jacobians of the residual against central finite differences (tests only)."""

import numpy as np
import pytest

from formulation import (Clearance, ClearanceSpring, Damper, Excitation, HBSettings, SdofModel,
                         Spring, Torque, TorsionalChain, build_residual)
from formulation.cases import clutch_rig, fig14


def central(f, x, h):
    x = np.asarray(x, dtype=float)
    h = np.broadcast_to(np.asarray(h, dtype=float), x.shape)
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h[i]
        cols.append((f(x + e) - f(x - e)) / (2 * h[i]))
    return np.column_stack(cols)


def point(hb, model, rng, amplitude):
    a = rng.normal(size=hb.nvar) * amplitude / (1 + np.arange(hb.nvar) % hb.settings.size)
    return a, hb.parameter_vector(model)


MODELS = {
    "fig14-exact": (fig14(), 0.3, 0.7),
    "smoothed": (SdofModel(1.0, 0.05, 1.0, Clearance(0.2, 0.15, 0.1, sharpness=60.0),
                           Excitation.single(0.05, 0.02)), 0.3, 0.8),
    "clutch-rig": (clutch_rig(), 0.02, 2 * np.pi * 15),
    "two-clearance-chain": (TorsionalChain(
        (1.0, 0.5, 2.0),
        (ClearanceSpring(0, 1, 1.0, Clearance(0.2, 0.15, 0.1)), Damper(0, 1, 0.06),
         ClearanceSpring(1, 2, 3.0, Clearance.symmetric(0.0, 0.05)), Spring(2, None, 0.5)),
        (Torque(0, Excitation.single(0.05, 0.04)),)), 0.2, 0.9),
}


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("q", [1, 2])
def test_jacobians_match_finite_differences(name, q):
    model, amplitude, omega = MODELS[name]
    hb = build_residual(model, HBSettings(8, 256, q))
    rng = np.random.default_rng(3)
    a, p = point(hb, model, rng, amplitude)
    R, Ja, Jw, Jp = (np.asarray(v) for v in hb.RJp(a, omega, p))
    fa = lambda x: np.asarray(hb.R(x, omega, p)).ravel()
    fw = lambda x: np.asarray(hb.R(a, x[0], p)).ravel()
    fp = lambda x: np.asarray(hb.R(a, omega, x)).ravel()
    h = 1e-7 * amplitude
    scale = max(1.0, np.abs(Ja).max())
    assert np.allclose(Ja, central(fa, a, h), atol=1e-6 * scale)
    assert np.allclose(Jw, central(fw, [omega], 1e-7 * omega), atol=1e-6 * max(1, np.abs(Jw).max()))
    assert np.allclose(Jp, central(fp, p, 1e-7 * np.maximum(np.abs(p), 1e-3)),
                       atol=1e-5 * max(1, np.abs(Jp).max()))
    # the RJ function used by Newton returns the same derivatives
    R2, Ja2, Jw2 = (np.asarray(v) for v in hb.RJ(a, omega, p))
    assert np.array_equal(Ja, Ja2) and np.array_equal(Jw, Jw2) and np.array_equal(R, R2)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_solver_jacobian_matches_finite_differences(name):
    """The (dR/da, R) Function handed to the rootfinder, scaled and with the homotopy factor."""
    model, amplitude, omega = MODELS[name]
    hb = build_residual(model, HBSettings(8, 256, 1))
    a, p = point(hb, model, np.random.default_rng(5), amplitude)
    wps = hb.solver_parameters(omega, p, 0.6)
    J, R = (np.asarray(v) for v in hb.scaled_jacobian(a, wps))
    f = lambda x: np.asarray(hb.scaled(x, wps)).ravel()
    assert np.allclose(R.ravel(), f(a), atol=1e-14)
    assert np.allclose(J, central(f, a, 1e-7 * amplitude), atol=1e-6 * max(1, np.abs(J).max()))
