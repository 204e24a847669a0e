"""Hill's exponents followed from point to point (continuation.hill_tracking) against Hill's
full eigenproblem and selection at the same point, along whole frequency responses."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import continuation.hill_tracking as tracking
from clearance_hbm.frf import FRFOptions, frequency_response
from clearance_hbm.stability import hill_matrices
from continuation.floquet import centring, floquet
from formulation.cases import get_case
from formulation.residual import HBSettings


def _along(case: str, lo: float, hi: float, H: int):
    """Per point of the curve (no stability computed on it): the full result, and the result
    followed from the previous point's full one (or None)."""
    model = get_case(case)
    w = model.reference_frequency()
    settings = HBSettings(H, 256 * H // 12)
    branch = frequency_response(model, lo * w, hi * w, settings,
                                FRFOptions(stability=False, branch_switching=False)).branches[0]
    previous, out = None, []
    for i in range(len(branch)):
        D0, D1, D2, nu, trace = hill_matrices(branch.solution(i))
        full = floquet(D0, D1, D2, 1, H, nu, trace)
        got = None if previous is None else \
            tracking.track(D0, D1, D2, 1, H, nu, previous, trace)
        out.append((full, got))
        previous = full
    return out


def _same(a, b) -> float:
    return max(float(np.abs(b.multipliers - m).min()) for m in a.multipliers)


@pytest.mark.parametrize("case, lo, hi, H, most_full", [
    ("fig14", 0.2, 1.5, 24, 3),    # 254 followed points: 60 needed the full method before
    ("case2", 0.2, 1.6, 24, 4)])   # 290: 35 before
def test_followed_exponents_are_hills_along_a_whole_curve(case, lo, hi, H, most_full):
    """Wherever the tracker stands in, its multipliers are the full method's to 1e-9 (real ones
    exactly real, pairs exactly conjugate); it gives up at a handful of points only, the pair
    iteration standing in where following one by one fails (complex pairs splitting on the
    negative real axis, real multipliers meeting)."""
    rows = _along(case, lo, hi, H)[1:]
    followed = [(full, got) for full, got in rows if got is not None]
    assert len(rows) - len(followed) <= most_full
    assert max(_same(got, full) for full, got in followed) < 1e-9
    for _, got in followed:
        mu = got.multipliers
        assert np.all(np.abs(mu.imag) <= 1e-15 * np.abs(mu)) or \
            abs(mu[0] - np.conj(mu[1])) <= 1e-12 * abs(mu[0])


def test_the_pair_iteration_rescues_what_newton_one_by_one_cannot():
    """Following one by one fails at 28 of Fig. 14's 253 points at H 12 (61 before the line
    of a real multiplier was read from the multiplier and copies were re-centred); where it
    fails, the two-dimensional invariant subspace gives Hill's multipliers (to 1e-9; 3e-11 the
    largest difference measured) at most such points. (The tracker uses the pair from
    PAIR_FROM rows on; it is called here directly.)"""
    model = get_case("fig14")
    w = model.reference_frequency()
    settings = HBSettings(12, 256)
    branch = frequency_response(model, 0.2 * w, 1.5 * w, settings,
                                FRFOptions(stability=False, branch_switching=False)).branches[0]
    previous, failed, rescued = None, 0, 0
    for i in range(len(branch)):
        D0, D1, D2, nu, trace = hill_matrices(branch.solution(i))
        full = floquet(D0, D1, D2, 1, 12, nu, trace)
        if previous is not None and \
                tracking._one_by_one(D0, D1, D2, 1, 12, nu, previous, trace) is None:
            failed += 1
            got = tracking._pair(D0, D1, D2, 12, nu, previous, trace)
            if got is not None:
                rescued += 1
                assert _same(got, full) < 1e-9
        previous = full
    assert 10 <= failed <= 35 and rescued >= 0.8 * failed


@settings(max_examples=30, deadline=None)
@given(H=st.integers(2, 20), j=st.integers(-3, 3), seed=st.integers(0, 999))
def test_a_copy_moves_the_weight_by_whole_harmonics(H, j, seed):
    """shift_copy on a vector with no weight in the |j| highest orders of either sign: the
    mean harmonic index drops by exactly j, and the shift back restores the vector."""
    rng = np.random.default_rng(seed)
    size = 2 * H + 1
    v = rng.normal(size=size) + 1j * rng.normal(size=size)
    keep = H - abs(j)
    v[1 + 2 * keep:] = 0.0  # orders above H - |j| (cos and sin of each) empty
    m0 = centring(v[:, None], 1, H, signed=True)[0]
    moved = tracking.shift_copy(v, 1, H, j)
    assert centring(moved[:, None], 1, H, signed=True)[0] == pytest.approx(m0 - j, abs=1e-12)
    assert np.allclose(tracking.shift_copy(moved, 1, H, -j), v, atol=1e-14)


@settings(max_examples=30, deadline=None)
@given(ndof=st.integers(1, 3), H=st.integers(1, 20), seed=st.integers(0, 999))
def test_one_vectors_centring_is_the_selections(ndof, H, seed):
    """The tracker reads one eigenvector's m_bar in closed form (its own products, not
    continuation.floquet.centring's): the selection's to rounding, so that both re-centre and
    check the same copies; a real vector (the pair's real Ritz vectors) is centred exactly."""
    rng = np.random.default_rng(seed)
    size = ndof * (2 * H + 1)
    v = (rng.normal(size=size) + 1j * rng.normal(size=size)) * rng.uniform(size=size) ** 3
    assert tracking._m_bar(v, ndof, H) == \
        pytest.approx(centring(v[:, None], ndof, H, signed=True)[0], abs=1e-12)
    assert tracking._m_bar(v.real.copy(), ndof, H) == 0.0


def test_matrices_that_are_not_finite_give_none_not_an_exception():
    """The tracker is a cheap stand-in: where it cannot follow (here Hill matrices that are not
    finite) it says so, and the full method runs."""
    m = 25
    D2, D1, D0 = np.eye(m), 0.05 * np.eye(m), np.eye(m)
    previous = floquet(D0, D1, D2, 1, 12, 1.0, 0.05)
    with np.errstate(all="ignore"):
        for bad in (np.full((m, m), np.nan), np.full((m, m), np.inf)):
            assert tracking.track(bad, D1, D2, 1, 12, 1.0, previous, 0.05) is None
            assert tracking._pair(bad, D1, D2, 12, 1.0, previous, 0.05) is None
