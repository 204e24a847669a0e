"""Model construction, validation, parameters and TOML loading."""

import math
from pathlib import Path

import numpy as np
import pytest

from formulation import (Clearance, ClearanceSpring, Damper, Excitation, Harmonic, InputError,
                         SdofModel, Spring, Torque, TorsionalChain, TwoDofModel, numeric_equations)
from formulation.cases import CASES, clutch_rig, get_case
from formulation.model_io import load_model, model_from_dict

EXAMPLES = Path(__file__).resolve().parents[1] / "clearance_hbm" / "examples"


def test_clearance_law_is_eq1():
    c = Clearance.symmetric(0.25, 0.2)
    d = np.array([-0.5, -0.2, -0.1, 0.0, 0.1, 0.2, 0.5])
    expected = np.where(d > 0.2, d - 0.75 * 0.2, np.where(d < -0.2, d + 0.75 * 0.2, 0.25 * d))
    assert np.allclose(c.force(d), expected, atol=1e-15)
    # last line of Eq. (1)
    assert np.allclose(c.force(d), d + 0.75 * (np.abs(d - 0.2) - np.abs(d + 0.2)) / 2, atol=1e-15)


def test_asymmetric_clearance_stages():
    c = Clearance(0.1, 0.3, 0.05)
    assert c.stage(0.31) == 1 and c.stage(-0.06) == -1 and c.stage(0.0) == 0
    for d in (-0.4, -0.02, 0.2, 0.5):
        slope, offset = c.stage_law(c.stage(d))
        assert math.isclose(c.force(d), slope * d + offset, abs_tol=1e-15)
        assert math.isclose(c.slope(d), slope)


def test_smoothed_law_tends_to_exact():
    d = np.linspace(-1, 1, 101)
    exact = Clearance.symmetric(0.2, 0.3).force(d)
    errs = [np.max(np.abs(Clearance.symmetric(0.2, 0.3, s).force(d) - exact))
            for s in (10, 100, 1000)]
    assert errs[0] > errs[1] > errs[2] and errs[2] < 1e-3


@pytest.mark.parametrize("build, message", [
    (lambda: Clearance.symmetric(-1, 0.1), "alpha must be >= 0"),
    (lambda: Clearance.symmetric(0.2, 0), "b must be > 0"),
    (lambda: Clearance(0.2, 0.1, -0.1), "b_minus must be > 0"),
    (lambda: Clearance.symmetric(0.2, float("nan")), "b must be a finite number"),
    (lambda: SdofModel(0, 0.1, 1, Clearance.symmetric(0.2, 0.1)), "I must be > 0"),
    (lambda: SdofModel(1, -0.1, 1, Clearance.symmetric(0.2, 0.1)), "C must be >= 0"),
    (lambda: SdofModel(1, 0.1, float("inf"), Clearance.symmetric(0.2, 0.1)), "K must be a finite"),
    (lambda: Excitation(0.1, (Harmonic(1, 1), Harmonic(2, 1))), "distinct"),
    (lambda: Harmonic(1.0, 0), "harmonic order must be an integer >= 1"),
    (lambda: TorsionalChain((1.0, 1.0), (Spring(0, 0, 1.0),)), "itself"),
    (lambda: TorsionalChain((1.0, 1.0), (Spring(0, 2, 1.0),)), "inertia index"),
    (lambda: TorsionalChain((1.0, 1.0, 1.0), (Spring(0, 1, 1.0),)), "joined"),
    (lambda: TorsionalChain((1.0, 1.0), (Spring(0, 1, 1.0, name="x"), Damper(0, 1, 1.0, name="x"))),
     "unique"),
])
def test_bad_input_is_named(build, message):
    with pytest.raises(InputError, match=message):
        build()


