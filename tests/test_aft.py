"""The AFT map of one clearance (formulation/aft.py) against independent references: Fourier
coefficients of the exact law from dense sampling, central finite differences, and numpy
products for the Gram and shift matrices.

The kink correction claims two things: a smaller and faster-decreasing quadrature error than the
plain rectangle rule (O(h^3) instead of O(h^2)), and a residual that is continuous near grazing
and continuously differentiable when a transition crossing passes a sample.
"""

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from formulation import fourier
from formulation.aft import gram, harmonic_map, shift_matrix
from formulation.clearance import Clearance

H = 12
SIZE = fourier.size(H)


def coefficients(*values: float) -> np.ndarray:
    u = np.zeros(SIZE)
    u[: len(values)] = values
    return u


#: two motions with several crossings of both transitions of the clearances below
MOTIONS = {
    "smooth": coefficients(0.05, 0.3, 0.1, 0.05, -0.03, 0.02, 0.01),
    "rough": coefficients(-0.02, 0.2, -0.15, 0.04, 0.06, -0.01, 0.02, 0.005),
}
LAWS = {
    "sym-0.25": Clearance.symmetric(0.25, 0.2),
    "asym-0.25": Clearance(0.25, 0.15, 0.25),
    "sym-0": Clearance.symmetric(0.0, 0.2),
    "asym-0": Clearance(0.0, 0.1, 0.3),
}


def evaluate(law: Clearance, u: np.ndarray, N: int, correct: bool) -> np.ndarray:
    f = harmonic_map(law, H, N, False, correct)
    return np.array(f(u, law.alpha, law.b_plus, law.b_minus)).ravel()


def dense_reference(law: Clearance, u: np.ndarray, samples: int = 2**18) -> np.ndarray:
    """Fourier coefficients of f(x(tau)) by the rectangle rule on 2^18 samples (an FFT):
    error ~ h^2 ~ 1e-10, four orders below what is compared."""
    f = law.force(fourier.sample(u, samples))
    F = np.fft.rfft(f) / samples
    out = np.empty(SIZE)
    out[0] = F[0].real
    out[1::2] = 2.0 * F[1:H + 1].real
    out[2::2] = -2.0 * F[1:H + 1].imag
    return out


# -- accuracy -----------------------------------------------------------------------------------
@pytest.mark.parametrize("motion", sorted(MOTIONS))
@pytest.mark.parametrize("law", sorted(LAWS))
def test_kink_correction_is_more_accurate_and_of_higher_order(law, motion):
    law, u = LAWS[law], MOTIONS[motion]
    ref = dense_reference(law, u)
    assert np.abs(ref - dense_reference(law, u, 2**19)).max() < 1e-10  # the reference converged
    Ns = np.arange(128, 513, 16)
    err = {c: np.array([np.abs(evaluate(law, u, int(N), c) - ref).max() for N in Ns])
           for c in (True, False)}
    at256 = int(np.flatnonzero(Ns == 256)[0])
    assert err[True][at256] * 5.0 <= err[False][at256], (err[True][at256], err[False][at256])
    # observed order: least-squares slope of log(error) against log(N) over N = 128..512 (the
    # error of one N fluctuates with where the crossings fall between samples, by a factor of
    # about 2 either way; the fit over 25 N does not). Measured: corrected -2.9 .. -3.3,
    # uncorrected -1.7 .. -2.1.
    order_corrected = -np.polyfit(np.log(Ns), np.log(err[True]), 1)[0]
    order_plain = -np.polyfit(np.log(Ns), np.log(err[False]), 1)[0]
    assert order_corrected > 2.7, order_corrected
    assert order_plain < 2.4, order_plain  # the rectangle rule is O(h^2): the fit can tell


# -- continuity near grazing --------------------------------------------------------------------
GRAZE_LAW = Clearance.symmetric(0.25, 0.3)
GRAZE_U = coefficients(0.0, 0.25, 0.0, 0.02, 0.01)


def grazing_sweep(steps: int = 20000) -> np.ndarray:
    """Coefficient vectors (SIZE, steps) whose maximum passes through b_plus: from 1e-4 below
    it (no crossing at all) to 3e-3 above (an excursion a few samples wide), so that on the way an
    excursion narrower than one sample interval appears and then grows across samples."""
    top = fourier.sample(GRAZE_U, 2**16).max()
    c0 = np.linspace(0.3 - top - 1e-4, 0.3 - top + 3e-3, steps)
    U = np.tile(GRAZE_U[:, None], (1, steps))
    U[0] = c0
    return U


