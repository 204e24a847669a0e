"""Parameter sweeps (``clearance-hbm sweep``, :mod:`clearance_hbm.sweep`): the same results from
a local pool with 1 and 2 workers and from a real Dask cluster (a ``dask scheduler`` and two
``dask worker`` processes on 127.0.0.1), every task equal to a direct frequency response,
nothing lost when a worker or the driver is killed, failed tasks recorded, bad input refused in
one line, and the sub-harmonic map study."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from clearance_hbm import cli_sweep
from clearance_hbm.branch import Branch, BranchPoint, FrequencyResponse, SpecialPoint
from clearance_hbm.frf import frequency_response
from clearance_hbm.peaks import find_peaks
from clearance_hbm.results_io import save_response
from clearance_hbm.sweep import (Grid, Sample, SweepSpec, load_sweep, parse_grid, parse_range,
                                 parse_sample, run_sweep)
from clearance_hbm.sweep_store import MANIFEST, SUMMARY
from clearance_hbm.sweep_summary import _hysteresis_width, _unstable_fraction, model_at
from formulation import cases
from formulation.errors import InputError
from formulation.residual import HBSettings

ROOT = Path(__file__).resolve().parent.parent
PNG = b"\x89PNG\r\n\x1a\n"
#: four tasks: alpha 0.1 (one period-1 branch) and 0.25 (a period-2 branch between two
#: doublings) at two excitation levels, H = 3 so that each takes a fraction of a second
ARGS = ["--case", "fig12", "--grid", "alpha=0.1,0.25", "--grid", "Fp=0.25,0.3",
        "--omega-start", "1.0", "--omega-end", "2.0", "--harmonics", "3", "--samples", "64",
        "--max-period", "2", "--quiet"]
TIMING = re.compile(r" in [0-9.e+-]+ s")


def parse(*argv):
    from clearance_hbm.cli import _Parser

    parser = _Parser(prog="clearance-hbm")
    cli_sweep.add_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(["sweep", *argv])


def spec_of(*argv) -> SweepSpec:
    return cli_sweep.build_spec(parse(*argv))


def comparable(df: pd.DataFrame) -> pd.DataFrame:
    """The summary without what differs between runs of the same results: the task's time,
    the worker's name and the times inside the messages."""
    out = df.drop(columns=["seconds", "worker"]).copy()
    out["message"] = [TIMING.sub("", m) for m in out["message"]]
    return out


