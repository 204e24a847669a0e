"""The command line as a user meets it: results, JSON keys, and one-line errors."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from clearance_hbm.cli import main

ROOT = Path(__file__).resolve().parents[1]


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_point_default_case_json(capsys):
    code, out, err = run(capsys, "point", "--json")
    assert code == 0
    data = json.loads(out)
    for key in ("omega", "mean", "max", "min", "rms", "converged", "residual_norm", "regime",
                "coefficients"):
        assert key in data
    assert data["converged"] and len(data["coefficients"]) == 25
    assert data["omega"] == 0.6 and data["max"] > data["mean"] > data["min"]


def test_point_omega_units_agree(capsys):
    _, out1, _ = run(capsys, "point", "--json", "--I", "4", "--K", "1", "--omega", "0.8")
    _, out2, _ = run(capsys, "point", "--json", "--I", "4", "--K", "1", "--omega", "0.4",
                     "--omega-unit", "rad/s")
    a, b = json.loads(out1), json.loads(out2)
    assert a["omega_rad_s"] == pytest.approx(0.4)
    assert np.allclose(a["coefficients"], b["coefficients"], atol=1e-12)


def test_point_toml_and_set(capsys, tmp_path):
    code, out, _ = run(capsys, "point", str(ROOT / "clearance_hbm/examples/fig14.toml"), "--json",
                       "--set", "b=0.2")
    code2, out2, _ = run(capsys, "point", "--json", "--b", "0.2")
    assert code == code2 == 0
    assert np.allclose(json.loads(out)["coefficients"], json.loads(out2)["coefficients"])


def test_point_human_readable(capsys):
    code, out, _ = run(capsys, "point", "--omega", "0.9")
    assert code == 0 and "regime" in out and "converged" in out


@pytest.mark.parametrize("argv, message", [
    (["--samples", "10", "--harmonics", "12"], "samples must be >= 2*harmonics+1 = 25"),
    (["--b", "0"], "b must be > 0"),
    (["--alpha", "-1"], "alpha must be >= 0"),
    (["--I", "0"], "I must be > 0"),
    (["--K", "-2"], "K must be > 0"),
    (["--zeta", "-0.1"], "zeta must be >= 0"),
    (["--b", "nan"], "--b: must be a finite number"),
    (["--Fp", "inf"], "--Fp: must be a finite number"),
    (["--omega", "0"], "omega must be > 0"),
    (["--omega", "-1"], "omega must be > 0"),
    (["--harmonics", "0"], "harmonics must be an integer >= 1"),
    (["--harmonics", "1.5"], "--harmonics: must be an integer"),
    (["--subharmonic", "0"], "subharmonic must be an integer >= 1"),
    (["--subharmonic", "20", "--harmonics", "12"], "harmonics must be >= 20"),
    (["--C", "0.1", "--zeta", "0.1"], "not both"),
    (["--b-plus", "0.1"], "needs both --b-plus and --b-minus"),
    (["--set", "bogus=1"], "unknown parameter"),
    (["--case", "nope"], "invalid choice"),
])
def test_bad_input_one_line_and_exit_2(capsys, argv, message):
    code, out, err = run(capsys, "point", *argv)
    assert code == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_bad_toml_key(capsys, tmp_path):
    f = tmp_path / "m.toml"
    f.write_text('model = "sdof"\nalpha = 0.2\nb = 0.1\nzeta = 0.02\nFm = 0.05\nFp = 0.01\n'
                 'beta = 3\n')
    code, _, err = run(capsys, "point", str(f))
    assert code == 2 and "unknown key(s) beta" in err and len(err.strip().splitlines()) == 1


def test_argparse_errors_exit_2_in_one_line():
    proc = subprocess.run([sys.executable, "-m", "clearance_hbm.cli", "point", "--b"],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1


def test_non_convergence_is_reported_and_exit_1(capsys):
    code, out, err = run(capsys, "point", "--json", "--omega", "0.686", "--max-iter", "2",
                         "--no-fallback")
    assert code == 1
    assert json.loads(out)["converged"] is False
    assert "did not converge after" in err and "residual" in err


def test_simulate_json(capsys):
    code, out, err = run(capsys, "simulate", "--json", "--omega", "0.9", "--quiet")
    assert code == 0
    data = json.loads(out)
    for key in ("omega", "mean", "max", "min", "rms", "period", "regime"):
        assert key in data
    assert data["period"] == 1


def test_simulate_bad_input(capsys):
    code, _, err = run(capsys, "simulate", "--alpha", "-0.5")
    assert code == 2 and "alpha must be >= 0" in err


def test_kinsol_output_stays_clean():
    """KINSOL prints its flags from compiled code; the JSON on stdout must still parse."""
    proc = subprocess.run([sys.executable, "-m", "clearance_hbm.cli", "point", "--method",
                           "kinsol", "--omega", "0.78", "--json"],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0
    assert json.loads(proc.stdout)["converged"] is True
    assert "WARNING" not in proc.stderr


def test_plots_are_written(capsys, tmp_path):
    for command in ("point", "simulate"):
        png = tmp_path / f"{command}.png"
        code, _, err = run(capsys, command, "--omega", "0.9", "--plot", str(png), "--json")
        assert code == 0 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert "plot written" in err


def test_simulate_reports_coefficients_in_hbm_convention(capsys):
    _, out_p, _ = run(capsys, "point", "--json", "--omega", "0.9")
    _, out_s, _ = run(capsys, "simulate", "--json", "--omega", "0.9", "--quiet")
    hbm, sim = json.loads(out_p)["coefficients"], json.loads(out_s)["coefficients"]
    assert len(sim) == 25
    assert np.max(np.abs(np.array(hbm) - np.array(sim))) < 1e-4


def test_simulate_sample_settings_checked(capsys):
    code, _, err = run(capsys, "simulate", "--harmonics", "20", "--samples", "30")
    assert code == 2 and "samples must be >= 2*harmonics+1 = 41" in err
