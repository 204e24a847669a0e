"""Interrupts and result folders (issue 13, items 1-3): SIGINT at random moments of a run gives
exit 130 and no result files, or a complete result identical to an uninterrupted run; output
paths are checked before any computation; a rerun replaces the whole set."""

import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from clearance_hbm.cli import main
from clearance_hbm.output import MARKER, result_directory

ARGS = ["frf", "--harmonics", "6", "--samples", "130", "--omega-start", "0.6", "--omega-end",
        "1.0", "--quiet"]


def _run(out: Path, delay: float | None) -> tuple[int, str]:
    proc = subprocess.Popen([sys.executable, "-c",
                             "import sys; from clearance_hbm.entry import main; sys.exit(main())",
                             *ARGS, "--out", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    if delay is not None:
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err


def _check_outcomes(tmp_path: Path, count: int, seed: int) -> None:
    ref = tmp_path / "ref"
    t0 = time.perf_counter()
    code, err = _run(ref, None)
    duration = time.perf_counter() - t0
    assert code == 0, err
    reference = (ref / "branches.csv").read_bytes()
    rng = random.Random(seed)
    outcomes = []
    for k in range(count):
        out = tmp_path / f"o{k}"
        code, err = _run(out, rng.uniform(0.05, 1.1 * duration))
        # -2: SIGINT arrived while the interpreter was exiting after its run (the shell
        # reports 130 too); the result it wrote is then whole
        assert code in (0, 130, -2), err
        if code == 130:
            lines = [ln for ln in err.strip().splitlines() if not ln.startswith("note:")]
            assert lines == ["clearance-hbm frf: interrupted"] or \
                lines == ["clearance-hbm: interrupted"], err
        if out.exists() or code == 0:
            assert (out / "branches.csv").read_bytes() == reference
            assert {p.name for p in out.iterdir()} == {p.name for p in ref.iterdir()}
        leftovers = [p for p in tmp_path.iterdir() if p.name.startswith(f".o{k}.")]
        assert not leftovers
        outcomes.append(code)
    assert 130 in outcomes


def test_interrupt_at_random_moments_quick(tmp_path):
    _check_outcomes(tmp_path, 4, seed=1)


@pytest.mark.slow
def test_interrupt_at_random_moments(tmp_path):
    _check_outcomes(tmp_path, 24, seed=2)


def test_rerun_replaces_the_whole_set(tmp_path, capsys):
    out = tmp_path / "o"
    assert main([*ARGS, "--out", str(out)]) == 0
    assert (out / "frf_rms.png").is_file() and (out / MARKER).is_file()
    assert main([*ARGS, "--no-stability", "--out", str(out)]) == 0
    assert not (out / "frf_rms.png").exists()  # nothing of the first run survives
    capsys.readouterr()


def test_failed_write_leaves_the_earlier_result(tmp_path):
    out = tmp_path / "o"
    with result_directory(out) as d:
        (d / "a.txt").write_text("first")
    with pytest.raises(RuntimeError):
        with result_directory(out) as d:
            (d / "a.txt").write_text("second")
            raise RuntimeError("disk full")
    assert (out / "a.txt").read_text() == "first"
    assert [p.name for p in tmp_path.iterdir()] == ["o"]


@pytest.mark.parametrize("out, message", [
    ("", "must name a folder"),
    ("/dev/null", "exists and is not a folder"),
    ("/proc/clearance-hbm-test/o", "cannot write"),
    ("FILE", "exists and is not a folder"),
    ("USER", "holds files that are not a clearance-hbm result"),
])
def test_bad_output_refused_before_any_work(out, message, tmp_path, capsys):
    if out == "FILE":
        out = str(tmp_path / "f.txt")
        Path(out).write_text("x")
    elif out == "USER":
        (tmp_path / "mine").mkdir()
        (tmp_path / "mine" / "thesis.tex").write_text("x")
        out = str(tmp_path / "mine")
    t = time.perf_counter()
    code = main([*ARGS, "--out", out])
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("note:")]
    assert code == 2 and message in err and len(lines) == 1, err
    assert time.perf_counter() - t < 2.0  # refused before the curve is computed


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_unwritable_folder(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert main([*ARGS, "--out", str(ro / "o")]) == 2
    finally:
        ro.chmod(0o700)
        shutil.rmtree(ro)


def test_plot_paths_checked_first(tmp_path, capsys):
    assert main(["point", "--plot", str(tmp_path / "out.txt")]) == 2
    assert "file type" in capsys.readouterr().err
    assert main(["point", "--plot", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err