def assert_same_sweep(a: Path, b: Path) -> None:
    sa, sb = load_sweep(a), load_sweep(b)
    pd.testing.assert_frame_equal(comparable(sa.summary), comparable(sb.summary),
                                  check_exact=True)
    pd.testing.assert_frame_equal(sa.branch_table(), sb.branch_table(), check_exact=True)


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The four-task sweep, uninterrupted, on a local pool of two workers."""
    out = tmp_path_factory.mktemp("reference")
    report = run_sweep(spec_of(*ARGS), out, workers=2, progress=False)
    assert report.status == "complete" and report.computed == 4 and report.failed == 0
    return out


# -- grid specs ---------------------------------------------------------------------------------
def test_grid_and_range_syntax():
    assert parse_grid("alpha=0:1:5").values == (0.0, 0.25, 0.5, 0.75, 1.0)
    assert parse_grid(" b = 0.1, 0.3 ").values == (0.1, 0.3)
    assert parse_grid("Fp=0.2") == Grid("Fp", (0.2,))
    assert parse_range("Fm=0.03:0.08") == ("Fm", 0.03, 0.08)
    assert parse_sample("sobol:8") == ("sobol", 8)
    for bad, words in (("", "empty"), ("alpha", "NAME=VALUES"), ("alpha=", "no values"),
                       ("=0:1:3", "NAME=VALUES"), ("alpha=0:1", "START:STOP:COUNT"),
                       ("alpha=0:1:0", "COUNT must be >= 1"), ("alpha=0:1:x", "integer"),
                       ("alpha=a:1:3", "not a number"), ("alpha=0:1:1", "COUNT 1"),
                       ("alpha=0.1,0.1", "repeated"), ("alpha=0:nan:3", "finite")):
        with pytest.raises(InputError, match=words):
            parse_grid(bad)
    for bad in ("Fm=0.08:0.03", "Fm=1", "Fm=0:1:2"):
        with pytest.raises(InputError):
            parse_range(bad)
    for bad in ("sobol", "halton:8", "sobol:0", "sobol:x"):
        with pytest.raises(InputError):
            parse_sample(bad)


def test_tasks_grid_order_and_sobol_sample():
    base = cases.fig12()
    spec = SweepSpec(base, (Grid("alpha", (0.1, 0.2)), Grid("Fp", (0.2, 0.25, 0.3))),
                     Sample(4, (("Fm", 0.2, 0.3), ("zeta", 0.01, 0.02)), seed=3))
    tasks = spec.tasks()
    assert spec.size == len(tasks) == 24 and [t.index for t in tasks] == list(range(24))
    assert spec.parameters == ("alpha", "Fp", "Fm", "zeta")
    p = [t.parameters for t in tasks]
    assert [(q["alpha"], q["Fp"]) for q in p[::4]] == [(0.1, 0.2), (0.1, 0.25), (0.1, 0.3),
                                                       (0.2, 0.2), (0.2, 0.25), (0.2, 0.3)]
    sample = [(q["Fm"], q["zeta"]) for q in p[:4]]
    assert len(set(sample)) == 4 and all(0.2 <= a <= 0.3 and 0.01 <= z <= 0.02
                                         for a, z in sample)
    assert all(sample == [(q["Fm"], q["zeta"]) for q in p[k:k + 4]] for k in range(0, 24, 4))
    again = SweepSpec(base, spec.grid, Sample(4, spec.sample.ranges, seed=3)).tasks()
    assert [t.values for t in again] == [t.values for t in tasks]  # seeded: reproducible
    other = SweepSpec(base, spec.grid, Sample(4, spec.sample.ranges, seed=4)).tasks()
    assert other[0].values != tasks[0].values
    # the model at a point: derived scalars (zeta, Fm) after K and I
    m = model_at(base, {"zeta": 0.02, "K": 4.0, "Fp": 0.1})
    assert m.K == 4.0 and math.isclose(m.C, 2 * 0.02 * math.sqrt(4.0)) and \
        math.isclose(m.excitation.harmonics[0].amplitude, 0.1)


def test_spec_refuses_bad_parameters():
    base = cases.fig12()
    with pytest.raises(InputError, match="unknown parameter 'beta'.*alpha"):
        SweepSpec(base, (Grid("beta", (1.0, 2.0)),))
    with pytest.raises(InputError, match="omega is the axis"):
        SweepSpec(base, (Grid("omega", (1.0, 2.0)),))
    with pytest.raises(InputError, match="nothing to sweep"):
        SweepSpec(base)
    with pytest.raises(InputError, match="more than once"):
        SweepSpec(base, (Grid("alpha", (0.1,)),), Sample(4, (("alpha", 0.0, 1.0),)))
    with pytest.raises(InputError, match="unknown measure"):
        SweepSpec(base, (Grid("alpha", (0.1,)),), measures=("loudness",))


# -- local pool ---------------------------------------------------------------------------------
def test_every_task_equals_a_direct_frequency_response(reference, tmp_path):
    """Each task's stored branches equal the frf CSV of a direct run at its parameters (written
    by results_io, not by the sweep), and its summary the direct run's special points and
    peaks."""
    sweep = load_sweep(reference)
    spec = sweep.spec
    assert len(sweep.summary) == 4 and set(sweep.summary["status"]) == {"ok"}
    for _, row in sweep.summary.iterrows():
        model = cases.fig12().with_parameters(alpha=row["alpha"], Tp=row["Fp"])
        w_r = model.reference_frequency()
        response = frequency_response(model, 1.0 * w_r, 2.0 * w_r, HBSettings(3, 64),
                                      spec.options)
        save_response(response, tmp_path / str(row["task"]))
        csv = pd.read_csv(tmp_path / str(row["task"]) / "branches.csv",
                          keep_default_na=False, na_values=[""])
        table = sweep.branch_table(int(row["task"]))
        assert len(table) == len(csv) > 10
        for col in csv.columns:
            if col in ("regime",):
                assert list(table[col]) == list(csv[col]), col
            elif col == "stable":
                assert list(table[col]) == [v == "true" or v is True for v in csv[col]]
            else:
                np.testing.assert_array_equal(table[col].to_numpy(float),
                                              csv[col].to_numpy(float), err_msg=col)
        assert (table["alpha"] == row["alpha"]).all() and (table["task"] == row["task"]).all()
        kinds = [sp.kind for sp in response.special_points]
        assert row["folds"] == kinds.count("fold")
        assert row["period_doublings"] == kinds.count("period_doubling")
        assert row["branches"] == len(response.branches)
        assert row["subharmonic"] == any(b.q == 2 and len(b) for b in response.branches)
        peaks = find_peaks(response, "p2p")
        assert [p["Omega"] for p in row["p2p_peaks"]] == [p.Omega for p in peaks]
        assert [p["order"] for p in row["p2p_peaks"]] == [p.order for p in peaks]
        top = max((p.value for p in peaks), default=math.nan)
        assert row["p2p_highest_peak"] == top or (math.isnan(top) and
                                                  math.isnan(row["p2p_highest_peak"]))
        p2p = np.concatenate([b.column("p2p") for b in response.branches])
        assert row["p2p_highest"] == max(p2p.max(), -math.inf if math.isnan(top) else top)
    by = sweep.summary.set_index(["alpha", "Fp"])
    assert not by.loc[(0.1, 0.25), "subharmonic"] and by.loc[(0.25, 0.25), "subharmonic"]
    iv = by.loc[(0.25, 0.25), "pd_intervals"][0]
    assert iv["closed"] and iv["genuine"] and iv["q"] == 2 and 1.05 < iv["lo"] < iv["hi"] < 1.95


def test_one_worker_equals_two_workers(reference, tmp_path):
    report = run_sweep(spec_of(*ARGS), tmp_path, workers=1, progress=False)
    assert (report.computed, report.skipped, report.failed) == (4, 0, 0)
    assert_same_sweep(reference, tmp_path)
    workers = set(load_sweep(tmp_path).summary["worker"])
    assert len(workers) == 1 and len(set(load_sweep(reference).summary["worker"])) == 2


def test_files_are_open_formats_with_a_manifest(reference):
    summary = pd.read_parquet(reference / SUMMARY)  # the one-line read
    assert sorted(summary["task"]) == [0, 1, 2, 3]
    assert {"alpha", "Fp", "status", "p2p_highest_stable_peak", "hysteresis_width",
            "unstable_fraction", "neimark_sacker"} <= set(summary.columns)
    branches = pd.read_parquet(reference / "branches.parquet")
    assert {"task", "alpha", "Fp", "branch", "q", "Omega", "max", "stable", "c0", "s6"} <= \
        set(branches.columns)  # H = 3 doubled once: up to s6
    meta = json.loads((reference / MANIFEST).read_text())
    assert meta["H"] == 3 and meta["N"] == 64 and meta["tasks"] == 4
    assert meta["tolerances"]["continuation"]["tol"] == 1e-10
    assert meta["spec"]["grid"][0] == {"name": "alpha", "values": [0.1, 0.25]}
    assert meta["model"]["alpha"] == 0.25 and "casadi" in meta["versions"]
    assert meta["versions"]["clearance-hbm"] and meta["runs"][-1]["computed"] == 4
    for name in ("map_p2p_highest_peak", "map_p2p_highest_stable_peak", "map_hysteresis_width",
                 "map_subharmonic"):
        assert (reference / "maps" / f"{name}.png").read_bytes()[:8] == PNG


def test_rebuilt_branches_give_the_stored_columns(reference):
    """load_sweep(...).branches(task) rebuilds Branch objects from the stored coefficients:
    their summaries (recomputed from the coefficients) are the stored columns."""
    sweep = load_sweep(reference)
    task = int(sweep.summary.query("alpha == 0.25 and Fp == 0.25")["task"].iloc[0])
    table = sweep.branch_table(task)
    branches = sweep.branches(task)
    assert [b.q for b in branches] == [1, 2] and branches[1].parent == 0
    for b in branches:
        rows = table[table["branch"] == b.index]
        np.testing.assert_allclose(b.column("max"), rows["max"], rtol=0, atol=1e-12)
        assert list(b.stable) == [int(v) for v in rows["stable"]]


def test_resume_skips_completed_tasks_and_a_temporary_file_is_ignored(reference, tmp_path):
    import shutil

    shutil.copytree(reference, tmp_path / "s")
    gone = sorted((tmp_path / "s" / SUMMARY).glob("part-*.parquet"))[-1]
    gone.unlink()  # as if the driver had died before this task's summary part
    (tmp_path / "s" / SUMMARY / ".part-000003.parquet.dead.tmp").write_bytes(b"half a file")
    assert len(pd.read_parquet(tmp_path / "s" / SUMMARY)) == 3  # readers skip hidden files
    report = run_sweep(spec_of(*ARGS), tmp_path / "s", workers=1, progress=False)
    assert (report.tasks, report.computed, report.skipped) == (4, 1, 3)
    assert not list((tmp_path / "s" / SUMMARY).glob(".*.tmp"))
    assert_same_sweep(reference, tmp_path / "s")


def test_killed_driver_then_rerun(reference, tmp_path, capsys):
    """SIGKILL to the driver (and its pool) after some tasks: the parts written are whole, no
    process is left behind, and the same command run again computes only the rest; the final
    tables equal an uninterrupted run's."""
    import psutil

    out = tmp_path / "s"
    cmd = [sys.executable, "-m", "clearance_hbm.cli_sweep", *ARGS, "--workers", "1",
           "--out", str(out), "--json"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    children: set[int] = set()
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline:
            try:
                children |= {c.pid for c in psutil.Process(proc.pid).children(recursive=True)}
            except psutil.NoSuchProcess:
                pass
            if len(list((out / SUMMARY).glob("part-*.parquet"))) >= 1 or proc.poll() is not None:
                break
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=30)
    before = len(list((out / SUMMARY).glob("part-*.parquet")))
    assert 1 <= before < 4, "the driver finished before it could be killed"
    for pid in children:  # the pool's processes end with the driver
        try:
            psutil.Process(pid).wait(timeout=20)
        except psutil.NoSuchProcess:
            pass
    code = cli_sweep.main([*ARGS, "--workers", "1", "--out", str(out), "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0 and report["tasks"] == 4 and report["skipped"] == before
    assert report["computed"] == 4 - before and report["failed"] == 0
    assert report["status"] == "complete"
    assert_same_sweep(reference, out)
    again = run_sweep(spec_of(*ARGS), out, workers=1, progress=False)
    assert (again.computed, again.skipped) == (0, 4)  # nothing done twice


def test_a_dead_local_worker_is_replaced(reference, tmp_path):
    """A worker process killed mid-sweep breaks the pool: it is renewed and the tasks it held
    run again."""
    import psutil

    killed = []

    def kill_a_worker(result):
        if killed:
            return
        me = psutil.Process()
        workers = [p for p in me.children(recursive=True)
                   if "forkserver" not in " ".join(p.cmdline())]
        busy = [p for p in workers if p.cpu_percent(interval=0.05) > 0] or workers
        busy[0].kill()
        killed.append(busy[0].pid)

    report = run_sweep(spec_of(*ARGS), tmp_path, workers=2, progress=False,
                       on_result=kill_a_worker)
    assert killed and report.status == "complete" and report.computed == 4
    assert report.failed == 0
    assert_same_sweep(reference, tmp_path)


@pytest.mark.parametrize("deferred", [True, pytest.param(False, marks=pytest.mark.slow)],
                         ids=["command-line", "api"])
def test_ctrl_c_stops_the_sweep_and_keeps_what_was_written(reference, tmp_path, deferred):
    """SIGINT after the first result: under the command line's deferred interrupts the loop
    stops at its next check, in plain Python at once; either way the pool is stopped, the run
    is recorded as interrupted and the same sweep run again finishes it."""
    import contextlib

    from clearance_hbm.sweep import SweepInterrupted
    from continuation import interrupts

    def interrupt(result):
        os.kill(os.getpid(), signal.SIGINT)

    guard = interrupts.deferred() if deferred else contextlib.nullcontext()
    with guard, pytest.raises(SweepInterrupted) as info:
        run_sweep(spec_of(*ARGS), tmp_path, workers=1, progress=False, on_result=interrupt)
    report = info.value.report
    assert report.status == "interrupted" and 1 <= report.computed < 4
    assert "run the same command again" in report.message
    meta = json.loads((tmp_path / MANIFEST).read_text())
    assert meta["runs"][-1]["status"] == "interrupted"
    again = run_sweep(spec_of(*ARGS), tmp_path, workers=1, progress=False)
    assert (again.skipped, again.computed) == (report.computed, 4 - report.computed)
    assert_same_sweep(reference, tmp_path)


# -- failures are results -----------------------------------------------------------------------
def test_an_invalid_model_is_a_failed_task_not_an_aborted_sweep(tmp_path):
    args = ["--case", "fig12", "--grid", "alpha=-0.1,0.1", "--omega-start", "1.0",
            "--omega-end", "1.3", "--harmonics", "3", "--samples", "64", "--quiet",
            "--out", tmp_path, "--json"]
    assert cli_sweep.main(list(map(str, args))) == 0
    df = load_sweep(tmp_path).summary
    assert list(df["status"]) == ["failed", "ok"]
    assert "alpha = -0.1 is outside the model's domain" in df["message"][0]
    assert math.isnan(df["p2p_highest"][0]) and df["points"][1] > 5
    assert len(load_sweep(tmp_path).branch_table(0)) == 0
    report = run_sweep(spec_of(*args[:-3]), tmp_path, workers=1, progress=False)
    assert (report.computed, report.skipped, report.failed_total) == (0, 2, 1)
    report = run_sweep(spec_of(*args[:-3]), tmp_path, workers=1, progress=False,
                       retry_failed=True)
    assert (report.computed, report.skipped, report.failed) == (1, 1, 1)


# -- bad input ----------------------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("extra, words", [
    (["--grid", ""], "empty"),
    (["--grid", "alpha"], "NAME=VALUES"),
    (["--grid", "alpha=0:1"], "START:STOP:COUNT"),
    (["--grid", "alpha=0:1:0"], "COUNT must be >= 1"),
    (["--grid", "beta=0:1:3"], "unknown parameter 'beta'"),
    ([], "nothing to sweep"),
    (["--grid", "alpha=0.1", "--range", "Fm=0.1:0.2"], "--range needs --sample"),
    (["--grid", "alpha=0.1", "--workers", "0"], "--workers must be >= 1"),
])
def test_bad_input_is_one_line_and_exit_2(extra, words, tmp_path, capsys):
    code = cli_sweep.main(["--case", "fig12", "--out", str(tmp_path / "s"), *extra])
    err = capsys.readouterr().err
    assert code == 2 and words in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "s").exists()


