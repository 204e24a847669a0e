"""The monodromy matrix of a harmonic-balance orbit (formulation/monodromy.py) against
independent references: closed-form roots of trigonometric polynomials (grazing pairs included)
and brute-force sampling of real orbits, the matrix exponential of the linear system (alpha = 1),
Liouville's formula, shooting's monodromy from the variational equations on the true orbit
(simulation/shooting.py: sdof, the overhang of a resonance, a period-2 branch, alpha = 0,
multi-DOF chains), and the convergence order of the Magnus integrator for the regularised law.

The estimated uncertainty of the largest |mu| is checked by finite differences of the product
of exponentials (its derivative in a crossing time) and against shooting (where it says the
orbit is resolved to 1e-3, it is).

Accuracy against shooting is the truncation of the HBM orbit (measured: the largest |mu|
converges like H^-3, e.g. Case 2 at Omega 0.45: 7e-4, 7e-5, 1e-5 at H = 12, 24, 48), so those
checks use H = 24 and N = 16 (2H + 1).
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings as hypothesis_settings, strategies as st
from scipy.linalg import expm

from benchmarks.bench_foundation import ten_dof_chain
from clearance_hbm.frf import FRFOptions, frequency_response
from clearance_hbm.point import solve_point
from formulation import fourier
from formulation.cases import get_case
from formulation.chain import ClearanceSpring, Damper, Spring, Torque, TorsionalChain
from formulation.clearance import Clearance
from formulation.equations import numeric_equations
from formulation.errors import InputError
from formulation.excitation import Excitation
from formulation.model_io import load_model
from formulation.models import SdofModel
from formulation.monodromy import (OrbitMonodromy, crossing_derivatives, orbit_monodromy,
                                   series_roots, solution_monodromy)
from formulation.residual import HBSettings
from simulation.shooting import shoot

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLES = os.path.join(ROOT, "clearance_hbm", "examples")
H_ACC = 24  # harmonics of the accuracy checks against shooting
MARGIN = 0.02  # stability verdicts are compared where | |mu| - 1 | exceeds this


def settings(H: int = H_ACC, q: int = 1) -> HBSettings:
    return HBSettings(H, 16 * (2 * H + 1), q)


def hbm(model, omega: float, H: int = H_ACC, q: int = 1):
    """HBM solution at H harmonics, Newton started from the H = 12 solution padded with zeros
    (the direct solve at H >= 24 of a chain takes its homotopy minutes; the solution is the
    same, the orbit match with shooting is checked in :func:`against_shooting`)."""
    coarse = solve_point(model, omega, settings(12, q))
    assert coarse.converged, coarse.message
    if H == 12:
        return coarse
    a = np.zeros((model.ndof, 2 * H + 1))
    a[:, :coarse.coefficients.shape[1]] = coarse.coefficients
    sol = solve_point(model, omega, settings(H, q), initial=a.ravel())
    assert sol.converged and not sol.note, sol.message
    return sol


def damping_trace(model) -> float:
    eq = numeric_equations(model)
    return float(np.trace(np.linalg.solve(eq.M, eq.C)))


def spectrum_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance from a member of either set to the nearest member of the other."""
    d = np.abs(np.subtract.outer(a, b))
    return float(max(d.min(axis=0).max(), d.min(axis=1).max()))


def against_shooting(model, omega: float, coefficients: np.ndarray, q: int = 1,
                     tol: float = 1e-3):
    """Monodromy of the HBM orbit vs shooting started from it: same orbit, same verdict away
    from the unit circle, largest |mu| and the whole spectrum (relative to the largest) to
    ``tol``. Returns both results."""
    H = (coefficients.shape[-1] - 1) // 2
    tau = np.array([0.0])
    x0 = fourier.evaluate(coefficients, tau)[:, 0]
    v0 = (omega / q) * fourier.evaluate(coefficients, tau, 1)[:, 0]
    sh = shoot(model, omega, np.concatenate([x0, v0]), q)
    assert sh.converged, sh.message
    n = model.ndof
    scale = max(np.abs(sh.state0[:n]).max(), max(c.b_plus for c in
                                                  numeric_equations(model).couplings))
    # shooting converged onto the orbit the HBM series approximates, not another one
    assert np.abs(sh.state0[:n] - x0).max() < 1e-3 * scale, (sh.state0, x0)
    r = orbit_monodromy(model, omega, coefficients, q)
    assert r.liouville_error < 1e-10
    if abs(sh.max_multiplier - 1.0) > MARGIN:
        assert r.stable == sh.stable, (r.multipliers, sh.multipliers)
    assert abs(r.max_abs - sh.max_multiplier) < tol, (H, r.multipliers, sh.multipliers)
    assert spectrum_distance(r.multipliers, sh.multipliers) < tol * max(1.0, sh.max_multiplier)
    return r, sh


