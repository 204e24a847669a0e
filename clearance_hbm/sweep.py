"""Parameter sweeps: one frequency response per point of a grid (or of a Sobol sample) of model
parameters, run on a local process pool or on a Dask cluster, stored as Parquet tables.

    spec (model, grid / sample, frequency range, H, N, frf options, measures)
      -> tasks: one parameter point each (:class:`~clearance_hbm.sweep_summary.Task`)
      -> an executor (``concurrent.futures``): a local ``ProcessPoolExecutor``, one worker per
         core, or a dask.distributed cluster's ``Client.get_executor()``; the same loop submits
         to either, the executor is the only difference
      -> each worker: the model at the point, :func:`clearance_hbm.frf.curve`, the summary and
         the branch table (:func:`clearance_hbm.sweep_summary.run_task`)
      -> the collecting process: each task's part written atomically as it arrives
         (:mod:`clearance_hbm.sweep_store`), progress on the terminal (tqdm)
      -> design maps of a two-parameter grid (:mod:`clearance_hbm.sweep_maps`).

Nothing is lost and nothing is done twice. A task whose solve fails (no periodic solution at the
start, an invalid model at its parameter point such as alpha < 0) is recorded as failed with its
message and the sweep goes on. A local worker process that dies takes the pool with it: the pool
is renewed and the tasks it held are submitted again, each alone (so that a task that
kills its worker is told from its neighbours: one that did so :data:`MAX_DEATHS` times is
recorded as failed). On a Dask cluster the scheduler re-runs the
task of a lost worker elsewhere (and gives up on a task that killed its ``allowed-failures``
workers, ``KilledWorker``: recorded as failed). A sweep that is interrupted (Ctrl-C, a killed
driver, a lost cluster) and run again with the same spec and ``--out`` skips every task whose
summary part exists and runs the rest; a folder holding a sweep of another spec is refused
unless ``overwrite``.

Grid values are ``START:STOP:COUNT`` (COUNT points from START to STOP, both included),
``V1,V2,...`` or one value. The grid is the Cartesian product of its axes in the order given
(the last one varying fastest); a Sobol sample (scrambled, ``seed``) of COUNT points in the
given ranges is crossed with the grid. Omega ranges are in ``omega_unit``: ``dimensionless`` is
Omega = w / w_r of each task's own model (w_r changes with K or I).
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import hashlib
import itertools
import json
import math
import multiprocessing
import os
import platform
import sys
import time
from collections import Counter, deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from formulation.equations import Model
from formulation.errors import InputError
from formulation.measures import parse_measure
from formulation.model_io import model_from_dict, model_to_dict
from formulation.residual import HBSettings

from .frf import FRFOptions
from .problem import OMEGA, HBProblem, ParameterLens
from .sweep_store import (BRANCHES, FORMAT, LOCI, MAPS, SUMMARY, VERSION, SweepStore,
                          branch_schema, part_name, read_manifest, read_table, summary_schema)
from .sweep_summary import (FAILED, Task, TaskJob, TaskResult, branch_column_names,
                            ignore_sigint, model_at, run_task)

#: a task whose local worker process died this many times is recorded as failed
MAX_DEATHS = 3
#: largest number of tasks of one sweep (the task list is built in memory)
MAX_TASKS = 1_000_000
#: seconds to wait for a Dask scheduler to answer
CONNECT_TIMEOUT = 5.0
SAMPLE_METHODS = ("sobol",)


# -- the spec ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Grid:
    """One grid axis: a model scalar (any name of :class:`ParameterLens`) and its values."""

    name: str
    values: tuple[float, ...]


@dataclass(frozen=True)
class Sample:
    """A scrambled Sobol sample of ``count`` points in the box ``ranges`` ((name, lo, hi),
    ...)."""

    count: int
    ranges: tuple[tuple[str, float, float], ...]
    seed: int = 0
    method: str = "sobol"

    def points(self) -> np.ndarray:
        from scipy.stats import qmc

        sampler = qmc.Sobol(len(self.ranges), scramble=True, rng=self.seed)
        import warnings

        with warnings.catch_warnings():  # the balance warning for counts not a power of 2
            warnings.simplefilter("ignore")
            unit = sampler.random(self.count)
        lo = np.array([r[1] for r in self.ranges])
        hi = np.array([r[2] for r in self.ranges])
        return lo + unit * (hi - lo)


def _number(text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise InputError(f"{what}: {text.strip()!r} is not a number") from None
    if not math.isfinite(v):
        raise InputError(f"{what}: {text.strip()!r} is not a finite number")
    return v


def _name_value(text: Any, what: str) -> tuple[str, str]:
    if not isinstance(text, str) or not text.strip():
        raise InputError(f"{what} must be NAME=VALUES (got an empty {what})")
    name, sep, values = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise InputError(f"{what} {text!r} must be NAME=VALUES")
    if not values.strip():
        raise InputError(f"{what} {text!r} gives no values for {name}")
    return name, values.strip()


def grid_values(name: str, values: Any) -> Grid:
    """A grid axis from ``START:STOP:COUNT``, ``V1,V2,...``, one value, or a list of numbers."""
    what = f"grid {name}"
    if isinstance(values, (list, tuple)):
        if not values:
            raise InputError(f"{what}: no values")
        vals = [v if isinstance(v, (int, float)) and not isinstance(v, bool) else
                _number(str(v), what) for v in values]
        vals = [_number(repr(float(v)), what) for v in vals]
    elif isinstance(values, (int, float)) and not isinstance(values, bool):
        vals = [_number(repr(float(values)), what)]
    elif isinstance(values, str):
        text = values.strip()
        if not text:
            raise InputError(f"{what}: no values")
        if ":" in text:
            parts = text.split(":")
            if len(parts) != 3:
                raise InputError(f"{what}: {text!r} must be START:STOP:COUNT")
            a, b = _number(parts[0], what), _number(parts[1], what)
            try:
                n = int(parts[2])
            except ValueError:
                raise InputError(f"{what}: COUNT {parts[2].strip()!r} must be an integer "
                                 ">= 1") from None
            if n < 1:
                raise InputError(f"{what}: COUNT must be >= 1 (got {n})")
            if n == 1 and a != b:
                raise InputError(f"{what}: COUNT 1 with START != STOP; give {name}=VALUE")
            if n > 1 and a == b:
                raise InputError(f"{what}: START = STOP = {a:g} with COUNT {n}")
            vals = [float(v) for v in np.linspace(a, b, n)]
        else:
            vals = [_number(v, what) for v in text.split(",")]
    else:
        raise InputError(f"{what}: values must be START:STOP:COUNT, V1,V2,... or a list "
                         f"(got {values!r})")
    if len(set(vals)) != len(vals):
        raise InputError(f"{what}: a value is repeated")
    return Grid(name, tuple(vals))


def parse_grid(text: str) -> Grid:
    """``NAME=START:STOP:COUNT``, ``NAME=V1,V2,...`` or ``NAME=VALUE``."""
    name, values = _name_value(text, "grid")
    return grid_values(name, values)


def parse_range(text: str) -> tuple[str, float, float]:
    """``NAME=LO:HI`` (a Sobol sample's range, LO < HI)."""
    name, values = _name_value(text, "range")
    return range_values(name, values)


def range_values(name: str, values: Any) -> tuple[str, float, float]:
    what = f"range {name}"
    parts = values if isinstance(values, (list, tuple)) else str(values).split(":")
    if len(parts) != 2:
        raise InputError(f"{what}: {values!r} must be LO:HI")
    lo, hi = (_number(str(p), what) for p in parts)
    if not lo < hi:
        raise InputError(f"{what}: LO must be < HI (got {lo:g}:{hi:g})")
    return name, lo, hi


def parse_sample(text: str) -> tuple[str, int]:
    """``sobol:COUNT``."""
    if not isinstance(text, str) or ":" not in text:
        raise InputError(f"sample {text!r} must be METHOD:COUNT, e.g. sobol:256")
    method, _, count = text.partition(":")
    method = method.strip().lower()
    if method not in SAMPLE_METHODS:
        raise InputError(f"sample method {method!r} unknown; choose {', '.join(SAMPLE_METHODS)}")
    try:
        n = int(count)
    except ValueError:
        raise InputError(f"sample {text!r}: COUNT must be an integer >= 1") from None
    if n < 1:
        raise InputError(f"sample {text!r}: COUNT must be >= 1")
    return method, n


@dataclass(frozen=True)
class SweepSpec:
    """Everything that defines a sweep's results (its identity: a folder holds one spec).

    model : the base model; each task sets its parameters on it (:func:`model_at`).
    grid : axes of the grid. sample : a Sobol sample crossed with the grid (or None).
    omega_start, omega_end : the frequency range of every response (``omega_unit``).
    settings : H, N and q of the first branch. options : the frf options (stability, branch
    switching, max_period, continuation and Newton tolerances). measures : the response
    measures whose peaks and highest values are summarised.
    """

    model: Model
    grid: tuple[Grid, ...] = ()
    sample: Sample | None = None
    omega_start: float = 0.2
    omega_end: float = 1.6
    omega_unit: str = "dimensionless"
    settings: HBSettings = HBSettings()
    options: FRFOptions = FRFOptions()
    measures: tuple[str, ...] = ("p2p",)

    def __post_init__(self) -> None:
        if not isinstance(self.settings, HBSettings):
            raise InputError("settings must be an HBSettings")
        if not isinstance(self.options, FRFOptions):
            raise InputError("options must be an FRFOptions")
        HBProblem(self.model, self.settings)  # a model object
        object.__setattr__(self, "grid", tuple(self.grid))
        object.__setattr__(self, "measures", tuple(self.measures))
        if not self.grid and self.sample is None:
            raise InputError("nothing to sweep: give at least one --grid NAME=VALUES or a "
                             "--sample with --range")
        names = self.parameters
        if len(set(names)) != len(names):
            dup = sorted(n for n, c in Counter(names).items() if c > 1)
            raise InputError(f"parameter {', '.join(dup)} is given more than once")
        for name in names:
            if name == OMEGA or name.lower() == "omega":
                raise InputError("omega is the axis of every frequency response; sweep model "
                                 "parameters only (set the range with --omega-start/--omega-end)")
            ParameterLens.of(self.model, name)  # unknown names: one line naming the choices
        if self.sample is not None:
            if not self.sample.ranges:
                raise InputError("a --sample needs at least one --range NAME=LO:HI")
            if self.sample.method not in SAMPLE_METHODS:
                raise InputError(f"sample method {self.sample.method!r} unknown")
        for label, v in (("omega-start", self.omega_start), ("omega-end", self.omega_end)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise InputError(f"{label} must be a finite number > 0 (got {v!r})")
        if self.omega_start == self.omega_end:
            raise InputError("omega-start and omega-end must differ")
        if self.omega_unit not in ("dimensionless", "rad/s"):
            raise InputError(f"omega unit must be dimensionless or rad/s (got "
                             f"{self.omega_unit!r})")
        if not self.measures:
            raise InputError("give at least one measure")
        for m in self.measures:
            parse_measure(m, self.model, self.settings)
        if self.size > MAX_TASKS:
            raise InputError(f"the sweep has {self.size} tasks; at most {MAX_TASKS} are "
                             "supported in one folder")
        for schema in (self.summary_schema(), self.branch_schema()):
            clash = sorted(n for n, c in Counter(schema.names).items() if c > 1)
            if clash:
                raise InputError(f"parameter name(s) {', '.join(clash)} clash with the "
                                 "tables' own columns")

    # -- derived ------------------------------------------------------------------------------
    @property
    def parameters(self) -> tuple[str, ...]:
        """The parameter columns, in order: the grid's axes, then the sample's ranges."""
        return tuple(g.name for g in self.grid) + \
            (tuple(r[0] for r in self.sample.ranges) if self.sample else ())

    @property
    def size(self) -> int:
        n = math.prod(len(g.values) for g in self.grid)
        return n * (self.sample.count if self.sample else 1)

    def tasks(self) -> list[Task]:
        """Every parameter point, in order (the index names its parts)."""
        combos = itertools.product(*(g.values for g in self.grid)) if self.grid else [()]
        names = self.parameters
        sample = self.sample.points() if self.sample else np.zeros((1, 0))
        out = []
        for combo in combos:
            for row in sample:
                vals = tuple(float(v) for v in combo) + tuple(float(v) for v in row)
                out.append(Task(len(out), tuple(zip(names, vals))))
        return out

    @property
    def harmonics_max(self) -> int:
        """Harmonics of the most doubled branch switching can reach (each doubling doubles q
        and H)."""
        if not self.options.branch_switching:
            return self.settings.harmonics
        q, H = self.settings.subharmonic, self.settings.harmonics
        while 2 * q <= self.options.max_period:
            q, H = 2 * q, 2 * H
        return H

    def notes(self) -> list[str]:
        """Advice on the discretisation of every branch the sweep can reach (given once for
        the sweep, not per task)."""
        out = []
        H, N = self.settings.harmonics, self.settings.samples
        while H <= self.harmonics_max:
            if N < 10 * (2 * H + 1):
                out.append(f"samples={N} < 10*(2*harmonics+1) = {10 * (2 * H + 1)} for "
                           f"harmonics={H}: the AFT evaluation of a nonsmooth clearance may "
                           "be inaccurate")
            H, N = 2 * H, 2 * N
        return out

    def job(self) -> TaskJob:
        return TaskJob(float(self.omega_start), float(self.omega_end), self.omega_unit,
                       self.options, self.measures, self.harmonics_max, self.model.ndof)

    def problem(self) -> HBProblem:
        return HBProblem(self.model, self.settings)

    def summary_schema(self):
        return summary_schema(self.parameters, self.measures)

    def branch_schema(self):
        mu, coef = branch_column_names(self.model.ndof, self.harmonics_max)
        return branch_schema(self.parameters, mu, coef)

    def as_dict(self) -> dict[str, Any]:
        """The spec as JSON data (what the manifest records and resume compares)."""
        from .results_io import _jsonable

        d = {
            "model": model_to_dict(self.model),
            "grid": [{"name": g.name, "values": list(g.values)} for g in self.grid],
            "sample": None if self.sample is None else {
                "method": self.sample.method, "count": self.sample.count,
                "seed": self.sample.seed,
                "ranges": [{"name": n, "lo": lo, "hi": hi} for n, lo, hi in self.sample.ranges]},
            "omega_start": float(self.omega_start), "omega_end": float(self.omega_end),
            "omega_unit": self.omega_unit,
            "settings": {"harmonics": self.settings.harmonics, "samples": self.settings.samples,
                         "subharmonic": self.settings.subharmonic,
                         "kink_correction": self.settings.kink_correction},
            "frf_options": dataclasses.asdict(self.options),
            "measures": list(self.measures),
        }
        return json.loads(json.dumps(d, default=_jsonable))

    @property
    def spec_id(self) -> str:
        text = json.dumps(self.as_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def spec_from_dict(d: dict[str, Any]) -> SweepSpec:
    """The spec recorded in a manifest (:meth:`SweepSpec.as_dict`) back as a SweepSpec."""
    from continuation.newton import NewtonOptions
    from continuation.problem import ContinuationOptions

    from .point import PointOptions

    o = dict(d["frf_options"])
    pt = dict(o["point"])
    pt["newton"] = NewtonOptions(**pt["newton"])
    if pt.get("homotopy") is not None:
        pt["homotopy"] = ContinuationOptions(**pt["homotopy"])
    o["point"] = PointOptions(**pt)
    o["continuation"] = ContinuationOptions(**o["continuation"])
    s = d["sample"]
    return SweepSpec(
        model_from_dict(d["model"]),
        tuple(Grid(g["name"], tuple(g["values"])) for g in d["grid"]),
        None if s is None else Sample(s["count"], tuple((r["name"], r["lo"], r["hi"])
                                                        for r in s["ranges"]), s["seed"],
                                      s["method"]),
        d["omega_start"], d["omega_end"], d["omega_unit"], HBSettings(**d["settings"]),
        FRFOptions(**o), tuple(d["measures"]))


def versions() -> dict[str, str]:
    """Versions of what computes and stores the results."""
    from importlib import metadata

    out = {"python": platform.python_version(), "platform": platform.platform()}
    for dist in ("clearance-hbm", "casadi", "numpy", "scipy", "pyarrow", "dask", "distributed"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    return out


def _manifest(spec: SweepSpec) -> dict[str, Any]:
    d = spec.as_dict()
    return {
        "format": FORMAT, "version": VERSION, "spec_id": spec.spec_id, "spec": d,
        "model": d["model"], "H": spec.settings.harmonics, "N": spec.settings.samples,
        "q": spec.settings.subharmonic, "tolerances": {
            "continuation": d["frf_options"]["continuation"],
            "newton": d["frf_options"]["point"]["newton"]},
        "parameters": list(spec.parameters), "tasks": spec.size,
        "files": {"summary": SUMMARY, "branches": BRANCHES, "loci": LOCI, "maps": MAPS},
        "columns": {"summary": spec.summary_schema().names,
                    "branches": spec.branch_schema().names},
        "notes": spec.notes(), "versions": versions(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "runs": [],
    }


# -- executors ----------------------------------------------------------------------------------
class _Lost(Exception):
    """The executor can no longer run tasks (a lost cluster)."""


class Pool:
    """A ``concurrent.futures`` executor and what the sweep loop needs around it: how many
    tasks it runs at once, how to renew it when it broke, whether it is still alive."""

    name = "executor"

    def __init__(self, executor: cf.Executor, capacity: int = 1) -> None:
        self.executor, self.capacity = executor, max(1, int(capacity))
        self.generation = 0  # how many times the executor was renewed

    def renew(self) -> None:
        raise _Lost("the executor broke and cannot be renewed")

    def check(self) -> None:
        """Raise _Lost if the executor can no longer run tasks."""

    def close(self, kill: bool = False) -> None:
        try:
            self.executor.shutdown(wait=not kill, cancel_futures=kill)
        except TypeError:  # an executor without cancel_futures
            self.executor.shutdown(wait=not kill)


class LocalPool(Pool):
    """``ProcessPoolExecutor`` with ``workers`` processes (default: one per core), started by
    a fork server that has the package imported (each worker starts in milliseconds and no
    worker inherits the driver's threads or files: a killed driver leaves none behind)."""

    def __init__(self, workers: int | None = None) -> None:
        n = (os.cpu_count() or 1) if workers is None else workers
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise InputError(f"workers must be an integer >= 1 (got {workers!r})")
        self.workers = n
        self.name = f"local process pool, {n} worker(s)"
        super().__init__(self._start(), n)

    def _start(self) -> cf.ProcessPoolExecutor:
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        if ctx.get_start_method() == "forkserver":
            ctx.set_forkserver_preload(["clearance_hbm.sweep_summary"])
        return cf.ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=ignore_sigint)

    def _kill(self) -> None:
        for p in list((getattr(self.executor, "_processes", None) or {}).values()):
            if p.is_alive():
                p.kill()

    def renew(self) -> None:
        self._kill()
        self.executor.shutdown(wait=False, cancel_futures=True)
        self.executor = self._start()
        self.generation += 1

    def close(self, kill: bool = False) -> None:
        if kill:
            self._kill()
        self.executor.shutdown(wait=not kill, cancel_futures=kill)


class DaskPool(Pool):
    """The executor of an existing dask.distributed cluster (``Client.get_executor``)."""

    def __init__(self, address: str, timeout: float = CONNECT_TIMEOUT) -> None:
        if not isinstance(address, str) or not address.strip():
            raise InputError("--scheduler needs an address such as tcp://127.0.0.1:8786")
        address = address.strip()
        if "://" in address and address.split("://", 1)[0] not in ("tcp", "tls", "inproc",
                                                                    "ws", "wss", "ucx"):
            raise InputError(f"scheduler address {address!r}: unknown protocol "
                             f"{address.split('://', 1)[0]!r} (use tcp://HOST:PORT)")
        _probe(address, timeout)
        try:
            from distributed import Client
        except ImportError:
            raise InputError("--scheduler needs dask.distributed: pip install "
                             "'dask[distributed]'") from None
        import logging

        # the client's own log lines (connection attempts, tracebacks of a lost scheduler)
        # would repeat the sweep's one-line messages: quiet while the pool is open
        names = ["distributed", "distributed.client"] + [
            n for n in logging.Logger.manager.loggerDict if n.startswith("distributed.")]
        self._levels = {n: logging.getLogger(n).level for n in dict.fromkeys(names)}
        for n in self._levels:
            logging.getLogger(n).setLevel(logging.CRITICAL)
        try:
            self.client = Client(address, timeout=timeout, set_as_default=False)
        except Exception as exc:  # refused, timed out, or not a Dask scheduler at all
            self._restore_logs()
            text = str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__
            raise InputError(f"cannot reach the Dask scheduler at {address} within "
                             f"{timeout:g} s ({text})") from None
        self.address = address
        threads = sum(self.client.nthreads().values())
        self.name = f"Dask cluster at {address}, {len(self.client.nthreads())} worker(s)"
        super().__init__(self.client.get_executor(pure=False), threads)
        self._asked = time.monotonic()

    @property
    def capacity(self) -> int:
        """Threads of the cluster's workers (asked again every few seconds: workers come and
        go)."""
        if time.monotonic() - self._asked > 5.0:
            self._asked = time.monotonic()
            try:
                self._capacity = max(1, sum(self.client.nthreads().values()))
            except Exception:
                pass
        return self._capacity

    @capacity.setter
    def capacity(self, value: int) -> None:
        self._capacity = value

    def check(self) -> None:
        if self.client.status not in ("running", "connecting", "newly-created"):
            raise _Lost(f"the connection to the Dask scheduler at {self.address} was lost "
                        f"(client {self.client.status})")

    def close(self, kill: bool = False) -> None:
        try:
            self.executor.shutdown(wait=False)
            self.client.close()
        except Exception:  # a lost scheduler: nothing left to close
            pass
        if not kill:  # after a lost cluster the client's reconnection task may log on exit
            self._restore_logs()

    def _restore_logs(self) -> None:
        import logging

        for n, level in self._levels.items():
            logging.getLogger(n).setLevel(level)


def _probe(address: str, timeout: float) -> None:
    """A TCP address that refuses connections fails at once (the Dask client would retry until
    its timeout); anything else is left to the client."""
    import socket

    rest = address.split("://", 1)[1] if "://" in address else address
    if address.split("://", 1)[0] not in ("tcp",) and "://" in address:
        return
    host, sep, port = rest.rpartition(":")
    if not sep or not port.isdigit():
        raise InputError(f"scheduler address {address!r} must be tcp://HOST:PORT")
    host = host.strip("[]") or "127.0.0.1"
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as exc:
        raise InputError(f"cannot reach the Dask scheduler at {address} "
                         f"({exc.strerror or exc})") from None


def _is_killed_worker(exc: BaseException) -> bool:
    return type(exc).__name__ == "KilledWorker"


# -- the sweep ----------------------------------------------------------------------------------
@dataclass
class SweepReport:
    """What a run did: tasks in the sweep, computed now, skipped (done before), failed (of the
    computed), failed_total (recorded as failed in the table), seconds; status ``complete``,
    ``interrupted`` or ``incomplete`` (a lost cluster), and a message."""

    tasks: int
    computed: int = 0
    skipped: int = 0
    failed: int = 0
    failed_total: int = 0
    seconds: float = 0.0
    status: str = "complete"
    message: str = ""
    out: str = ""
    executor: str = ""
    files: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep: the parts written so far are kept; ``report`` says how far it
    got."""

    def __init__(self, report: SweepReport) -> None:
        super().__init__(report.message)
        self.report = report


def run_sweep(spec: SweepSpec, out: str | Path, workers: int | None = None,
              scheduler: str | None = None, overwrite: bool = False,
              retry_failed: bool = False, progress: bool | None = None,
              executor: cf.Executor | None = None, loci: bool = False, maps: bool = True,
              connect_timeout: float = CONNECT_TIMEOUT,
              on_result: Callable[[TaskResult], None] | None = None) -> SweepReport:
    """Run (or resume) the sweep ``spec`` into the folder ``out``.

    workers : local worker processes (default one per core). scheduler : the address of a
    dask.distributed scheduler to run the tasks on instead. executor : any other
    ``concurrent.futures`` executor (the caller keeps it). overwrite : replace a sweep of
    another spec in ``out``. retry_failed : run the tasks recorded as failed again.
    progress : a progress bar on stderr (None: when stderr is a terminal). loci : continue the
    period-doubling loci of a two-parameter grid's rows and draw them on the maps
    (:func:`clearance_hbm.sweep_maps.period_doubling_loci`). maps : write the design maps of a
    two-parameter grid. on_result : called with every result as it is stored.
    """
    if not isinstance(spec, SweepSpec):
        raise InputError("spec must be a SweepSpec")
    if sum(x is not None for x in (scheduler, executor)) > 1 or \
            (workers is not None and (scheduler is not None or executor is not None)):
        raise InputError("give workers (a local pool), a scheduler or an executor, not two")
    clock = time.perf_counter()
    tasks = spec.tasks()
    store = SweepStore(out, spec.summary_schema(), spec.branch_schema())
    report = SweepReport(len(tasks), out=str(out), notes=spec.notes())
    pool: Pool | None = None
    finished = False
    if scheduler is not None:  # an unreachable scheduler fails before the folder is touched
        pool = DaskPool(scheduler, connect_timeout)
    elif workers is not None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise InputError(f"workers must be an integer >= 1 (got {workers!r})")
    try:
        manifest = store.open(_manifest(spec), overwrite)
        store.check_parts(list(spec.parameters), {t.index: t.parameters for t in tasks})
        statuses = store.statuses()
        done = {i for i, s in statuses.items() if not (retry_failed and s == FAILED)}
        todo = [t for t in tasks if t.index not in done]
        report.skipped = len(tasks) - len(todo)
        if todo and pool is None:
            pool = Pool(executor) if executor is not None else LocalPool(workers)
        report.executor = pool.name if pool is not None else "none needed"
        report.notes += _version_notes(manifest)
        loop = _Loop(spec, store, pool, report, progress, on_result)
        loop.run(todo)
        statuses = store.statuses()
        report.failed_total = sum(s == FAILED for s in statuses.values())
        if report.status == "complete":
            from .sweep_maps import design_maps, period_doubling_loci, two_parameter_grid

            if loci and two_parameter_grid(spec) is not None:
                if pool is None:
                    pool = Pool(executor) if executor is not None else LocalPool(workers)
                report.files += [str(p) for p in period_doubling_loci(spec, store, pool)]
            if maps and two_parameter_grid(spec) is not None:
                report.files += [str(p) for p in design_maps(load_sweep(out))]
        finished = True
    except KeyboardInterrupt:
        report.status = "interrupted"
        report.message = (f"interrupted: {report.skipped + report.computed} of {report.tasks} "
                          "tasks recorded; run the same command again to finish")
        if pool is not None and executor is None:
            pool.close(kill=True)
            pool = None
        report.seconds = time.perf_counter() - clock
        _record_run(store, report)
        raise SweepInterrupted(report) from None
    finally:
        if pool is not None and executor is None:
            pool.close(kill=not finished or report.status != "complete")
    report.seconds = time.perf_counter() - clock
    if not report.message:
        report.message = (f"{report.tasks} task(s): {report.computed} computed, "
                          f"{report.skipped} skipped (done before), {report.failed} failed, "
                          f"in {report.seconds:.3g} s")
    _record_run(store, report)
    return report


def _version_notes(manifest: dict[str, Any]) -> list[str]:
    """Say so when a resumed sweep is computed with other versions than its first tasks."""
    before, now = manifest.get("versions", {}), versions()
    return [f"this sweep was started with {k} {before[k]}; its remaining tasks run with "
            f"{now.get(k)}" for k in ("clearance-hbm", "casadi", "numpy", "scipy")
            if k in before and before[k] != now.get(k)]


def _record_run(store: SweepStore, report: SweepReport) -> None:
    try:
        manifest = read_manifest(store.root)
    except InputError:
        return
    manifest.setdefault("runs", []).append({
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "status": report.status,
        "executor": report.executor, "computed": report.computed, "skipped": report.skipped,
        "failed": report.failed, "seconds": round(report.seconds, 3),
        "versions": versions()})
    store.write_manifest(manifest)


class _Loop:
    """Submit, collect, store: the one loop for every executor."""

    def __init__(self, spec: SweepSpec, store: SweepStore, pool: Pool | None,
                 report: SweepReport, progress: bool | None,
                 on_result: Callable[[TaskResult], None] | None) -> None:
        self.spec, self.store, self.pool, self.report = spec, store, pool, report
        self.progress, self.on_result = progress, on_result
        self.problem, self.job = spec.problem(), spec.job()

    def run(self, todo: list[Task]) -> None:
        if not todo:
            return
        from tqdm import tqdm

        from continuation.interrupts import checkpoint

        report = self.report
        show = sys.stderr.isatty() if self.progress is None else bool(self.progress)
        bar = tqdm(total=report.tasks, initial=report.skipped, unit="task", desc="sweep",
                   disable=not show, file=sys.stderr, dynamic_ncols=True, smoothing=0.05)
        bar.set_postfix(failed=0)
        pending = deque(todo)
        running: dict[cf.Future, tuple[Task, int]] = {}  # future -> (task, pool generation)
        deaths: Counter = Counter()
        try:
            while pending or running:
                window = 2 * self.pool.capacity + 2
                while pending and len(running) < window:
                    # a task that was in a pool when its worker died runs alone, so that a
                    # second death is its own, not its neighbours'
                    if deaths[pending[0].index] and running:
                        break
                    task = pending.popleft()
                    fut = self._submit(task)
                    running[fut] = (task, self.pool.generation)
                    if deaths[task.index]:
                        break
                done, _ = cf.wait(list(running), timeout=0.5,
                                  return_when=cf.FIRST_COMPLETED)
                broken: list[Task] = []  # lost with a worker that died: counted
                again: list[Task] = []   # cancelled with a pool already replaced: not counted
                for fut in done:
                    task, generation = running.pop(fut)
                    old = generation < self.pool.generation
                    try:
                        result = fut.result()
                    except cf.BrokenExecutor:
                        (again if old else broken).append(task)
                        continue
                    except cf.CancelledError:
                        if old:
                            again.append(task)
                            continue
                        raise _Lost("the executor cancelled a task (the cluster was lost or "
                                    "shut down)") from None
                    except Exception as exc:
                        if _is_killed_worker(exc):
                            message = (f"the task killed every worker that ran it "
                                       f"({type(exc).__name__}: {exc})")
                        elif isinstance(exc, (OSError, TimeoutError)):
                            raise _Lost(f"lost the connection to the workers ({exc})") from None
                        else:
                            message = f"internal error in the pool ({type(exc).__name__}): {exc}"
                        result = TaskResult(task.index, task.values,
                                            {"status": FAILED, "message": message})
                    self._store(result, bar)
                if broken:
                    # a local worker process died: every task its pool held is lost with it
                    for fut, (task, generation) in list(running.items()):
                        if generation == self.pool.generation:
                            broken.append(task)
                            del running[fut]
                    self.pool.renew()
                    for task in broken:
                        deaths[task.index] += 1
                        if deaths[task.index] >= MAX_DEATHS:
                            self._store(TaskResult(task.index, task.values, {
                                "status": FAILED, "message": f"the worker process died while "
                                f"running this task ({MAX_DEATHS} times)"}), bar)
                        else:
                            again.append(task)
                pending.extendleft(sorted(again, key=lambda t: t.index, reverse=True))
                checkpoint()  # a Ctrl-C deferred by the command line takes effect here
                self.pool.check()
        except _Lost as exc:
            report.status = "incomplete"
            left = report.tasks - report.skipped - report.computed
            report.message = (f"{exc}; {report.skipped + report.computed} of {report.tasks} "
                              f"tasks recorded, {left} not run: run the same command again "
                              "to finish")
        finally:
            bar.close()

    def _submit(self, task: Task) -> cf.Future:
        try:
            return self.pool.executor.submit(run_task, self.problem, self.job, task)
        except cf.BrokenExecutor:  # a local worker died while the pool was idle
            self.pool.renew()
            return self.pool.executor.submit(run_task, self.problem, self.job, task)
        except Exception as exc:
            self.pool.check()  # a lost cluster says so
            raise _Lost(f"the executor refused a task ({type(exc).__name__}: {exc})") from None

    def _store(self, result: TaskResult, bar) -> None:
        summary = dict(result.summary)
        summary.setdefault("worker", result.worker)
        self.store.write(result.index, dict(result.values), summary, result.branches)
        self.report.computed += 1
        if summary.get("status") == FAILED:
            self.report.failed += 1
            bar.set_postfix(failed=self.report.failed, refresh=False)
        bar.update(1)
        if self.on_result is not None:
            self.on_result(result)


# -- reading a sweep ----------------------------------------------------------------------------
class Sweep:
    """A sweep folder read back: the manifest, the spec, the summary table, every task's
    branches (as a table or as :class:`~clearance_hbm.branch.Branch` objects) and the loci."""

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        self.manifest = read_manifest(self.directory)
        try:
            self.spec = spec_from_dict(self.manifest["spec"])
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{self.directory}: garbled manifest spec ({exc})") from None
        self._summary = None

    @property
    def parameters(self) -> tuple[str, ...]:
        return self.spec.parameters

    @property
    def summary(self):
        """The summary as a pandas DataFrame, one row per recorded task, in task order."""
        if self._summary is None:
            table = read_table(self.directory / SUMMARY, self.spec.summary_schema())
            self._summary = table.to_pandas().sort_values("task").reset_index(drop=True)
        return self._summary

    def branch_table(self, task: int | None = None):
        """The long table (DataFrame) of one task's points, or of every task."""
        schema = self.spec.branch_schema()
        if task is None:
            table = read_table(self.directory / BRANCHES, schema)
            return table.to_pandas().sort_values(["task", "branch", "point"]) \
                .reset_index(drop=True)
        import pyarrow.parquet as pq

        path = self.directory / BRANCHES / part_name(int(task))
        if not path.is_file():
            return schema.empty_table().to_pandas()
        return pq.read_table(path, schema=schema).to_pandas()

    def model(self, task: int) -> Model:
        """The model of one task (the base model at its parameters)."""
        row = self.summary.loc[self.summary["task"] == task]
        if row.empty:
            raise InputError(f"task {task} is not recorded in {self.directory}")
        return model_at(self.spec.model, {p: float(row.iloc[0][p]) for p in self.parameters})

    def branches(self, task: int) -> list:
        """One task's branches rebuilt as :class:`~clearance_hbm.branch.Branch` objects
        (points, coefficients, multipliers, stability, parent; the special points are in the
        summary), for analysis with the package's own tools."""
        from formulation import fourier

        from .branch import Branch, BranchPoint

        df = self.branch_table(task)
        model = self.model(task)
        st = self.spec.settings
        ndof = model.ndof
        mu_cols, coef_cols = branch_column_names(ndof, self.spec.harmonics_max)
        width = fourier.size(self.spec.harmonics_max)
        out = []
        for index, rows in df.groupby("branch", sort=True):
            rows = rows.sort_values("point")
            q = int(rows["q"].iloc[0])
            f = q // st.subharmonic
            settings = HBSettings(st.harmonics * f, st.samples * f, q, st.kink_correction)
            size = fourier.size(settings.harmonics)
            coef = rows[coef_cols].to_numpy().reshape(len(rows), ndof, width)[:, :, :size]
            mu = rows[mu_cols].to_numpy()
            points = []
            for k in range(len(rows)):
                m = mu[k, 0::2] + 1j * mu[k, 1::2]
                stable = rows["stable"].iloc[k]
                points.append(BranchPoint(float(rows["omega"].iloc[k]), coef[k].copy(),
                                          None if np.isnan(m.real).all() else m,
                                          None if stable is None or stable != stable
                                          else bool(stable),
                                          int(rows["iterations"].iloc[k]),
                                          float(rows["residual"].iloc[k])))
            parent = int(rows["parent"].iloc[0])
            out.append(Branch(int(index), model, settings, points,
                              parent=None if parent < 0 else parent))
        return out

    @property
    def loci(self):
        """The period-doubling loci table (DataFrame), or None if none were computed."""
        from .sweep_maps import two_parameter_grid

        axes = two_parameter_grid(self.spec)
        path = self.directory / LOCI
        if axes is None or not path.is_dir():
            return None
        from .sweep_store import loci_schema

        return read_table(path, loci_schema(axes[0].name, axes[1].name)).to_pandas()


def load_sweep(directory: str | Path) -> Sweep:
    """Read a sweep folder (see :mod:`clearance_hbm.sweep_store` for its files)."""
    return Sweep(directory)


def same_spec(directory: str | Path, spec: SweepSpec) -> bool:
    """Does ``directory`` hold a sweep of exactly this spec (so a run resumes it)?"""
    try:
        return read_manifest(directory).get("spec") == spec.as_dict()
    except InputError:
        return False


def parse_measures(values: Sequence[str] | None) -> tuple[str, ...]:
    """``--measure`` values (each may hold several, comma-separated); default p2p."""
    if not values:
        return ("p2p",)
    out = []
    for v in values:
        out += [m.strip() for m in v.split(",") if m.strip()]
    if not out:
        raise InputError("--measure needs a measure name (e.g. p2p, max, rms)")
    return tuple(dict.fromkeys(out))