def test_normalised_constructor():
    m = SdofModel.normalised(zeta=0.025, alpha=0.25, b=0.1745, Fm=0.05, Fp=0.01, K=4.0, I=2.0)
    assert math.isclose(m.C, 2 * 0.025 * math.sqrt(8.0))
    assert m.excitation.mean == 0.1 and m.excitation.harmonics[0].amplitude == 0.02
    assert math.isclose(m.reference_frequency(), math.sqrt(2.0))


def test_with_parameters_round_trip():
    m = get_case("fig14")
    m2 = m.with_parameters(b=0.2, alpha=0.1, Tp=0.02)
    assert m2.clearance.b_plus == 0.2 and m2.clearance.alpha == 0.1
    assert m2.excitation.harmonics[0].amplitude == 0.02
    with pytest.raises(InputError, match="unknown parameter"):
        m.with_parameters(beta=1.0)
    rig = clutch_rig().with_parameters(**{"clutch.b": 0.02, "spline.k": 1e4})
    assert rig.parameters()["clutch.b"] == 0.02 and rig.parameters()["spline.k"] == 1e4


def test_two_dof_reduction_eq5():
    two = TwoDofModel(3.0, 1.0, 0.2, 2.0, Clearance.symmetric(0.3, 0.1),
                      Excitation.single(0.6, 0.9))
    red = two.reduce()
    I = 3.0 / 4.0
    assert math.isclose(red.I, I)
    assert math.isclose(red.excitation.mean, 0.6)  # F_m = T_m / I  <=>  I F_m = T_m
    assert math.isclose(red.excitation.harmonics[0].amplitude, I * 0.9 / 3.0)  # F_p = T_p / I1
    chain = numeric_equations(two.to_chain())
    sdof = numeric_equations(red)
    assert np.allclose(chain.M, sdof.M) and np.allclose(chain.mean_load, sdof.mean_load)
    assert np.allclose(chain.harmonics[0][2], sdof.harmonics[0][2])


def test_grounded_and_semidefinite_chains():
    grounded = TorsionalChain((1.0, 2.0), (Spring(0, None, 3.0), ClearanceSpring(
        0, 1, 1.0, Clearance.symmetric(0.2, 0.1))), (Torque(1, Excitation.single(0.0, 1.0)),))
    assert grounded.ndof == 2 and grounded.dof_names == ("J0", "J1")
    assert np.allclose(grounded.output_selector(), [1.0, -1.0])
    semi = TorsionalChain((1.0, 2.0, 3.0), (
        ClearanceSpring(0, 2, 1.0, Clearance.symmetric(0.2, 0.1)), Spring(0, 1, 4.0)))
    assert semi.ndof == 2
    # th0 - th2 = r0 + r1 in relative coordinates
    assert np.allclose(semi.output_selector(), [1.0, 1.0])
    eq = numeric_equations(semi)
    # the reduced mass matrix is symmetric positive definite
    assert np.allclose(eq.M, eq.M.T) and np.all(np.linalg.eigvalsh(eq.M) > 0)


def test_rig_natural_frequency_is_sensible():
    rig = clutch_rig()
    assert rig.ndof == 2 and rig.dof_names == ("I1-I2", "I2-I3")
    w = rig.reference_frequency()
    # bounded by the clutch mode on I1 (I2 + I3) and the clutch mode on I1 I2 alone
    I1, I2, I3 = 3.43e-3, 1.37e-4, 2.0e-3
    lo = math.sqrt(1500 * (I1 + I2 + I3) / (I1 * (I2 + I3)))
    assert lo * 0.9 < w < math.sqrt(1500 * (I1 + I2) / (I1 * I2))


def test_all_cases_build():
    for name in CASES:
        assert get_case(name).parameters()
    with pytest.raises(InputError, match="case must be one of"):
        get_case("nope")


def test_toml_examples_load():
    m = load_model(EXAMPLES / "fig14.toml")
    assert m == get_case("fig14")
    rig = load_model(EXAMPLES / "clutch_rig.toml")
    ref = clutch_rig()
    assert rig.ndof == ref.ndof
    for key in ("I1", "clutch.K", "clutch.alpha", "spline.k", "engine.Tp", "drag.Tm"):
        assert math.isclose(rig.parameters()[key], ref.parameters()[key], rel_tol=1e-4)


