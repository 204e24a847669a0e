"""The folded trigonometric sums (formulation.folded_dft) against the dense products with the
sample basis they replace, for sample counts with and without factors of two."""

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formulation import fourier
from formulation.folded_dft import basis_rows, trig_series, trig_sums


def _dense(rows, N):
    tau = fourier.sample_times(N)
    return np.array([np.cos(m * tau) if kind == 0 else np.sin(m * tau) for m, kind in rows])


@settings(max_examples=40, deadline=None)
@given(H=st.integers(1, 30), N=st.integers(3, 700), k=st.integers(1, 4), seed=st.integers(0, 99))
def test_sums_and_series_equal_the_dense_products(H, N, k, seed):
    rows = basis_rows(H)
    C = _dense(rows, N)
    rng = np.random.default_rng(seed)
    v, a = rng.normal(size=(N, k)), rng.normal(size=(len(rows), k))
    V, A = ca.MX.sym("V", N, k), ca.MX.sym("A", len(rows), k)
    sums = np.array(ca.Function("s", [V], [trig_sums(rows, N, V)])(v))
    series = np.array(ca.Function("x", [A], [trig_series(rows, N, A)])(a))
    assert np.allclose(sums, C @ v, rtol=0, atol=1e-12 * N)
    assert np.allclose(series, C.T @ a, rtol=0, atol=1e-12 * len(rows))


@pytest.mark.parametrize("N", [256, 200, 45])
def test_any_order_and_row_order_up_to_twice_the_harmonics(N):
    # the Gram sums of the Jacobian: cos 0..2H then sin 1..2H, orders up to and beyond N/2
    H = 12
    rows = [(m, 0) for m in range(2 * H + 1)] + [(m, 1) for m in range(1, 2 * H + 1)]
    rows += [(N // 2, 0), (N - 3, 1)]
    v = np.random.default_rng(1).normal(size=(N, 3))
    V = ca.MX.sym("V", N, 3)
    got = np.array(ca.Function("s", [V], [trig_sums(rows, N, V)])(v))
    assert np.allclose(got, _dense(rows, N) @ v, rtol=0, atol=1e-11)


def test_derivatives_pass_through_the_folds():
    # the defining systems differentiate the Jacobian's graph: the folded graph's Jacobian is
    # the dense matrix
    rows, N = basis_rows(5), 64
    V = ca.MX.sym("V", N)
    J = np.array(ca.Function("j", [V], [ca.jacobian(trig_sums(rows, N, V), V)])(np.zeros(N)))
    assert np.allclose(J, _dense(rows, N), rtol=0, atol=1e-13)
