"""Saving, loading and plotting frequency-response results; the model's dict round trip.

The branches here are assembled by hand from single-frequency solves (with made-up multipliers:
this tests the I/O, not the stability analysis).
"""

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from clearance_hbm.branch import (FOLD, NEIMARK_SACKER, PERIOD_DOUBLING, Branch, BranchPoint,
                                  FrequencyResponse, SpecialPoint)
from clearance_hbm.plots import plot_frequency_response, stability_runs
from clearance_hbm.point import solve_point
from clearance_hbm.results_io import (BASE_COLUMNS, CSV_NAME, JSON_NAME, load_response,
                                      save_response)
from formulation import (Clearance, ClearanceSpring, Damper, Excitation, Harmonic, InputError,
                         SdofModel, Spring, Torque, TorsionalChain, TwoDofModel, cases, fourier)
from formulation.model_io import load_model, model_from_dict, model_to_dict
from formulation.residual import HBSettings

EXAMPLES = Path(__file__).resolve().parents[1] / "clearance_hbm" / "examples"


# -- model_to_dict ------------------------------------------------------------------------------
def roundtrip(model):
    """Through JSON text, as response.json stores it."""
    return model_from_dict(json.loads(json.dumps(model_to_dict(model))))


def assert_same_model(a, b):
    assert a == b
    assert a.parameters() == b.parameters()
    assert list(a.parameters()) == list(b.parameters())  # same parameter vector order
    assert a.structure_key() == b.structure_key()


@pytest.mark.parametrize("name", sorted(cases.CASES))
def test_model_dict_roundtrip_of_builtin_cases(name):
    model = cases.CASES[name]()
    assert_same_model(roundtrip(model), model)


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.name)
def test_model_dict_roundtrip_of_examples(path):
    model = load_model(path)
    assert_same_model(roundtrip(model), model)


def test_model_dict_roundtrip_of_every_element_kind():
    two = TwoDofModel(1.5, 0.7, 0.03, 2.0, Clearance(0.1, 0.2, 0.05, sharpness=300.0),
                      Excitation(0.04, (Harmonic(0.01, 1, 0.3), Harmonic(0.002, 3, -1.0))),
                      drag=0.02)
    assert_same_model(roundtrip(two), two)
    assert_same_model(roundtrip(TwoDofModel(1, 2, 0.1, 1, Clearance.symmetric(0.2, 0.1))),
                      TwoDofModel(1, 2, 0.1, 1, Clearance.symmetric(0.2, 0.1)))
    chain = TorsionalChain(
        inertias=(1.0, 0.4, 2.5),
        connections=(Damper(2, None, 0.01),  # to ground, unnamed: auto name kept
                     ClearanceSpring(0, 1, 3.0, Clearance(0.0, 0.05, 0.08, 50.0), name="gear"),
                     Spring(1, 2, 7.0),
                     ClearanceSpring(2, None, 1.0, Clearance.symmetric(0.3, 0.2)),
                     Damper(0, 1, 0.02, name="d01")),
        torques=(Torque(0, Excitation(0.1, (Harmonic(0.05, 2, 0.5), Harmonic(0.01, 1, 0.1)))),
                 Torque(2, Excitation(-0.1))))
    back = roundtrip(chain)
    assert_same_model(back, chain)
    assert back.inertia_names == ("J0", "J1", "J2") and back.connections[0].name == "damper0"
    # a sub-harmonic-free harmonic list without order 1 first
    sd = SdofModel(1.0, 0.05, 1.0, Clearance.symmetric(0.25, 0.17),
                   Excitation(0.05, (Harmonic(0.01, 2, 0.2), Harmonic(0.02, 1, 0.0))))
    assert_same_model(roundtrip(sd), sd)


def test_connection_order_is_checked():
    d = model_to_dict(cases.clutch_rig())
    assert d["connection_order"] == ["clutch", "clutch_damping", "spline"]
    d["connection_order"] = ["clutch", "spline"]
    with pytest.raises(InputError, match="connection_order"):
        model_from_dict(d)


def test_model_to_dict_rejects_unknown_models():
    with pytest.raises(InputError, match="cannot write"):
        model_to_dict(object())


finite = st.floats(-10, 10, allow_nan=False)
positive = st.floats(1e-3, 1e3, allow_nan=False)


@st.composite
def sdof_models(draw):
    b_plus = draw(positive)
    b_minus = draw(st.one_of(st.just(b_plus), positive))
    sharp = draw(st.one_of(st.none(), positive))
    orders = draw(st.lists(st.integers(1, 5), unique=True, max_size=3))
    harmonics = tuple(Harmonic(draw(finite), k, draw(finite)) for k in orders)
    return SdofModel(draw(positive), draw(st.floats(0, 10)), draw(positive),
                     Clearance(draw(st.floats(0, 1)), b_plus, b_minus, sharp),
                     Excitation(draw(finite), harmonics))


@settings(max_examples=60, deadline=None)
@given(model=sdof_models())
def test_sdof_dict_roundtrip_property(model):
    assert_same_model(roundtrip(model), model)