def test_unreachable_scheduler_fails_fast(tmp_path, capsys):
    t = time.perf_counter()
    code = cli_sweep.main(["--case", "fig12", "--grid", "alpha=0.1,0.2", "--out",
                           str(tmp_path / "s"), "--scheduler", f"tcp://127.0.0.1:{_free_port()}"])
    err = capsys.readouterr().err
    assert code == 2 and time.perf_counter() - t < 5
    assert "cannot reach the Dask scheduler" in err and err.count("\n") == 1
    assert not (tmp_path / "s").exists()


def test_a_folder_with_another_spec_is_refused_unless_overwrite(reference, tmp_path, capsys):
    import shutil

    shutil.copytree(reference, tmp_path / "s")
    other = [a if a != "Fp=0.25,0.3" else "Fp=0.25" for a in ARGS]
    code = cli_sweep.main([*other, "--out", str(tmp_path / "s")])
    err = capsys.readouterr().err
    assert code == 2 and "holds a sweep with another spec" in err and "grid" in err
    assert len(pd.read_parquet(tmp_path / "s" / SUMMARY)) == 4  # untouched
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    assert cli_sweep.main([*other, "--out", str(tmp_path / "other")]) == 2
    assert "not empty and holds no sweep" in capsys.readouterr().err
    code = cli_sweep.main([*other, "--out", str(tmp_path / "s"), "--overwrite", "--json"])
    assert code == 0 and json.loads(capsys.readouterr().out)["computed"] == 2
    assert sorted(pd.read_parquet(tmp_path / "s" / SUMMARY)["Fp"]) == [0.25, 0.25]


