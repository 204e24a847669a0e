"""NLvib's example 03 as an external test (issue 15): its special points by our curve, the same
whatever the far gap (b_minus = 10, 1e3, 1e6) or written as a one-sided contact. References:
folds where NLvib's curve turns (0.7556 and 0.6534 rad/s) and shooting's period doublings
(0.75558, 0.7388) and Neimark-Sacker points (0.617-0.621, 0.5819), measured in issue 15."""

import numpy as np
import pytest

from clearance_hbm.frf import FRFOptions, frequency_response
from formulation.model_io import load_model, model_from_dict, model_to_dict
from formulation.residual import HBSettings
from studies.nlvib_examples import EXAMPLE


def _model(b_minus: float | None):
    m = load_model(EXAMPLE)
    if b_minus is None:
        return m
    d = model_to_dict(m)
    d["clearance"][0]["b_minus"] = b_minus
    return model_from_dict(d)


@pytest.mark.slow
def test_special_points_independent_of_the_far_gap():
    counts = []
    for b_minus in (None, 10.0, 1e3, 1e6):
        r = frequency_response(_model(b_minus), 0.8, 0.5, HBSettings(21, 1024),
                               FRFOptions(branch_switching=False))
        assert r.status == "complete", r.status_reason
        b = r.branches[0]
        counts.append(len(b))
        sp = {k: sorted(s.omega for s in r.special_points if s.kind == k)
              for k in ("fold", "period_doubling", "neimark_sacker")}
        assert np.allclose(sp["fold"], [0.6534, 0.7556], atol=2e-4), sp
        assert np.allclose(sp["period_doubling"], [0.7388, 0.75558], atol=1e-3), sp
        assert len(sp["neimark_sacker"]) == 2, sp
        assert abs(sp["neimark_sacker"][0] - 0.5819) < 1e-3
        assert 0.616 < sp["neimark_sacker"][1] < 0.622
        assert b.liouville_failures == 0, b.message
    assert max(counts) <= 1.2 * min(counts), counts


@pytest.fixture(scope="module")
def h32_response():
    """Both doublings and their period-2 branch, resolved at H = 32 (at NLvib's H = 21 the
    doubled system does not bifurcate: see the test below)."""
    return frequency_response(load_model(EXAMPLE), 0.8, 0.5, HBSettings(32, 2048))


@pytest.mark.slow
def test_period_two_branch_is_followed_between_the_doublings_at_h32(h32_response):
    r = h32_response
    assert r.status == "complete", r.status_reason
    pd = sorted(s.omega for s in r.special_points
                if s.kind == "period_doubling" and s.branch == 0)
    assert np.allclose(pd, [0.7388, 0.75558], atol=2e-4), pd  # shooting, issue 15
    children = [b for b in r.branches if b.q == 2]
    assert len(children) == 1, [b.message for b in r.branches]
    b = children[0]
    w = b.omega
    # from the doubling at 0.75558 down to the other one, where it rejoins its parent (the
    # HBM's rejoin is 1.4e-3 above shooting's doubling at 0.7388: measured 0.74023)
    assert abs(w[0] - 0.75558) < 2e-4 and b.rejoin is not None, b.message
    assert 0.738 < w.min() and abs(w[-1] - 0.7388) < 2e-3, (w.min(), w[-1])


def _shooting_check(model, omega: float, coefficients: np.ndarray, q: int):
    from formulation import fourier
    from simulation.shooting import shoot
    tau = np.array([0.0])
    x0 = fourier.evaluate(coefficients, tau)[:, 0]
    v0 = (omega / q) * fourier.evaluate(coefficients, tau, 1)[:, 0]
    sh = shoot(model, omega, np.concatenate([x0, v0]), q)
    assert sh.converged, sh.message
    return sh, float(np.abs(sh.state0[:model.ndof] - x0).max())


@pytest.mark.slow
def test_stability_agrees_with_shooting_at_sampled_points_at_h32(h32_response):
    """Hill's verdict against shooting's monodromy at about a dozen points of each branch
    (those with | |mu| - 1 | > 0.02); the largest |mu| to 1e-3 times max(1, |mu|) where the
    HBM orbit equals shooting's to 3e-5. On the unstable period-1 stretch at Omega
    0.674-0.689, where |mu| is 2.6-3.4, Hill at H 32 is 1.3e-4 to 1.5e-3 off shooting (5.7e-4
    of |mu| at most, measured at each of its 7 points): absolute 1e-3 holds at only some of
    them, and which of them the sample takes depends on the steps."""
    model = load_model(EXAMPLE)
    checked = 0
    for b in h32_response.branches:
        for p in b.points[::max(1, len(b) // 12)]:
            if abs(np.abs(p.multipliers).max() - 1.0) <= 0.02:
                continue  # next to a bifurcation, where shooting's Newton is ill-conditioned
            sh, mismatch = _shooting_check(model, p.omega, p.coefficients, b.q)
            if abs(sh.max_multiplier - 1.0) > 0.02:
                assert p.stable == sh.stable, (b.q, p.omega, p.multipliers, sh.multipliers)
                checked += 1
            if mismatch < 3e-5:
                assert abs(np.abs(p.multipliers).max() - sh.max_multiplier) < \
                    1e-3 * max(1.0, sh.max_multiplier), \
                    (b.q, p.omega, p.multipliers, sh.multipliers)
    assert checked >= 15, checked


@pytest.mark.slow
def test_at_h21_the_doublings_say_why_no_period_two_branch_starts():
    """At H = 21 Hill's multiplier -1 is a near miss (a complex pair 1.7e-3 off Im = nu/2):
    the doubled system's odd-harmonic Jacobian keeps its sign across both doublings, so
    there is no branch to switch onto; the special points and the message say so."""
    r = frequency_response(load_model(EXAMPLE), 0.8, 0.5, HBSettings(21, 1024))
    pds = [s for s in r.special_points if s.kind == "period_doubling"]
    assert len(pds) == 2 and len(r.branches) == 1
    for s in pds:
        assert "near miss" in s.detail and "H = 21" in s.detail, s.detail
    assert "was not switched onto" in r.message