# -- a hand-made frequency response -------------------------------------------------------------
def branch_from_solves(index, model, omegas, hb=HBSettings(), stable=None, multipliers=True,
                       parent=None, origin=None):
    pts = []
    for k, w in enumerate(omegas):
        sol = solve_point(model, w, hb)
        assert sol.converged
        n = 2 * model.ndof
        mu = (np.exp(1j * np.linspace(0.1, 3.0, n)) * (0.5 + 0.2 * k) if multipliers else None)
        st_flag = None if stable is None else stable[k]
        pts.append(BranchPoint(w, sol.coefficients.copy(), mu, st_flag, sol.iterations,
                               sol.residual_norm))
    return Branch(index, model, hb, pts, parent=parent, origin=origin,
                  message=f"branch {index} by hand", evaluations=17 + index)


@pytest.fixture(scope="module")
def response():
    model = cases.fig14()
    b0 = branch_from_solves(0, model, [0.5, 0.55, 0.6, 0.65, 0.7],
                            stable=[True, True, False, False, True])
    b0.special.append(SpecialPoint(FOLD, 0.575, 0, 1, b0.points[1].coefficients.copy(),
                                   b0.points[1].multipliers.copy(), "made up"))
    b0.special.append(SpecialPoint(NEIMARK_SACKER, 0.675, 0, 3, b0.points[3].coefficients.copy()))
    b0.points[4].stable = None  # not computed
    b0.points[4].multipliers = None
    # q = 2 on Fig. 12's case; the response's model stays Fig. 14 (a branch keeps its own)
    b1 = branch_from_solves(1, cases.fig12(), [1.4, 1.45], HBSettings(subharmonic=2),
                            stable=[False, True], parent=0, origin=0)
    b1.special.append(SpecialPoint(PERIOD_DOUBLING, 1.42, 1, 0, b1.points[0].coefficients.copy(),
                                   np.array([-1.0 + 0j, 0.3 + 0.1j]), "pd"))
    return FrequencyResponse(model, HBSettings(), [b0, b1],
                             options={"omega_range": [0.5, 0.7], "ds": 0.01, "name": "test"},
                             message="two branches")


def test_save_load_is_exact(response, tmp_path):
    paths = save_response(response, tmp_path / "out")
    assert [p.name for p in paths] == [CSV_NAME, JSON_NAME] and all(p.is_file() for p in paths)
    back = load_response(tmp_path / "out")
    assert back.model == response.model and back.settings == response.settings
    assert back.options == response.options and back.message == response.message
    assert len(back.branches) == len(response.branches)
    for a, b in zip(response.branches, back.branches):
        assert (b.index, b.q, b.parent, b.origin, b.message, b.evaluations) == \
            (a.index, a.q, a.parent, a.origin, a.message, a.evaluations)
        assert b.settings == a.settings and b.model == a.model
        assert len(b) == len(a)
        for p, r in zip(a.points, b.points):
            assert r.omega == p.omega and r.stable is p.stable
            assert (r.iterations, r.residual) == (p.iterations, p.residual)
            assert r.coefficients.shape == p.coefficients.shape
            assert r.coefficients.tobytes() == p.coefficients.tobytes()  # bitwise
            if p.multipliers is None:
                assert r.multipliers is None
            else:
                assert r.multipliers.dtype == complex
                assert np.array_equal(r.multipliers, p.multipliers)
        assert len(b.special) == len(a.special)
        for s, t in zip(a.special, b.special):
            assert (t.kind, t.omega, t.branch, t.index, t.detail) == \
                (s.kind, s.omega, s.branch, s.index, s.detail)
            assert t.coefficients.tobytes() == np.asarray(s.coefficients).tobytes()
            assert (t.multipliers is None) == (s.multipliers is None)
            if s.multipliers is not None:
                assert np.array_equal(t.multipliers, s.multipliers)
        assert np.array_equal(b.column("max"), a.column("max"))
    # and a second save of the reloaded result writes the same files
    save_response(back, tmp_path / "again")
    for name in (CSV_NAME, JSON_NAME):
        assert (tmp_path / "again" / name).read_text() == (tmp_path / "out" / name).read_text()


def test_csv_columns_and_values(response, tmp_path):
    save_response(response, tmp_path)
    with (tmp_path / CSV_NAME).open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    header = list(rows[0])
    H = HBSettings().harmonics
    assert header == (list(BASE_COLUMNS) + [f"mu{k}_{p}" for k in (1, 2) for p in ("re", "im")]
                      + fourier.labels(H))
    assert len(rows) == 7
    b0 = response.branches[0]
    first = rows[0]
    assert first["branch"] == "0" and first["q"] == "1"
    assert float(first["omega"]) == 0.5 and float(first["Omega"]) == 0.5  # w_r = 1
    assert first["stable"] == "true" and rows[2]["stable"] == "false" and rows[4]["stable"] == ""
    assert rows[4]["mu1_re"] == "" and rows[4]["max_abs_multiplier"] == ""
    assert float(first["max_abs_multiplier"]) == pytest.approx(0.5)
    assert float(first["max"]) == b0.column("max")[0]
    assert first["regime"] == b0.solution(0).regime().regime
    assert float(first["c0"]) == b0.points[0].coefficients[0, 0]
    assert rows[5]["q"] == "2" and rows[5]["branch"] == "1"
    meta = json.loads((tmp_path / JSON_NAME).read_text())
    assert meta["version"] == 1 and meta["reference_frequency"] == 1.0
    assert [b["q"] for b in meta["branches"]] == [1, 2]
    assert meta["branches"][1]["settings"]["subharmonic"] == 2
    assert [b["points"] for b in meta["branches"]] == [5, 2]
    assert [s["kind"] for s in meta["special_points"]] == [FOLD, NEIMARK_SACKER, PERIOD_DOUBLING]
    assert "model" in meta["branches"][1] and "model" not in meta["branches"][0]