def test_spec_file_gives_the_same_spec(tmp_path, capsys):
    path = tmp_path / "sweep.toml"
    path.write_text('case = "fig12"\nomega-start = 1.0\nomega_end = 2.0\nharmonics = 3\n'
                    'samples = 64\nmax-period = 2\n[grid]\nalpha = [0.1, 0.25]\n'
                    'Fp = "0.25,0.3"\n')
    args = parse("--spec", str(path), "--quiet")
    cli_sweep.load_spec_file(args)
    assert cli_sweep.build_spec(args).as_dict() == spec_of(*ARGS).as_dict()
    path.write_text('case = "fig12"\nloudness = 3\n')
    assert cli_sweep.main(["--spec", str(path)]) == 2
    assert "unknown key 'loudness'" in capsys.readouterr().err


# -- summary pieces on hand-made branches -------------------------------------------------------
def _branch(omegas, stable, special=()):
    model = cases.fig12()
    pts = [BranchPoint(w, np.zeros((1, 7)), None, s) for w, s in zip(omegas, stable)]
    return Branch(0, model, HBSettings(3, 64), pts,
                  [SpecialPoint(k, w, 0, i, np.zeros((1, 7))) for k, w, i in special])


def test_unstable_share_and_hysteresis_width_by_hand():
    # stable 1.0-1.2, unstable from the doubling at 1.25 to the one at 1.55, stable after;
    # an overhang 1.6-1.7-1.65 whose middle is unstable but covered by stable points
    b = _branch([1.0, 1.2, 1.3, 1.5, 1.6, 1.7, 1.65, 1.9, 2.0],
                [True, True, False, False, True, True, False, True, True],
                [("period_doubling", 1.25, 1), ("period_doubling", 1.55, 3),
                 ("fold", 1.7, 5), ("fold", 1.65, 6)])
    assert math.isclose(_unstable_fraction(b, 1.0, (1.0, 2.0)), 0.30, abs_tol=1e-12)
    response = FrequencyResponse(b.model, b.settings, [b])
    assert math.isclose(_hysteresis_width(response), 0.05, abs_tol=1e-12)
    assert math.isnan(_unstable_fraction(_branch([1.0, 2.0], [None, None]), 1.0, (1.0, 2.0)))