def naive_correction(law: Clearance, U: np.ndarray, N: int) -> np.ndarray:
    """The plain rectangle rule plus the unsplit Euler-Maclaurin term (h^2/2) [g'] B2(theta) at
    every crossing detected between samples (numpy, for many coefficient vectors at once): the
    obvious correction, which jumps when a sub-sample excursion reaches a sample because
    B2(0) = 1/6 != 0. The control that shows the grazing test can fail."""
    G, Gp = fourier.collocation(H, N)
    X = G @ U
    out = Gp @ law.force(X)
    h = 2.0 * np.pi / N
    w = np.full(SIZE, 2.0 / N)
    w[0] = 1.0 / N
    Xn = np.roll(X, -1, axis=0)
    tau = fourier.sample_times(N)
    for level, sign in ((law.b_plus, 1.0), (-law.b_minus, -1.0)):
        s, sn = X - level, Xn - level
        i, j = np.nonzero(s * sn < 0)  # sample interval i of column j holds a crossing
        theta = s[i, j] / (s[i, j] - sn[i, j])
        jump = sign * (1.0 - law.alpha) * np.abs(Xn[i, j] - X[i, j]) / h \
            * (theta**2 - theta + 1.0 / 6.0)
        phi = fourier.basis(H, tau[i] + theta * h)  # at the crossings
        np.add.at(out.T, j, 0.5 * h * w * phi * jump[:, None])
    return out


def jump_ratio(G: np.ndarray) -> float:
    """Largest change between neighbouring columns over the median change."""
    d = np.linalg.norm(np.diff(G, axis=1), axis=0)
    return float(d.max() / np.median(d))


def test_corrected_map_is_continuous_near_grazing():
    U = grazing_sweep()
    law = GRAZE_LAW
    N = 256
    G = np.array(harmonic_map(law, H, N, False, True).map(U.shape[1])(
        U, law.alpha, law.b_plus, law.b_minus))
    # the sweep does produce sub-sample excursions: at some steps x exceeds b_plus somewhere
    # between samples while no sample does
    sampled = (fourier.collocation(H, N)[0] @ U).max(axis=0)
    dense = fourier.sample(U[:, ::10].T, 4096).max(axis=1)
    assert np.any((dense > law.b_plus) & (sampled[::10] < law.b_plus))
    assert sampled[0] < law.b_plus < sampled[-1]
    ratio = jump_ratio(G)
    assert ratio < 1.5, ratio  # measured 1.11; the correction of commit 3f92c42: 7.8
    # the control: the unsplit correction jumps in the same sweep (measured 7.8)
    assert np.abs(naive_correction(law, U[:, :3], N)
                  - G[:, :3]).max() < 1e-13  # the same map where no excursion exists yet
    assert jump_ratio(naive_correction(law, U, N)) > 3.0


def test_naive_control_is_a_correction():
    """The control of the grazing test is a genuine correction away from grazing (so that its
    jump is not a bug of the control): it is as accurate as the map's own."""
    law, u = LAWS["sym-0.25"], MOTIONS["smooth"]
    ref = dense_reference(law, u)
    for N in (128, 256, 512):
        plain = np.abs(evaluate(law, u, N, False) - ref).max()
        naive = np.abs(naive_correction(law, u[:, None], N)[:, 0] - ref).max()
        assert naive * 5.0 < plain