# -- roots of the series: closed form, grazing, brute force ---------------------------------------
def test_roots_of_a_cosine_are_exact():
    c = np.array([0.1, 1.0, 0.0])  # 0.1 + cos tau = level
    for level in (0.6, -0.3, 1.0999):
        roots, graze = series_roots(c, level)
        a = math.acos(level - 0.1)
        np.testing.assert_allclose(roots, [a, 2 * math.pi - a], rtol=0, atol=1e-14)
        assert graze.size == 0
    assert series_roots(c, 1.2)[0].size == 0 and series_roots(c, -1.0)[0].size == 0


@pytest.mark.parametrize("depth", [1e-6, 1e-10, 1e-13])
def test_a_grazing_pair_inside_one_grid_cell_is_found(depth):
    """The series exceeds the level by ``depth`` at its maximum: two roots sqrt(2 depth)
    either side, far closer than a grid cell (no sign change on the grid, checked), located
    by the certified bisection and Newton on the series."""
    H = 3
    c = np.zeros(2 * H + 1)
    c[1], c[5] = 1.0, 0.02  # cos tau + 0.02 cos 3 tau: maximum 1.02 at tau = 0, u'' = -1.18
    shift = 0.7  # move the maximum off the grid points: x(tau) -> x(tau - shift)
    k = np.arange(1, H + 1)
    rot = c.copy()
    rot[1::2] = c[1::2] * np.cos(k * shift)
    rot[2::2] = c[1::2] * np.sin(k * shift)
    level = 1.02 - depth
    grid = fourier.sample(rot, 16 * (2 * H + 1)) - level
    assert np.all(grid < 0)  # a grid-only search sees nothing
    roots, graze = series_roots(rot, level)
    assert roots.size == 2, roots
    # exact roots: cos t + 0.02 cos 3t = 1.02 - depth near t = 0, solved here by bisection
    f = lambda t: math.cos(t) + 0.02 * math.cos(3 * t) - level
    lo, hi = 0.0, 0.1
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) > 0 else (lo, mid)
    half = 0.5 * (lo + hi)
    assert half == pytest.approx(math.sqrt(2 * depth / 1.18), rel=1e-2)
    # a root of multiplicity ~2 is determined to eps / |u'| ~ 1e-16 / sqrt(depth)
    np.testing.assert_allclose(roots, [shift - half, shift + half], rtol=0,
                               atol=1e-15 / math.sqrt(depth))


def test_a_tangency_below_rounding_is_reported_not_split():
    """At the level exactly at the maximum (a double root) the arithmetic cannot tell a
    touching from a tiny excursion: reported as grazing or as a root pair closer than 1e-7,
    never as a spurious interval; a miss by 1e-10 has no root and is certified empty."""
    c = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.02, 0.0])
    roots, graze = series_roots(c, 1.02)
    assert graze.size + roots.size >= 1
    assert roots.size in (0, 2) and (roots.size == 0 or np.ptp(np.mod(roots + 1, 2 * np.pi))
                                     < 1e-7)
    roots, graze = series_roots(c, 1.02 + 1e-10)
    assert roots.size == 0 and graze.size == 0


def test_crossings_of_real_orbits_match_brute_force_sampling():
    """Every crossing the series has (sign changes on 2^18 samples, an independent count) is
    found, and each is a root of the series to rounding."""
    for model, omega in ((get_case("fig14"), 0.686), (get_case("fig12"), 1.4),
                         (load_model(os.path.join(EXAMPLES, "clutch_and_gear.toml")), 0.8)):
        w = omega * model.reference_frequency()
        sol = solve_point(model, w, settings(12))
        assert sol.converged
        r = solution_monodromy(sol)
        eq = numeric_equations(model)
        for e, cp in enumerate(eq.couplings):
            u = cp.selector @ sol.coefficients
            for side, level in ((1, cp.b_plus), (-1, -cp.b_minus)):
                dense = fourier.sample(u, 1 << 18) - level
                count = int(np.count_nonzero(np.diff(np.sign(np.append(dense, dense[0])))))
                mine = r.crossings[(r.crossing_coupling == e) & (r.crossing_level == side)]
                assert mine.size == count, (e, side, mine, count)
                if mine.size:
                    vals = fourier.evaluate(u, mine * sol.omega / sol.q) - level
                    assert np.abs(vals).max() < 1e-14 * np.abs(u).sum()
        assert r.crossings.size > 0 and np.all(np.diff(r.crossings) >= 0)
        assert np.all((r.crossings >= 0) & (r.crossings < r.period))