# -- a real Dask cluster ------------------------------------------------------------------------
@contextmanager
def dask_cluster(tmp_path: Path, workers: int = 2):
    """A ``dask scheduler`` and ``workers`` ``dask worker`` processes (no nanny, one thread
    each), every socket on 127.0.0.1; stopped on exit."""
    from distributed import Client

    dask = str(Path(sys.executable).parent / "dask")
    tmp_path.mkdir(parents=True, exist_ok=True)
    file = tmp_path / "scheduler.json"
    logs = []
    procs = []

    def start(args, name):
        log = open(tmp_path / f"{name}.log", "w")
        logs.append(log)
        procs.append(subprocess.Popen([dask, *args], cwd=ROOT, stdout=log, stderr=log))
        return procs[-1]

    try:
        start(["scheduler", "--host", "127.0.0.1", "--port", "0", "--dashboard-address",
               "127.0.0.1:0", "--scheduler-file", str(file)], "scheduler")
        deadline = time.monotonic() + 60
        while not file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        worker_procs = [start(["worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                               "--no-nanny", "--dashboard-address", "127.0.0.1:0",
                               "--preload", "clearance_hbm.sweep_summary",
                               "--name", f"w{i}"], f"worker{i}") for i in range(workers)]
        with Client(address, timeout=30, set_as_default=False) as client:
            client.wait_for_workers(workers, timeout=60)
            yield address, worker_procs, client
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for log in logs:
            log.close()