@pytest.mark.parametrize("data, message", [
    ({"model": "sdof", "alpha": 0.2, "b": 0.1, "beta": 1}, "unknown key.*beta"),
    ({"model": "sdof", "alpha": 0.2, "b": 0.1, "C": 1, "zeta": 0.1}, "not both"),
    ({"model": "sdof", "alpha": 0.2}, "needs 'b_plus'"),
    ({"model": "sdof", "alpha": "x", "b": 0.1}, "'alpha' must be a number"),
    ({"model": "bogus"}, "'model' must be one of"),
    ({"model": "chain", "inertias": [1.0], "spring": [{"between": [0, "ground"], "k": 1, "kk": 2}]},
     "unknown key.*kk"),
    ({"model": "chain", "inertias": [1.0], "spring": [{"between": [0], "k": 1}]}, "pair"),
])
def test_toml_errors(data, message):
    with pytest.raises(InputError, match=message):
        model_from_dict(data)


def test_toml_file_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("model = 'sdof'\nalpha = [\n")
    with pytest.raises(InputError, match="not valid TOML"):
        load_model(bad)
    with pytest.raises(InputError, match="does not exist"):
        load_model(tmp_path / "missing.toml")


def test_toml_chain_with_harmonics(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("""
model = "chain"
inertias = [1.0, 2.0]
[[clearance]]
between = [0, 1]
K = 1.0
alpha = 0.2
b_plus = 0.1
b_minus = 0.2
[[damper]]
between = [0, 1]
c = 0.05
[[torque]]
at = 0
mean = 0.1
amplitude = 0.2
[[torque.harmonic]]
order = 3
amplitude = 0.05
phase = 1.0
""")
    m = load_model(f)
    assert m.parameters()["torque0.Tp3"] == 0.05 and m.parameters()["clearance0.b_minus"] == 0.2


def test_every_model_kind_follows_the_protocol(tmp_path):
    from formulation import Model

    f = tmp_path / "two.toml"
    f.write_text('model = "two_dof"\nI1 = 2.0\nI2 = 2.0\nC = 0.05\nK = 1.0\nalpha = 0.25\n'
                 'b = 0.1745\nTm = 0.05\nTp = 0.02\n')
    for m in (get_case("fig14"), clutch_rig(), load_model(f)):
        assert isinstance(m, Model)
        assert m.reference_frequency() > 0 and len(m.dof_names) == m.ndof
        assert m.with_parameters(**m.parameters()) == m


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.name)
def test_every_example_solves(path):
    from clearance_hbm.point import solve_point

    model = load_model(path)
    omega = 0.8 * model.reference_frequency()
    assert solve_point(model, omega).converged


def test_clearance_potential_integrates_the_law():
    c = Clearance(0.3, 0.2, 0.1)
    d = np.linspace(-0.5, 0.6, 2201)
    phi = np.array([c.potential(x) for x in d])
    # Phi is piecewise quadratic, so central differences give Phi' = f_s exactly inside a stage
    h = d[1] - d[0]
    inside = (np.abs(d - 0.2) > 1.5 * h) & (np.abs(d + 0.1) > 1.5 * h)
    inside[[0, -1]] = False
    assert np.allclose(np.gradient(phi, d)[inside], c.force(d)[inside], atol=1e-12)
    assert c.potential(0.0) == 0.0


def test_chain_relative_basis_reconstructs_the_chain_coordinates():
    """P S = I (S maps r to the relative angles) and J' S = 0 (no rigid-body momentum)."""
    from formulation.cases import clutch_rig

    chain = clutch_rig()
    S = chain.relative_basis()
    P = np.array([[1.0, -1.0, 0.0], [0.0, 1.0, -1.0]])
    np.testing.assert_allclose(P @ S, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(np.asarray(chain.inertias) @ S, 0.0, atol=1e-15)