# -- closed forms ---------------------------------------------------------------------------------
def linear_closed_form(model, omega: float, q: int) -> np.ndarray:
    eq = numeric_equations(model)
    n = eq.ndof
    K = eq.K + sum(c.stiffness * np.outer(c.direction, c.selector) for c in eq.couplings)
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(eq.M, K), -np.linalg.solve(eq.M, eq.C)]])
    return expm(A * q * 2 * math.pi / omega)


@pytest.mark.parametrize("q", [1, 2])
def test_linear_sdof_is_the_matrix_exponential(q):
    """alpha = 1: the slope is 1 on both sides of every crossing, so the ordered product over
    the (many) intervals must be expm(A T), multipliers exp(lambda T), lambda the roots of
    I s^2 + C s + K = 0."""
    model = SdofModel.normalised(0.05, 1.0, 0.1, 0.05, 0.3)
    a = np.zeros(2 * 5 + 1)
    a[1], a[6], a[9] = 0.3, 0.15, 0.05  # 0.3 cos t + 0.15 sin 3t + 0.05 cos 5t: crosses +-0.1
    omega = 0.8
    r = orbit_monodromy(model, omega, a, q)
    assert r.crossings.size >= 6
    Phi = linear_closed_form(model, omega, q)
    np.testing.assert_allclose(r.monodromy, Phi, rtol=0, atol=1e-12 * np.abs(Phi).max())
    lam = np.roots([model.I, model.C, model.K])
    assert spectrum_distance(r.multipliers, np.exp(lam * q * 2 * math.pi / omega)) < 1e-12
    assert r.method == "piecewise-exact" and r.liouville_error < 1e-12


def test_linear_chain_is_the_matrix_exponential():
    """A 4-inertia chain with two clearances at alpha = 1 (one asymmetric), on an orbit that
    crosses all four transitions: the product must be expm(A T) of the engaged system."""
    chain = TorsionalChain(
        (1.0, 0.7, 1.3, 0.9),
        (ClearanceSpring(0, 1, 1.0, Clearance(1.0, 0.05, 0.08)), Damper(0, 1, 0.05),
         Spring(1, 2, 2.0), Damper(1, 2, 0.02),
         ClearanceSpring(2, 3, 3.0, Clearance.symmetric(1.0, 0.02)), Damper(2, 3, 0.04)),
        (Torque(0, Excitation.single(0.05, 0.1)), Torque(3, Excitation(-0.05))))
    n = chain.ndof
    rng = np.random.default_rng(11)
    a = rng.normal(size=(n, 2 * 6 + 1)) * 0.2 / (1 + np.arange(13))
    omega = 1.1
    r = orbit_monodromy(chain, omega, a)
    assert set(r.crossing_coupling) == {0, 1} and set(r.crossing_level) == {-1, 1}
    Phi = linear_closed_form(chain, omega, 1)
    np.testing.assert_allclose(r.monodromy, Phi, rtol=0, atol=1e-11 * np.abs(Phi).max())


@pytest.mark.parametrize("alpha", [0.0, 0.3])
def test_stage_exponentials_are_scipys_expm(alpha, monkeypatch):
    """The intervals' exponentials from each stage's kept eigendecomposition are scipy's expm
    of the stage to 1e-12, on every stage of a 3-inertia chain with two clearances (with
    alpha = 0 one stage's LAPACK decomposition gives the stage back only to 4e-9: it must take
    scipy's expm instead)."""
    from formulation import monodromy
    from formulation.monodromy import _stages

    chain = TorsionalChain(
        (1.0, 0.7, 1.3),
        (ClearanceSpring(0, 1, 1.0, Clearance(alpha, 0.05, 0.08)), Damper(0, 1, 0.05),
         ClearanceSpring(1, 2, 3.0, Clearance.symmetric(alpha, 0.02)), Damper(1, 2, 0.04)),
        (Torque(0, Excitation.single(0.05, 0.1)),))
    st = _stages(chain)
    rows = np.array([[a, b] for a in (alpha, 1.0) for b in (alpha, 1.0)] * 3)
    dt = np.random.default_rng(3).uniform(0.01, 4.0, rows.shape[0])
    E = st.exponentials(rows, dt)
    for row, h, got in zip(rows, dt, E):
        want = expm(st.at(row[None])[0] * h)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())
    refused = [st._decomposition(row) is None for row in rows[:4]]
    assert refused == ([False, False, True, False] if alpha == 0.0 else [False] * 4)
    # beyond the stages kept, the rest take scipy's expm: the same exponentials
    monkeypatch.setattr(monodromy, "_EIGEN_STAGES", 1)
    few = monodromy._Stages(numeric_equations(chain))
    np.testing.assert_allclose(few.exponentials(rows, dt), E, rtol=0,
                               atol=1e-12 * np.abs(E).max())
    assert len(few._eigen) == 1