def test_multi_dof_columns_are_prefixed(tmp_path):
    model = cases.clutch_rig()
    w = cases.CLUTCH_RIG_OMEGA
    hb = HBSettings(harmonics=6, samples=256)
    b = branch_from_solves(0, model, [w], hb, stable=[True])
    resp = FrequencyResponse(model, hb, [b])
    save_response(resp, tmp_path)
    with (tmp_path / CSV_NAME).open(newline="") as fh:
        header = next(csv.reader(fh))
    assert header[: len(BASE_COLUMNS)] == list(BASE_COLUMNS)
    assert [c for c in header if c.startswith("mu")] == [f"mu{k}_{p}" for k in range(1, 5)
                                                        for p in ("re", "im")]
    coef = header[len(BASE_COLUMNS) + 8:]
    assert coef == [f"dof{k}_{n}" for k in (0, 1) for n in fourier.labels(6)]
    back = load_response(tmp_path)
    assert back.model == model
    assert back.branches[0].points[0].coefficients.tobytes() == b.points[0].coefficients.tobytes()
    row = next(csv.DictReader((tmp_path / CSV_NAME).open(newline="")))
    assert math.isclose(float(row["Omega"]), w / model.reference_frequency(), rel_tol=1e-15)


# -- errors -------------------------------------------------------------------------------------
def test_load_missing_directory(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_response(tmp_path / "nowhere")
    with pytest.raises(InputError, match="has no"):
        load_response(tmp_path)


def test_load_wrong_version_and_garbage(response, tmp_path):
    save_response(response, tmp_path)
    meta_path = tmp_path / JSON_NAME
    meta = json.loads(meta_path.read_text())
    meta_path.write_text(json.dumps({**meta, "version": 99}))
    with pytest.raises(InputError, match="version 99"):
        load_response(tmp_path)
    meta_path.write_text("{not json")
    with pytest.raises(InputError, match="JSON"):
        load_response(tmp_path)
    meta_path.write_text(json.dumps({**meta, "branches": [{"index": 0}]}))
    with pytest.raises(InputError, match="garbled"):
        load_response(tmp_path)
    meta_path.write_text(json.dumps(meta))
    csv_path = tmp_path / CSV_NAME
    text = csv_path.read_text()
    csv_path.write_text(text.replace("true", "maybe", 1))
    with pytest.raises(InputError, match="stable"):
        load_response(tmp_path)
    csv_path.write_text("\n".join(text.splitlines()[:-1]) + "\n")  # one row short
    with pytest.raises(InputError, match="rows"):
        load_response(tmp_path)


def test_unsaveable_option_writes_nothing(response, tmp_path):
    bad = FrequencyResponse(response.model, response.settings, response.branches,
                            options={"callback": print})
    with pytest.raises(InputError, match="cannot be saved"):
        save_response(bad, tmp_path / "out")
    assert not (tmp_path / "out").exists()


# -- plots --------------------------------------------------------------------------------------
def test_stability_runs_split_and_connect():
    assert stability_runs([]) == []
    assert stability_runs([1, 1, 1]) == [(0, 3, 1)]
    runs = stability_runs([1, 1, 0, 0, 1])
    assert runs == [(0, 3, 1), (2, 5, 0), (4, 5, 1)]
    # every point in some run, and consecutive runs share a point (no gap when drawn)
    for (_, stop, _), (start, _, _) in zip(runs, runs[1:]):
        assert stop == start + 1
    assert sorted({i for a, b, _ in runs for i in range(a, b)}) == list(range(5))
    assert stability_runs(np.array([-1, 0, 0, 1])) == [(0, 2, -1), (1, 4, 0), (3, 4, 1)]
    assert stability_runs([0]) == [(0, 1, 0)]


@pytest.mark.parametrize("quantity", ["extremes", "rms"])
def test_plot_frequency_response_writes_png(response, tmp_path, quantity):
    path = plot_frequency_response(response, tmp_path / "sub" / f"{quantity}.png", quantity)
    data = path.read_bytes()
    assert path.stat().st_size > 1000 and data[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_rejects_unknown_quantity(response, tmp_path):
    with pytest.raises(InputError, match="quantity"):
        plot_frequency_response(response, tmp_path / "x.png", "phase")