# -- the Jacobian -------------------------------------------------------------------------------
def central_differences(law: Clearance, u: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """Central differences of the corrected map (N = 256) in every coefficient."""
    fd = np.empty((SIZE, SIZE))
    for j in range(SIZE):
        e = np.zeros(SIZE)
        e[j] = step
        fd[:, j] = (evaluate(law, u + e, 256, True) - evaluate(law, u - e, 256, True)) / (2 * step)
    return fd


def jacobian(law: Clearance, u: np.ndarray, N: int = 256, correct: bool = True
             ) -> tuple[np.ndarray, np.ndarray]:
    g, J = harmonic_map(law, H, N, True, correct)(u, law.alpha, law.b_plus, law.b_minus)
    return np.array(g).ravel(), np.array(J)


@pytest.mark.parametrize("law", ["sym-0.25", "asym-0.25", "asym-0"])
@pytest.mark.parametrize("motion", ["rough", "wide"])
def test_jacobian_equals_central_differences(law, motion):
    law = LAWS[law]
    u = MOTIONS["rough"] if motion == "rough" else coefficients(0.0, 0.4, 0.1, 0.05, -0.03, 0.02,
                                                                0.01)
    x = fourier.sample(u, 4096)
    assert x.max() > law.b_plus and x.min() < -law.b_minus  # crossings of both transitions
    g, J = jacobian(law, u)
    assert np.allclose(g, evaluate(law, u, 256, True), rtol=0, atol=1e-15)
    fd = central_differences(law, u)
    rel = np.linalg.norm(J - fd) / np.linalg.norm(J)
    assert rel < 1e-6, rel


@settings(max_examples=15, deadline=None, derandomize=True)
@given(c0=st.floats(-0.1, 0.1), c1=st.floats(0.2, 0.5), s2=st.floats(-0.1, 0.1),
       bm=st.floats(0.1, 0.3), alpha=st.sampled_from([0.0, 0.25, 0.6]))
def test_jacobian_equals_central_differences_property(c0, c1, s2, bm, alpha):
    law = Clearance(alpha, 0.15, bm)
    u = coefficients(c0, c1, 0.05, 0.0, s2, 0.01, -0.01)
    _, J = jacobian(law, u)
    fd = central_differences(law, u)
    assert np.linalg.norm(J - fd) / np.linalg.norm(J) < 1e-6


def test_jacobian_is_continuous_across_sample_crossings():
    """Sweep the mean so that every crossing passes one or more samples: the corrected Jacobian
    changes smoothly, the plain rectangle rule's jumps at every pass (it is piecewise constant:
    Gamma^+ diag(f'(x_i)) Gamma)."""
    law = Clearance.symmetric(0.25, 0.2)
    u = coefficients(0.0, 0.25, 0.0, 0.02, 0.01)
    steps, N = 2000, 256
    U = np.tile(u[:, None], (1, steps))
    U[0] = np.linspace(0.0, 0.01, steps)

    def sweep(correct: bool) -> np.ndarray:
        _, J = harmonic_map(law, H, N, True, correct).map(steps)(U, law.alpha, law.b_plus,
                                                                 law.b_minus)
        J = np.array(J).reshape(SIZE, steps, SIZE)
        return np.linalg.norm(np.diff(J, axis=1), axis=(0, 2))

    plain, corrected = sweep(False), sweep(True)
    passes = int(np.count_nonzero(plain > 1e-12))
    assert passes >= 4, passes  # crossings did pass samples
    ratio = corrected.max() / np.median(corrected)
    assert ratio < 3.0, ratio  # measured 1.14
    # the plain map's Jacobian jumps: each jump is many times the corrected map's typical change
    assert plain.max() > 30.0 * np.median(corrected), (plain.max(), np.median(corrected))


# -- Gram and shift matrices --------------------------------------------------------------------
@pytest.mark.parametrize("H_, N", [(1, 3), (3, 16), (12, 256), (5, 11)])
def test_gram_equals_numpy_product(H_, N):
    rng = np.random.default_rng(H_ * 1000 + N)
    V = rng.normal(size=(N, 3))
    G, Gp = fourier.collocation(H_, N)
    got = gram(H_, N, ca.DM(V))
    assert len(got) == 3
    for i in range(3):
        expected = Gp @ np.diag(V[:, i]) @ G
        assert np.allclose(np.array(ca.DM(got[i])), expected, rtol=0, atol=1e-13)


@pytest.mark.parametrize("H_, N", [(1, 3), (4, 9), (12, 256)])
def test_shift_matrix_rotates_the_basis(H_, N):
    R = shift_matrix(H_, N)
    tau = np.linspace(-1.0, 7.0, 37)
    h = 2.0 * np.pi / N
    assert np.allclose(fourier.basis(H_, tau + h), fourier.basis(H_, tau) @ R, atol=1e-14)
    # the roll of the samples by one is the same: Gamma[i+1] = Gamma[i] R
    G = fourier.collocation(H_, N)[0]
    assert np.allclose(np.roll(G, -1, axis=0), G @ R, atol=1e-13)
    assert np.allclose(np.linalg.matrix_power(R, N), np.eye(fourier.size(H_)), atol=1e-10)