def test_a_model_without_clearances_is_one_exponential():
    chain = TorsionalChain((1.0, 2.0), (Spring(0, 1, 1.0), Damper(0, 1, 0.1)),
                           (Torque(0, Excitation.single(0.0, 0.1)),))
    r = orbit_monodromy(chain, 0.7, np.full((chain.ndof, 5), 0.01))
    assert r.steps == 1 and r.crossings.size == 0
    Phi = linear_closed_form(chain, 0.7, 1)
    np.testing.assert_allclose(r.monodromy, Phi, rtol=0, atol=1e-13 * np.abs(Phi).max())


def test_multipliers_do_not_depend_on_where_the_period_starts():
    """x(tau + s) has the monodromy Phi(T + s, s), similar to Phi(T, 0): the same multipliers
    although every crossing sits elsewhere on the root-finding grid."""
    model = get_case("case2")
    sol = solve_point(model, 0.45, settings(12))
    ref = solution_monodromy(sol)
    H = 12
    k = np.arange(1, H + 1)
    for s in (0.01, 1.0, 2.5):
        c = sol.coefficients[0].copy()
        ck, sk = c[1::2].copy(), c[2::2].copy()
        c[1::2] = ck * np.cos(k * s) + sk * np.sin(k * s)
        c[2::2] = sk * np.cos(k * s) - ck * np.sin(k * s)
        np.testing.assert_allclose(fourier.evaluate(c, np.array([0.3])),
                                   fourier.evaluate(sol.coefficients[0], np.array([0.3 + s])))
        r = orbit_monodromy(model, 0.45, c)
        assert spectrum_distance(r.multipliers, ref.multipliers) < 1e-11


# -- Liouville ------------------------------------------------------------------------------------
LIOUVILLE = [
    ("fig14", 0.686, 1), ("fig14", 0.3, 1), ("case2", 0.45, 1), ("case1", 1.0, 1),
    ("fig12", 1.4, 1), ("fig12", 1.4, 2), ("clutch_and_gear", 0.45, 1),
    ("clutch_and_gear", 0.8, 1), ("two_dof", 0.686, 1),
]


def model_named(name: str):
    if name in ("clutch_and_gear", "two_dof"):
        return load_model(os.path.join(EXAMPLES, f"{name}.toml"))
    return get_case(name)


@pytest.mark.parametrize("name, Omega, q", LIOUVILLE)
def test_liouville_product_is_exact(name, Omega, q):
    model = model_named(name)
    w = Omega * model.reference_frequency()
    sol = solve_point(model, w, settings(12, q))
    assert sol.converged
    r = solution_monodromy(sol)
    T = q * 2 * math.pi / w
    assert r.period == pytest.approx(T, rel=1e-15)
    assert r.crossings.size > 0  # a nonlinear orbit: several intervals multiplied
    assert r.liouville_error < 1e-10
    assert abs(np.log(np.abs(np.prod(r.multipliers))) + damping_trace(model) * T) < 1e-10
    # the per-model form a curve uses gives the same result bit for bit
    again = OrbitMonodromy(model)(w, sol.coefficients, q)
    assert np.array_equal(again.multipliers, r.multipliers) and again.period == r.period
    assert np.array_equal(again.crossings, r.crossings) and \
        np.array_equal(again.crossing_coupling, r.crossing_coupling)


# -- against shooting -----------------------------------------------------------------------------
SDOF = [
    # name, Omega, q
    ("fig14", 0.6, 1),    # stable, complex pair
    ("fig14", 0.686, 1),  # stable, complex pair, four crossings
    ("fig14", 0.3, 1),    # unstable, mu < -1 (period doubling)
    ("case2", 0.45, 1),   # unstable, mu < -1
    ("case1", 1.0, 1),    # alpha = 0 (no first-stage stiffness)
    ("fig12", 1.4, 1),    # unstable period-1 orbit, mu -1.85
    ("fig12", 1.4, 2),    # its stable period-2 orbit
]