def test_dask_cluster_gives_the_same_results(reference, tmp_path):
    with dask_cluster(tmp_path) as (address, _, client):
        report = run_sweep(spec_of(*ARGS), tmp_path / "s", scheduler=address, progress=False)
        assert (report.computed, report.failed, report.status) == (4, 0, "complete")
        assert report.executor.startswith("Dask cluster at tcp://127.0.0.1:")
        ran_on = set(load_sweep(tmp_path / "s").summary["worker"])
        pids = set(client.run(os.getpid).values())
        assert {int(w.split(":")[1]) for w in ran_on} <= pids
    assert_same_sweep(reference, tmp_path / "s")


@pytest.mark.slow
def test_a_dask_worker_killed_mid_sweep_loses_nothing(reference, tmp_path):
    """One of the two worker processes is killed while it runs a task: the scheduler runs the
    task again on the other one, and the tables equal the local pool's."""
    with dask_cluster(tmp_path) as (address, procs, client):
        by_address = {addr: pid for addr, pid in client.run(os.getpid).items()}
        killed = []

        def kill_busy_worker(result):
            if killed:
                return
            for _ in range(200):
                busy = [a for a, keys in client.processing().items() if keys]
                if busy:
                    pid = by_address[busy[0]]
                    proc = next(p for p in procs if p.pid == pid)
                    proc.kill()
                    killed.append(pid)
                    return
                time.sleep(0.01)

        report = run_sweep(spec_of(*ARGS), tmp_path / "s", scheduler=address, progress=False,
                           on_result=kill_busy_worker)
        assert killed, "no worker was busy"
        assert report.status == "complete" and report.computed == 4 and report.failed == 0
        ran_on = list(load_sweep(tmp_path / "s").summary["worker"])
        assert len(client.nthreads()) == 1  # the killed worker is gone for good
        assert sum(int(w.split(":")[1]) == killed[0] for w in ran_on) <= 1
    assert_same_sweep(reference, tmp_path / "s")


