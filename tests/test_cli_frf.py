"""The ``frf`` and ``validate`` commands as a user meets them: files written, the CSV header,
the validation table, JSON output and one-line errors with exit status 2."""

import csv
import json

import pytest

from clearance_hbm.cli import main
from clearance_hbm.results_io import load_response
from formulation import fourier
from formulation.cases import case2

PNG = b"\x89PNG\r\n\x1a\n"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def result_dir(tmp_path_factory):
    """One small frf run on the default case (Fig. 8's Case 2), shared by the tests below."""
    out = tmp_path_factory.mktemp("frf")
    code = main(["frf", "--omega-start", "0.5", "--omega-end", "0.7", "--out", str(out),
                 "--quiet"])
    assert code == 0
    return out


def test_frf_writes_its_files(result_dir):
    for name in ("branches.csv", "response.json"):
        assert (result_dir / name).is_file()
    for name in ("frf.png", "frf_rms.png"):
        assert (result_dir / name).read_bytes()[:8] == PNG
    response = load_response(result_dir)
    assert response.model == case2()  # the default case
    b0 = response.branches[0]
    assert b0.omega[0] == 0.5 and b0.omega[-1] == 0.7


def test_frf_csv_header_and_rows(result_dir):
    with (result_dir / "branches.csv").open(newline="") as fh:
        table = list(csv.reader(fh))
    header, rows = table[0], table[1:]
    wanted = ["branch", "q", "omega", "mean", "max", "min", "rms", "stable"]
    assert all(name in header for name in wanted)
    positions = [header.index(name) for name in wanted]
    assert positions == sorted(positions)  # in this order
    coef = fourier.labels(12)
    start = header.index("c0")
    assert header[start:start + len(coef)] == coef and start > header.index("stable")
    assert rows and all(len(r) == len(header) for r in rows)
    col = {name: k for k, name in enumerate(header)}
    for r in rows:
        assert r[col["branch"]] == "0" and r[col["q"]] == "1"
        assert r[col["stable"]] in ("true", "false")
        assert float(r[col["max"]]) >= float(r[col["mean"]]) >= float(r[col["min"]])
        assert 0.5 <= float(r[col["omega"]]) <= 0.7
        assert float(r[col["c0"]]) == pytest.approx(float(r[col["mean"]]), abs=1e-15)


def test_validate_prints_a_table(result_dir, capsys):
    code, out, err = run(capsys, "validate", result_dir, "--points", "3")
    assert code == 0, err
    lines = out.strip().splitlines()
    assert lines[0].split()[:3] == ["branch", "q", "Omega"]
    body = [ln for ln in lines[2:-3]]
    assert len(body) == 3 and all(ln.rstrip().endswith("ok") for ln in body)
    assert lines[-3].startswith("3 point(s) checked, 0 failed")
    assert lines[-2].startswith("Both methods afresh") and "verdict at 0 of 3" in lines[-2]
    assert lines[-1].startswith("The orbit monodromy's largest |mu| against shooting's")


def test_validate_json(result_dir, capsys):
    code, out, _ = run(capsys, "validate", result_dir, "--points", "2", "--json")
    assert code == 0
    rows = json.loads(out)
    assert len(rows) == 2
    for r in rows:
        assert r["converged"] and r["error"] < 1e-4 and r["stability_agrees"] is True
        assert r["hill_agrees"] is True and r["orbit_agrees"] is True
        assert 0.5 <= r["Omega"] <= 0.7


def test_frf_json(capsys, tmp_path):
    code, out, _ = run(capsys, "frf", "--omega-start", "0.6", "--omega-end", "0.65", "--out",
                       tmp_path, "--quiet", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["branches"][0]["Omega_range"] == [0.6, 0.65]
    assert data["branches"][0]["q"] == 1 and data["special_points"] == []
    assert {f.rsplit("/", 1)[-1] for f in data["files"]} == {
        "branches.csv", "response.json", "frf.png", "frf_rms.png"}


def error_lines(err: str) -> list[str]:
    return [ln for ln in err.strip().splitlines() if "error" in ln]


@pytest.mark.parametrize("argv, message", [
    (["--omega-start", "-1"], "omega-start must be > 0"),
    (["--omega-end", "0"], "omega-end must be > 0"),
    (["--harmonics", "0"], "harmonics must be an integer >= 1"),
    (["--samples", "10"], "samples must be >= 2*harmonics+1"),
    (["--omega-start", "nan"], "--omega-start: must be a finite number"),
    (["--omega-start", "0.6", "--omega-end", "0.6"], "omega_start and omega_end must differ"),
    (["--max-step", "-0.1"], "max-step must be > 0"),
])
def test_frf_bad_input_exit_2_one_line(capsys, tmp_path, argv, message):
    code, out, err = run(capsys, "frf", "--quiet", "--out", tmp_path / "x", *argv)
    assert code == 2
    errors = error_lines(err)
    assert len(errors) == 1 and message in errors[0], err
    assert "Traceback" not in err and errors[0] == err.strip().splitlines()[-1]
    assert not (tmp_path / "x").exists()  # nothing written


def test_validate_of_an_empty_directory(capsys, tmp_path):
    code, _, err = run(capsys, "validate", tmp_path)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "has no response.json" in err
    code, _, err = run(capsys, "validate", tmp_path / "missing")
    assert code == 2 and "does not exist" in err and len(err.strip().splitlines()) == 1