@pytest.mark.parametrize("name, Omega, q", SDOF)
def test_sdof_points_agree_with_shooting(name, Omega, q):
    model = get_case(name)
    sol = hbm(model, Omega, H_ACC, q)
    against_shooting(model, Omega, sol.coefficients, q)


def refined(model, point, H: int = H_ACC, q: int = 1):
    """A continuation point (H = 12) re-solved at H harmonics from its own coefficients, so
    that Newton stays on the point's branch where the overhang has three orbits."""
    a = np.zeros((model.ndof, 2 * H + 1))
    a[:, :point.coefficients.shape[1]] = point.coefficients
    sol = solve_point(model, point.omega, settings(H, q), initial=a.ravel())
    assert sol.converged and sol.method == "rootfinder-newton", sol.message
    return sol


def test_overhang_of_a_resonance_agrees_with_shooting():
    """Case 2's main resonance overhangs between folds near Omega 0.754 and 0.874: the middle
    branch is unstable with a real multiplier above 1 (up to about 1.8), the upper and lower
    ones stable. Points of all three from the continuation (H = 12), re-solved at H = 24, each
    against shooting."""
    model = get_case("case2")
    resp = frequency_response(model, 0.7, 0.95, HBSettings(12, 256),
                              FRFOptions(stability=False, branch_switching=False))
    points = resp.branches[0].points
    picked = {"stable": [], "unstable": []}
    for p in points[::4]:
        r = orbit_monodromy(model, p.omega, p.coefficients)
        key = "stable" if r.stable else "unstable"
        if abs(r.max_abs - 1.0) > 0.1 and len(picked[key]) < 3:
            picked[key].append(p)
    assert len(picked["stable"]) == 3 and len(picked["unstable"]) == 3
    for key, chosen in picked.items():
        for p in chosen:
            sol = refined(model, p)
            r, sh = against_shooting(model, p.omega, sol.coefficients)
            assert r.stable == (key == "stable")
            if key == "unstable":  # a saddle: one real multiplier above 1
                assert r.multipliers[0].imag == 0.0 and r.multipliers[0].real > 1.1


