"""Sweep benchmark: the speed-up of 2 local workers over 1 on a 16-task grid, the per-task
overhead of the pool and the storage against the frequency response's own time, and the
projected time of a 10,000-task sweep on N workers.

    python benchmarks/bench_sweep.py [--harmonics 6] [--json]

All figures come from this one run (machine-dependent; compare the ratios). The grid is the
Fig. 12 case over alpha x F_p (4 x 4), Omega 1.0-2.0, with stability and switching onto
period-2 branches, so each task is a real frequency response with its summary.

What is measured:

- a control: the speed-up of 2 processes over 1 on a pure-Python CPU loop, just before and
  after the sweeps, i.e. what this machine gives two processes at the time (2 on idle cores;
  less when other processes hold them), to read the sweep's speed-up against.
- T1, T2: the whole sweep (pool start, every task, every part written) with 1 and 2 local
  workers, into fresh folders; the speed-up T1 / T2 and whether both give the same tables.
- the frequency response's own time: each task's ``frequency_response`` run directly in this
  process (no pool, no summary, no storage), and the task's time in the worker (frf plus its
  summary: peaks, folds, intervals, the branch table), from the summary's ``seconds``.
- the overhead per task, measured piece by piece: a no-op task's round trip through the pool
  (submit, pickle the arguments and the result, collect), the pickled size of a real task's
  arguments and result and their pickling time, and the time to write a task's two Parquet
  parts atomically (fsync and rename included); their sum against the frf's own time. The
  end-to-end figure (T1 - sum of task times) / 16 holds the pool's start-up as well.
- projection: 10,000 tasks on N workers = start-up + 10,000 x (mean task time) / (N x the
  parallel efficiency measured with 2 workers), and the driver's own limit (one process writes
  every part: at most 1 / (overhead per task) tasks per second).
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import shutil
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def _noop(x):
    return x


def _burn(n: int) -> float:
    """A pure-Python CPU loop: the control for what two processes get from this machine."""
    t = time.perf_counter()
    s = 0
    for i in range(n):
        s += i * i
    return time.perf_counter() - t


def _control(loops: int = 2 * 10**7) -> float:
    """Speed-up of 2 processes over 1 on 4 CPU-bound pure-Python tasks, right now: 2 on idle
    cores, less when other processes hold them."""
    import concurrent.futures as cf
    import multiprocessing

    ctx = multiprocessing.get_context("forkserver")
    wall = {}
    for n in (1, 2):
        with cf.ProcessPoolExecutor(n, mp_context=ctx) as ex:
            list(ex.map(_burn, [10**4] * n))
            t = time.perf_counter()
            list(ex.map(_burn, [loops] * 4))
            wall[n] = time.perf_counter() - t
    return wall[1] / wall[2]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--harmonics", type=int, default=6)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)



    from clearance_hbm.frf import FRFOptions, frequency_response
    from clearance_hbm.sweep import Grid, LocalPool, SweepSpec, load_sweep, run_sweep
    from clearance_hbm.sweep_store import SweepStore
    from clearance_hbm.sweep_summary import model_at, run_task
    from formulation import cases
    from formulation.residual import HBSettings
    from studies.sweeps import samples_for

    H = args.harmonics
    spec = SweepSpec(cases.fig12(), (Grid("alpha", (0.15, 0.2, 0.25, 0.3)),
                                     Grid("Fp", (0.2, 0.25, 0.3, 0.35))),
                     omega_start=1.0, omega_end=2.0,
                     settings=HBSettings(H, samples_for(H)), options=FRFOptions(max_period=2))
    tasks = spec.tasks()
    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    out: dict = {"tasks": len(tasks), "harmonics": H, "cores": os.cpu_count()}
    try:
        # -- the two sweeps ---------------------------------------------------------------------
        times = {}
        out["load_average_before"] = os.getloadavg()[0]
        out["control_speedup_before"] = _control()
        for n in (1, 2):
            t = time.perf_counter()
            report = run_sweep(spec, tmp / f"w{n}", workers=n, progress=False, maps=False)
            times[n] = time.perf_counter() - t
            assert report.computed == len(tasks) and report.status == "complete", report
        out["T1_s"], out["T2_s"] = times[1], times[2]
        out["speedup_2_over_1"] = times[1] / times[2]
        s1, s2 = load_sweep(tmp / "w1").summary, load_sweep(tmp / "w2").summary
        cols = [c for c in s1.columns if c not in ("seconds", "worker", "message")]
        out["same_results"] = bool(s1[cols].equals(s2[cols]) and load_sweep(tmp / "w1")
                                   .branch_table().equals(load_sweep(tmp / "w2").branch_table()))
        task_s = s1["seconds"].to_numpy()
        out["task_mean_s"] = float(task_s.mean())
        # the same tasks took this much longer each with two workers running at once: near 1
        # on an idle machine, near 2 when the two workers share one free core with others
        out["task_time_2_over_1"] = float(s2["seconds"].mean() / task_s.mean())
        out["load_average_after"] = os.getloadavg()[0]
        out["control_speedup_after"] = _control()
        out["failed"] = int((s1["status"] != "ok").sum())

        # -- the frf's own time, directly in this process ---------------------------------------
        frf_s = []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for task in tasks:
                model = model_at(spec.model, task.values)
                w_r = model.reference_frequency()
                t = time.perf_counter()
                frequency_response(model, 1.0 * w_r, 2.0 * w_r, spec.settings, spec.options)
                frf_s.append(time.perf_counter() - t)
        out["frf_mean_s"] = statistics.mean(frf_s)

        # -- overhead, piece by piece -------------------------------------------------------------
        pool = LocalPool(1)
        try:
            pool.executor.submit(_noop, 0).result()  # started
            t = time.perf_counter()
            for f in [pool.executor.submit(_noop, k) for k in range(200)]:
                f.result()
            out["pool_roundtrip_ms"] = (time.perf_counter() - t) / 200 * 1e3
        finally:
            pool.close()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = run_task(spec.problem(), spec.job(), tasks[10])
        t = time.perf_counter()
        for _ in range(20):
            args_blob = pickle.dumps((spec.problem(), spec.job(), tasks[10]))
            result_blob = pickle.dumps(result)
            pickle.loads(args_blob), pickle.loads(result_blob)
        out["pickle_ms"] = (time.perf_counter() - t) / 20 * 1e3
        out["arguments_kB"], out["result_kB"] = len(args_blob) / 1e3, len(result_blob) / 1e3
        store = SweepStore(tmp / "store", spec.summary_schema(), spec.branch_schema())
        (tmp / "store" / "summary.parquet").mkdir(parents=True)
        (tmp / "store" / "branches.parquet").mkdir(parents=True)
        t = time.perf_counter()
        for k in range(20):
            store.write(k, dict(result.values), {**result.summary, "worker": "x"},
                        result.branches)
        out["storage_ms"] = (time.perf_counter() - t) / 20 * 1e3
        overhead = out["pool_roundtrip_ms"] + out["pickle_ms"] + out["storage_ms"]
        out["overhead_per_task_ms"] = overhead
        out["overhead_share_of_frf"] = overhead / 1e3 / out["frf_mean_s"]
        out["end_to_end_overhead_per_task_s"] = (times[1] - float(task_s.sum())) / len(tasks)

        # -- projection ---------------------------------------------------------------------------
        startup = max(0.0, times[1] - float(task_s.sum()) - len(tasks) * overhead / 1e3)
        eff = min(1.0, out["speedup_2_over_1"] / 2.0)
        per_task = (times[1] - startup) / len(tasks)  # wall time per task, one worker
        out["startup_s"] = startup
        out["parallel_efficiency_2"] = eff
        out["projected_10000_s"] = {
            str(n): startup + 10000 * per_task / (n * (1.0 if n == 1 else eff))
            for n in (1, 2, 8, 32, 128)}
        out["projected_10000_ideal_s"] = {str(n): startup + 10000 * per_task / n
                                          for n in (1, 2, 8, 32, 128)}
        out["driver_limit_tasks_per_s"] = 1e3 / overhead
        out["driver_limit_workers"] = out["task_mean_s"] / (overhead / 1e3)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"16-task grid (fig12 case, alpha x F_p, Omega 1.0-2.0, H = {H}), "
          f"{out['cores']} core(s)")
    print(f"  load average {out['load_average_before']:.2f} before, "
          f"{out['load_average_after']:.2f} after (other processes share the cores)")
    print(f"  1 worker  {out['T1_s']:8.2f} s")
    print(f"  2 workers {out['T2_s']:8.2f} s   speed-up {out['speedup_2_over_1']:.2f}   "
          f"same tables: {out['same_results']}")
    print(f"  each task took {out['task_time_2_over_1']:.2f} x as long with 2 workers as with 1 "
          "(1 on idle cores; above 1: the workers competed for CPU)")
    print(f"  control: 2 processes over 1 on a pure-Python CPU loop, just before and after: "
          f"{out['control_speedup_before']:.2f}, {out['control_speedup_after']:.2f} "
          "(2 on two idle cores)")
    print(f"  task in the worker (frf + summary) {out['task_mean_s']:.3f} s mean; "
          f"frf alone, in-process {out['frf_mean_s']:.3f} s mean")
    print(f"  overhead per task: pool round trip {out['pool_roundtrip_ms']:.2f} ms + pickling "
          f"{out['pickle_ms']:.2f} ms (arguments {out['arguments_kB']:.1f} kB, result "
          f"{out['result_kB']:.1f} kB) + storage {out['storage_ms']:.2f} ms = "
          f"{out['overhead_per_task_ms']:.2f} ms = {100 * out['overhead_share_of_frf']:.2f} % "
          "of the frf's own time")
    print(f"  end to end (T1 - sum of task times) / 16 = "
          f"{out['end_to_end_overhead_per_task_s']:.3f} s per task (with pool start-up "
          f"{out['startup_s']:.2f} s)")
    print("  projected 10,000 tasks at the measured 2-worker efficiency "
          f"{out['parallel_efficiency_2']:.2f}: " + ", ".join(
              f"{n} worker(s) {v / 3600:.2f} h" for n, v in out["projected_10000_s"].items()))
    print("  projected 10,000 tasks on idle cores (efficiency 1): " + ", ".join(
        f"{n} worker(s) {v / 3600:.2f} h" for n, v in out["projected_10000_ideal_s"].items()))
    print(f"  the collecting process's limit: {out['driver_limit_tasks_per_s']:.0f} tasks/s, "
          f"i.e. about {out['driver_limit_workers']:.0f} busy workers at this task time")
    return 0


if __name__ == "__main__":
    sys.exit(main())