# -- the study ----------------------------------------------------------------------------------
def test_study_subharmonic_map_quick(tmp_path):
    from studies import runner, subharmonic_map

    s = runner.run_module(subharmonic_map, quick=True, out=tmp_path)
    n = s["numbers"]
    assert n["cells"] == 4 and n["cells_failed"] == 0
    # F_p = 0.25 is the Fig. 13 case: a period-2 branch at alpha 0.15, none at 0
    assert n["Fp0.25_found"] == [False, True]
    # the criterion with our G and Omega_P1 (as the Fig. 13 study finds): it fails at 0.15
    assert n["Fp0.25_predicted"] == [False, False]
    assert n["cells_agree"] == n["cells"] - len(n["disagreements"])
    assert [0.15, 0.25, False, True] in n["disagreements"]
    # F_p = 0.25: the period-doubling locus from the alpha = 0.15 cell turns once, between the
    # cell without and the cell with a period-2 branch (the Fig. 13 study's locus closes at
    # alpha 0.1212 with n_max 12): the continuation agrees with the cells' responses
    ends = n["Fp0.25_region_ends_at_alpha"]
    assert len(ends) == 1 and 0.10 < ends[0] < 0.14
    assert n["Fp0.3_region_ends_at_alpha"]  # the other row's loci turn as well
    assert (tmp_path / "subharmonic_map.png").read_bytes()[:8] == PNG
    table = pd.read_csv(tmp_path / "subharmonic_map.csv")
    assert len(table) == 4 and set(table.columns) >= {"alpha", "Fp", "G", "Omega_P1", "l",
                                                      "predicted", "found", "agree"}
    assert (tmp_path / "sweep" / "maps" / "map_subharmonic.png").exists()
    assert n["sweep_tasks"] == [4, 4, 0, 0]