def test_period_two_branch_of_fig12_agrees_with_shooting():
    """The period-2 branch of Fig. 12 between Omega 1.3 and 1.5 (q = 2, harmonics of w/2):
    continuation at H = 12, four points re-solved at H = 24, against shooting of the
    2-period map."""
    model = get_case("fig12")
    resp = frequency_response(model, 1.3, 1.5, HBSettings(12, 256, 2),
                              FRFOptions(stability=False, branch_switching=False))
    points = resp.branches[0].points
    assert len(points) >= 4
    for p in points[:: max(1, len(points) // 4)][:4]:
        sol = refined(model, p, q=2)
        assert sol.subharmonic_content() > 0.01  # a genuine period-2 orbit
        against_shooting(model, p.omega, sol.coefficients, 2)


@pytest.mark.parametrize("Omega, H, active", [
    (0.45, 24, {0}), (0.62, 48, {0, 1}), (0.8, 24, {0, 1})])
def test_clutch_and_gear_agrees_with_shooting(Omega, H, active):
    """Two clearances, an asymmetric clutch (b_plus 0.15, b_minus 0.1) and a backlash with
    alpha = 0, 2 relative DOF. At 0.62 (a complex pair outside the unit circle, eight
    crossings) the largest |mu| is off shooting's by 1.4e-3 at H = 24 and 1.6e-4 at H = 48
    (measured; H^-3 truncation), so that point is checked at H = 48."""
    model = load_model(os.path.join(EXAMPLES, "clutch_and_gear.toml"))
    w = Omega * model.reference_frequency()
    sol = hbm(model, w, H)
    r, _ = against_shooting(model, w, sol.coefficients)
    assert set(r.crossing_coupling) == active


def test_two_dof_agrees_with_shooting():
    model = load_model(os.path.join(EXAMPLES, "two_dof.toml"))
    w = 0.686 * model.reference_frequency()
    sol = hbm(model, w)
    against_shooting(model, w, sol.coefficients)


@pytest.mark.parametrize("Omega", [0.8, 1.2, pytest.param(1.5, marks=pytest.mark.slow)])
def test_ten_inertia_chain_agrees_with_shooting(Omega):
    """The benchmark's 10-inertia chain (9 relative DOF, 18 multipliers, 3 clearances): stable
    at 0.8 and 1.2, unstable (largest |mu| 1.216, two clearances active) at 1.5, whose solve
    needs the amplitude homotopy (slow). At 0.8, H = 12 Hill's selection misses Liouville's
    product by 0.3 (measured); the monodromy holds it to rounding."""
    model = ten_dof_chain()
    w = Omega * model.reference_frequency()
    sol = hbm(model, w)
    r, _ = against_shooting(model, w, sol.coefficients)
    assert r.crossings.size > 0 and r.multipliers.size == 18


def test_chain_period_doubling_that_hill_misses_at_h12():
    """The 10-inertia chain with dampers c = 0.1 at Omega 0.753 is unstable, a multiplier
    below -1 (shooting: -1.1807). At H = 12 Hill's selection there misses Liouville's product
    by 0.7 and reports a stable orbit (largest |mu| 0.846, measured); the monodromy of the same
    H = 12 orbit gives -1.1686 (truncation 1.2e-2), and at H = 24 agrees to 1e-3."""
    model = ten_dof_chain(0.1)
    w = 0.753 * model.reference_frequency()
    coarse = solve_point(model, w, HBSettings(12, 256))
    assert coarse.converged
    r12 = solution_monodromy(coarse)
    assert r12.liouville_error < 1e-10
    assert not r12.stable and r12.multipliers[0].real < -1.1 and r12.multipliers[0].imag == 0
    sol = refined(model, coarse)  # H = 24 from the H = 12 coefficients
    r, sh = against_shooting(model, w, sol.coefficients)
    assert not sh.stable and abs(r12.max_abs - sh.max_multiplier) < 0.02


def test_the_default_curve_finds_the_chains_period_doubling_that_shooting_confirms():
    """The same chain's primary branch passes -1 between Omega 0.745 and 0.747 (shooting from
    the H = 12 orbit: -0.959 and -1.056, measured). The default frequency response (screened
    Hill) reports that period doubling: Hill's sets at its ends miss Liouville's product, so
    the orbit monodromy, which holds it, decides the event (continuation.screen). Before,
    Hill's inconsistent sets overruled it and the doubling was not reported."""
    model = ten_dof_chain(0.1)
    w_r = model.reference_frequency()
    for Omega, outside in ((0.745, False), (0.747, True)):
        sol = solve_point(model, Omega * w_r, HBSettings(12, 256))
        tau = np.array([0.0])
        x0 = fourier.evaluate(sol.coefficients, tau)[:, 0]
        v0 = Omega * w_r * fourier.evaluate(sol.coefficients, tau, 1)[:, 0]
        sh = shoot(model, Omega * w_r, np.concatenate([x0, v0]))
        assert sh.converged and np.abs(sh.state0[:model.ndof] - x0).max() < 1e-3
        mu = sh.multipliers[np.argmin(np.abs(sh.multipliers + 1.0))]
        assert abs(mu.imag) < 1e-9 and (mu.real < -1.0) == outside, sh.multipliers
    r = frequency_response(model, 0.735 * w_r, 0.76 * w_r, HBSettings(12, 256),
                           FRFOptions(branch_switching=False))
    pd = [s.omega / w_r for s in r.special_points if s.kind == "period_doubling"]
    assert len(pd) == 1 and 0.745 < pd[0] < 0.747, pd


def test_the_chains_period_two_branch_starts_along_the_doubled_systems_direction(monkeypatch):
    """At that doubling Hill's set misses Liouville's product, and its eigenvector is no
    direction to switch along: on the curve from Omega 0.72 the first step from it met the
    corrector's landing point at cos 0.38 (0.22 on the default curve from 0.2, measured).
    The doubled system's odd null vector (frf.odd_null_direction) is the branch's own
    direction: the corrector lands within 1 % of it, on a period-2 orbit."""
    import clearance_hbm.frf as frf
    steps = []
    original = frf.branch_from

    def spy(algorithm, y, direction, step):
        out = original(algorithm, y, direction, step)
        if out is not None:
            dz = (out[0] - np.asarray(y, float)) / algorithm.scale
            odd = np.abs(out[1]) > 0  # the direction holds the odd harmonics only
            steps.append((step / np.linalg.norm(dz[odd]), out[0]))
        return out

    monkeypatch.setattr(frf, "branch_from", spy)
    model = ten_dof_chain(0.1)
    w_r = model.reference_frequency()
    r = frequency_response(model, 0.72 * w_r, 0.75 * w_r, HBSettings(12, 256))
    assert [b.q for b in r.branches] == [1, 2] and len(steps) == 1
    cos, y1 = steps[0]
    assert cos > 0.99, cos
    child = HBSettings(24, 512, 2)
    sub = y1[:-1].reshape(model.ndof, child.size)[:, 1:].reshape(model.ndof, -1, 2)[:, 0::2]
    assert np.abs(sub).max() > 1e-4  # odd harmonics of w/2 present: a period-2 orbit


def test_one_sided_contact_agrees_with_shooting():
    """A stop (b_minus = inf): only the transition at +b_plus exists and is crossed. Skipped on
    a tree whose clearance law has no one-sided contact."""
    try:
        law = Clearance(0.25, 0.1745, math.inf)
    except InputError:
        pytest.skip("this Clearance has no one-sided contact")
    model = SdofModel(I=1.0, C=0.05, K=1.0, clearance=law,
                      excitation=Excitation.single(0.05, 0.03))
    for Omega in (0.45, 0.6):  # unstable (mu < -1) and stable
        sol = hbm(model, Omega)
        r, _ = against_shooting(model, Omega, sol.coefficients)
        assert r.crossings.size == 2 and set(r.crossing_level) == {1}


# -- the regularised law --------------------------------------------------------------------------
def smooth_case2(sharpness: float) -> SdofModel:
    return SdofModel.normalised(0.025, 0.25, 0.1745, 0.05, 0.03, sharpness=sharpness)


@hypothesis_settings(max_examples=40, deadline=None)
@given(st.integers(2, 6), st.integers(1, 3), st.integers(0, 10 ** 6))
def test_crossing_derivatives_are_the_products_rate_in_each_crossing_time(J, n, seed):
    """dPhi/dt_j of Phi = E[J-1] ... E[0], E_k = expm(A_k dt_k), moving boundary j (interval j
    longer, j + 1 shorter) against central differences."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(J, 2 * n, 2 * n))
    dt = rng.uniform(0.2, 1.0, J)

    def product(widths):
        E = np.array([expm(a * w) for a, w in zip(A, widths)])
        P = np.eye(2 * n)
        for e in E:
            P = e @ P
        return P, E

    _, E = product(dt)
    got = crossing_derivatives(A, E)
    assert got.shape == (J - 1, 2 * n, 2 * n)
    h = 1e-5
    for j in range(J - 1):
        step = np.zeros(J)
        step[j], step[j + 1] = h, -h
        fd = (product(dt + step)[0] - product(dt - step)[0]) / (2 * h)
        assert np.abs(got[j] - fd).max() <= 1e-6 * max(1.0, np.abs(fd).max())


def test_uncertainty_is_zero_without_contacts_and_nan_for_the_quadrature():
    """An orbit without contacts is the linear system's (its monodromy exact); the regularised
    law's quadrature has no crossing times to rate; without the request nothing is computed."""
    model = get_case("case2")
    coefficients = solve_point(model, 5.0, HBSettings(8, 170)).coefficients
    lin = orbit_monodromy(model, 5.0, coefficients, uncertainty=True)
    assert lin.crossings.size == 0 and lin.uncertainty == 0.0
    assert math.isnan(orbit_monodromy(model, 5.0, coefficients).uncertainty)
    smooth = replace(model, clearance=replace(model.clearance, sharpness=20.0))
    sol = solve_point(smooth, 0.45, HBSettings(12, 256))
    assert math.isnan(orbit_monodromy(smooth, 0.45, sol.coefficients,
                                      uncertainty=True).uncertainty)


def test_where_the_uncertainty_says_resolved_to_1e3_the_orbit_agrees_with_shooting():
    """Case 2 at H 12. The main resonance's overhang (Omega 0.7-0.95: a saddle with a real
    multiplier up to 1.8 between stable branches): wherever the estimate is at most 1e-3 the
    orbit's largest |mu| is within 1e-3 of shooting's, at points where it depends on the
    crossing times (a complex pair's |mu| of one DOF is Liouville's, whatever the crossings:
    its estimate is at rounding level). The super-harmonic overhang near 0.24, where the HBM
    orbit's |mu| is off by 6e-3 to 3e-2: estimated above 1e-3, and less at H 24 (the
    truncation's H^-3)."""
    model = get_case("case2")

    def shot(p):
        x0 = fourier.evaluate(p.coefficients, np.array([0.0]))[:, 0]
        v0 = p.omega * fourier.evaluate(p.coefficients, np.array([0.0]), 1)[:, 0]
        sh = shoot(model, p.omega, np.concatenate([x0, v0]))
        assert sh.converged, sh.message
        return sh.max_multiplier

    main = frequency_response(model, 0.7, 0.95, HBSettings(12, 256),
                              FRFOptions(stability=False, branch_switching=False))
    rated = 0
    for p in main.branches[0].points[::4]:
        r = orbit_monodromy(model, p.omega, p.coefficients, uncertainty=True)
        if 1e-9 < r.uncertainty <= 1e-3:
            rated += 1
            assert abs(r.max_abs - shot(p)) <= 1e-3, (p.omega, r.uncertainty)
    assert rated >= 3
    low = frequency_response(model, 0.2, 0.3, HBSettings(12, 256),
                             FRFOptions(stability=False, branch_switching=False))
    middle = [p for p in low.branches[0].points if 0.235 < p.omega < 0.245 and
              orbit_monodromy(model, p.omega, p.coefficients).max_abs > 1.05]
    assert middle
    p = middle[len(middle) // 2]
    r12 = orbit_monodromy(model, p.omega, p.coefficients, uncertainty=True)
    assert abs(r12.max_abs - shot(p)) > 1e-3 and r12.uncertainty > 1e-3
    r24 = solution_monodromy(refined(model, p), uncertainty=True)
    assert r24.uncertainty < 0.25 * r12.uncertainty


def test_magnus_is_fourth_order():
    """Halving the step divides the change of Phi by 16 (measured 15.9-16.0 from 100 to 3200
    steps): the two-point Gauss Magnus method has global order 4."""
    model = smooth_case2(30.0)
    sol = solve_point(model, 0.45, settings(12))
    assert sol.converged
    P = [orbit_monodromy(model, 0.45, sol.coefficients, steps=n).monodromy
         for n in (200, 400, 800, 1600)]
    d = [np.abs(P[i] - P[i + 1]).max() for i in range(3)]
    ratios = [d[0] / d[1], d[1] / d[2]]
    assert all(14.0 < x < 18.0 for x in ratios), (d, ratios)


@pytest.mark.parametrize("Omega", [0.45, 0.7])
def test_regularised_law_agrees_with_shooting(Omega):
    model = smooth_case2(30.0)
    sol = hbm(model, Omega)
    r, _ = against_shooting(model, Omega, sol.coefficients)
    assert r.method == "magnus4" and r.crossings.size == 0 and r.steps >= 16 * 49


def test_mixed_exact_and_regularised_couplings():
    """One exact and one smoothed clearance: Magnus steps that stop at the exact one's
    crossings. Against shooting (which integrates the same mix) at H = 24."""
    model = load_model(os.path.join(EXAMPLES, "clutch_and_gear.toml"))
    model = replace(model, connections=tuple(
        replace(c, clearance=replace(c.clearance, sharpness=60.0)) if c.name == "backlash"
        else c for c in model.connections))
    w = 0.62 * model.reference_frequency()
    sol = hbm(model, w)
    r, _ = against_shooting(model, w, sol.coefficients)
    assert r.method == "magnus4" and set(r.crossing_coupling) == {0}


# -- input ----------------------------------------------------------------------------------------
def test_bad_input_names_the_parameter():
    model = get_case("fig14")
    with pytest.raises(InputError, match="coefficients"):
        orbit_monodromy(model, 0.7, np.zeros((2, 5)))
    with pytest.raises(InputError, match="omega"):
        orbit_monodromy(model, -1.0, np.zeros(5))
    with pytest.raises(InputError, match="subharmonic"):
        orbit_monodromy(model, 0.7, np.zeros(5), 0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = orbit_monodromy(model, 0.7, np.array([0.0, 0.01, 0.0]))  # never leaves the stage
    assert r.crossings.size == 0 and r.steps == 1


def test_one_blas_thread_holds_the_limit_for_the_orbits_within():
    """Within monodromy.one_blas_thread (a frequency response holds it) BLAS runs on one
    thread and orbit_monodromy does not switch again; outside, the limit is as it was."""
    from threadpoolctl import threadpool_info

    from formulation import monodromy

    def blas_threads():
        return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}

    model = get_case("fig14")
    sol = solve_point(model, 0.686 * model.reference_frequency())
    before = blas_threads()
    outside = orbit_monodromy(model, sol.omega, sol.coefficients)
    with monodromy.one_blas_thread():
        assert blas_threads() == {1} and monodromy._HELD[0] == 1
        inside = orbit_monodromy(model, sol.omega, sol.coefficients)
    assert blas_threads() == before and monodromy._HELD[0] == 0
    np.testing.assert_array_equal(inside.multipliers, outside.multipliers)
