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