@pytest.mark.slow
def test_a_lost_cluster_stops_the_sweep_and_a_rerun_finishes_it(reference, tmp_path):
    """The scheduler is killed after the first task: the driver says so in one line and exits
    1 (the parts written are kept); the same command on a new cluster runs only the rest."""
    out = tmp_path / "s"
    with dask_cluster(tmp_path / "a", workers=1) as (address, _, client):
        scheduler = next(p for p in _children() if p.cmdline()[2:3] == ["scheduler"])
        cmd = [sys.executable, "-m", "clearance_hbm.cli_sweep", *ARGS, "--scheduler", address,
               "--out", str(out)]
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None and \
                not list((out / SUMMARY).glob("part-*.parquet")):
            time.sleep(0.02)
        scheduler.kill()
        _, err = proc.communicate(timeout=120)
    before = len(list((out / SUMMARY).glob("part-*.parquet")))
    assert proc.returncode == 1 and 1 <= before < 4
    assert err.count("\n") == 1 and "run the same command again" in err
    with dask_cluster(tmp_path / "b") as (address, _, _):
        report = run_sweep(spec_of(*ARGS), out, scheduler=address, progress=False)
    assert (report.skipped, report.computed, report.status) == (before, 4 - before, "complete")
    assert_same_sweep(reference, out)


def _children():
    import psutil

    return psutil.Process().children(recursive=False)


def test_a_task_that_kills_its_worker_is_told_from_its_neighbours(tmp_path):
    """The loop's bookkeeping when local workers die, with a pool whose task 2 always kills
    its worker (and so breaks every task the pool holds): its neighbours are run again, each
    alone, and complete; task 2 is recorded as failed after MAX_DEATHS deaths; nothing is
    lost."""
    import concurrent.futures as cf
    import threading
    from concurrent.futures.process import BrokenProcessPool

    from clearance_hbm.sweep import MAX_DEATHS, Pool, SweepReport, _Loop
    from clearance_hbm.sweep_store import SweepStore
    from clearance_hbm.sweep_summary import TaskResult

    class DyingPool(Pool):
        name = "a pool whose task 2 kills its worker"

        def __init__(self):
            super().__init__(self, capacity=2)
            self.held, self.runs = [], []

        def submit(self, fn, problem, job, task):
            fut = cf.Future()
            self.runs.append((task.index, sum(not f.done() for f in self.held)))
            if task.index == 2:
                for f in self.held + [fut]:
                    if not f.done():
                        f.set_exception(BrokenProcessPool("a worker died"))
                return fut
            self.held.append(fut)

            def finish():
                if not fut.done():
                    fut.set_result(TaskResult(task.index, task.values,
                                              {"status": "ok", "message": "done"}))
            threading.Timer(0.05, finish).start()
            return fut

        def renew(self):
            self.held = []
            self.generation += 1

    spec = SweepSpec(cases.fig12(), (Grid("alpha", (0.1, 0.15, 0.2, 0.25, 0.3)),))
    store = SweepStore(tmp_path, spec.summary_schema(), spec.branch_schema())
    store._mkdirs()
    pool = DyingPool()
    report = SweepReport(5)
    _Loop(spec, store, pool, report, False, None).run(spec.tasks())
    status = store.statuses()
    assert sorted(status) == [0, 1, 2, 3, 4] and report.computed == 5
    assert [status[i] for i in range(5)] == ["ok", "ok", "failed", "ok", "ok"]
    df = pd.read_parquet(tmp_path / SUMMARY).set_index("task")
    assert f"died while running this task ({MAX_DEATHS} times)" in df.loc[2, "message"]
    assert pool.generation == MAX_DEATHS
    # after the first death task 2 only ever ran with nothing else in the pool
    assert [held for index, held in pool.runs if index == 2][1:] == [0] * (MAX_DEATHS - 1)
