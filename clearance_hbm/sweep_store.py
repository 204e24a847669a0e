"""The files of a sweep: one folder, open formats, written by the collecting process only.

    DIR/manifest.json             the spec, model, H, N, tolerances, versions, and each run
    DIR/summary.parquet/          the per-task summary: part-NNNNNN.parquet, one row per task
    DIR/branches.parquet/         every task's branches in long format, one file per task
    DIR/loci.parquet/             period-doubling loci drawn over the design maps (if asked)
    DIR/maps/*.png                design maps of a two-parameter grid

``pandas.read_parquet("DIR/summary.parquet")`` reads the summary (one row per task, the
parameters as columns) and ``pandas.read_parquet("DIR/branches.parquet")`` the branches (task,
the parameters, the frf CSV columns of :mod:`clearance_hbm.results_io`, ``parent``, ``point``);
:func:`clearance_hbm.sweep.load_sweep` reads all of it.

Every part is written to a hidden temporary file in its folder (``.part-....tmp``, which the
Parquet readers skip) and renamed into place with ``os.replace`` once complete, so a part is
either whole or absent whatever happens to the process. A task's branches are written before
its summary row: a task counts as done when its summary part exists. Every part of one table has
the same schema, fixed by the spec (the coefficient columns are as wide as the most doubled
branch can be), so the folder reads as one table.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import uuid
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from formulation.errors import InputError

FORMAT = "clearance-hbm sweep"
VERSION = 1
MANIFEST = "manifest.json"
SUMMARY = "summary.parquet"
BRANCHES = "branches.parquet"
LOCI = "loci.parquet"
MAPS = "maps"
_PART = re.compile(r"part-(\d+)\.parquet")

#: the sub-harmonic peaks' and intervals' fields (list columns of the summary)
PEAK_FIELDS = (("branch", "int32"), ("q", "int32"), ("Omega", "float64"), ("value", "float64"),
               ("stable", "bool_"), ("order", "string"), ("k", "int32"), ("located", "bool_"))
INTERVAL_FIELDS = (("branch", "int32"), ("parent", "int32"), ("q", "int32"),
                   ("start", "float64"), ("lo", "float64"), ("hi", "float64"),
                   ("closed", "bool_"), ("genuine", "bool_"))


def _pa():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:  # pragma: no cover - a declared dependency
        raise InputError("sweeps need pyarrow: pip install pyarrow") from None
    return pa, pq


def _struct(fields):
    pa, _ = _pa()
    return pa.struct([(name, getattr(pa, kind)()) for name, kind in fields])


def summary_schema(parameters: Iterable[str], measures: Iterable[str]):
    """The summary table's columns (see :mod:`clearance_hbm.sweep_summary`)."""
    pa, _ = _pa()
    f64, i64, s = pa.float64(), pa.int64(), pa.string()
    fields = [("task", i64)] + [(p, f64) for p in parameters] + [
        ("status", s), ("message", s), ("seconds", f64), ("points", i64), ("branches", i64),
        ("worker", s)]
    for m in measures:
        fields += [(f"{m}_highest", f64), (f"{m}_highest_Omega", f64),
                   (f"{m}_highest_stable", f64), (f"{m}_highest_stable_Omega", f64),
                   (f"{m}_peaks", pa.list_(_struct(PEAK_FIELDS))),
                   (f"{m}_highest_peak", f64), (f"{m}_highest_peak_Omega", f64),
                   (f"{m}_highest_stable_peak", f64), (f"{m}_highest_stable_peak_Omega", f64)]
    fields += [("folds", i64), ("hysteresis_width", f64), ("period_doublings", i64),
               ("period_doubling_Omega", pa.list_(f64)),
               ("pd_intervals", pa.list_(_struct(INTERVAL_FIELDS))), ("subharmonic", pa.bool_()),
               ("neimark_sacker", i64), ("neimark_sacker_Omega", pa.list_(f64)),
               ("unstable_fraction", f64)]
    return pa.schema(fields)


def branch_schema(parameters: Iterable[str], mu_cols: list[str], coef_cols: list[str]):
    """The long table's columns: task, the parameters, the frf CSV columns, parent, point."""
    pa, _ = _pa()
    f64, i32 = pa.float64(), pa.int32()
    fields = [("task", pa.int64())] + [(p, f64) for p in parameters] + [
        ("branch", i32), ("q", i32), ("omega", f64), ("Omega", f64), ("mean", f64),
        ("max", f64), ("min", f64), ("rms", f64), ("p2p", f64), ("regime", pa.string()),
        ("stable", pa.bool_()), ("max_abs_multiplier", f64), ("iterations", i32),
        ("residual", f64)]
    fields += [(c, f64) for c in mu_cols] + [(c, f64) for c in coef_cols]
    fields += [("parent", i32), ("point", i32)]
    return pa.schema(fields)


def loci_schema(x: str, y: str):
    """Rows of the loci table: per row of the grid (``y`` fixed) and start cell, every point of
    the period-doubling loci in (``x``, Omega) and their ends (``kind``)."""
    pa, _ = _pa()
    f64, s = pa.float64(), pa.string()
    return pa.schema([("row", pa.int64()), (y, f64), ("start", f64), ("status", s),
                      ("message", s), ("kind", s), ("locus", pa.int64()), (x, f64),
                      ("Omega", f64)])


def part_name(index: int) -> str:
    return f"part-{index:06d}.parquet"


def _replace_atomic(path: Path, mode: str, write: Callable[[Any], None]) -> None:
    """``write(fh)`` into a hidden temporary file beside ``path``, flushed and synced, then
    renamed onto ``path`` (os.replace): a reader sees the old file or the whole new one."""
    tmp = path.parent / f".{path.name}.{uuid.uuid4().hex[:8]}.tmp"
    try:
        with open(tmp, mode) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_atomic(path: Path, table) -> None:
    """Write a Parquet table to ``path`` through a hidden temporary file and os.replace."""
    _, pq = _pa()
    _replace_atomic(path, "wb", lambda fh: pq.write_table(table, fh))


def write_text_atomic(path: Path, text: str) -> None:
    _replace_atomic(path, "w", lambda fh: fh.write(text))


def read_manifest(directory: str | Path) -> dict[str, Any]:
    path = Path(directory) / MANIFEST
    if not path.is_file():
        raise InputError(f"{directory} holds no sweep (no {MANIFEST})")
    try:
        meta = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path} cannot be read as JSON: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise InputError(f"{path} is not a sweep manifest")
    if meta.get("version") != VERSION:
        raise InputError(f"{path} has format version {meta.get('version')!r}; this program "
                         f"reads version {VERSION}")
    return meta


def _differences(a: dict, b: dict) -> list[str]:
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


class SweepStore:
    """The folder of one sweep: manifest, parts, and which tasks are done."""

    def __init__(self, directory: str | Path, summary, branches) -> None:
        self.root = Path(directory)
        self.summary_dir = self.root / SUMMARY
        self.branch_dir = self.root / BRANCHES
        self.loci_dir = self.root / LOCI
        self.maps_dir = self.root / MAPS
        self.summary_schema, self.branch_schema = summary, branches

    # -- opening --------------------------------------------------------------------------------
    def open(self, manifest: dict[str, Any], overwrite: bool) -> dict[str, Any]:
        """Take the folder for the sweep described by ``manifest``: a new or empty folder, a
        folder with the same spec (resumed: its manifest is kept and returned), or, with
        ``overwrite``, anything else (the sweep's own files are removed first). Raises
        InputError for a folder holding another spec or other files, unless ``overwrite``."""
        root = self.root
        if root.exists() and not root.is_dir():
            raise InputError(f"--out {root} is a file, not a folder")
        existing = None
        if (root / MANIFEST).exists():
            try:
                existing = read_manifest(root)
            except InputError:
                if not overwrite:
                    raise InputError(f"{root} holds an unreadable sweep manifest; use "
                                     "--overwrite to replace it") from None
        if existing is not None and existing.get("spec") == manifest["spec"]:
            self._mkdirs()
            self._clean_temporaries()
            return existing
        if not overwrite:
            if existing is not None:
                diff = _differences(existing.get("spec", {}), manifest["spec"])
                raise InputError(f"{root} holds a sweep with another spec (it differs in "
                                 f"{', '.join(diff)}); use --overwrite to replace it, or "
                                 "another --out")
            if root.exists() and any(root.iterdir()):
                raise InputError(f"{root} is not empty and holds no sweep; use --overwrite "
                                 "to write the sweep into it anyway, or another --out")
        for sub in (self.summary_dir, self.branch_dir, self.loci_dir, self.maps_dir):
            if sub.is_dir():
                shutil.rmtree(sub)
        if (root / MANIFEST).exists():
            (root / MANIFEST).unlink()
        self._mkdirs()
        self.write_manifest(manifest)
        return manifest

    def _mkdirs(self) -> None:
        try:
            for sub in (self.summary_dir, self.branch_dir):
                sub.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"cannot create the sweep folder {self.root}: {exc.strerror}") \
                from None

    def _clean_temporaries(self) -> None:
        """Temporary files left by a process killed while writing."""
        for sub in (self.summary_dir, self.branch_dir, self.loci_dir):
            if sub.is_dir():
                for p in sub.glob(".*.tmp"):
                    p.unlink(missing_ok=True)

    def write_manifest(self, manifest: dict[str, Any]) -> None:
        write_text_atomic(self.root / MANIFEST, json.dumps(manifest, indent=1,
                                                           default=_jsonable) + "\n")

    # -- what is done ---------------------------------------------------------------------------
    def done(self) -> set[int]:
        """Indices of the tasks whose summary part exists."""
        if not self.summary_dir.is_dir():
            return set()
        out = set()
        for name in os.listdir(self.summary_dir):
            m = _PART.fullmatch(name)
            if m:
                out.add(int(m.group(1)))
        return out

    def statuses(self) -> dict[int, str]:
        """task -> status of every recorded task."""
        if not self.done():
            return {}
        table = read_table(self.summary_dir, self.summary_schema, ["task", "status"])
        return dict(zip(table.column("task").to_pylist(), table.column("status").to_pylist()))

    def check_parts(self, parameters: list[str], tasks: dict[int, dict[str, float]]) -> None:
        """The recorded parts belong to these tasks (same index, same parameter values)."""
        if not self.done():
            return
        table = read_table(self.summary_dir, self.summary_schema,
                           ["task"] + list(parameters)).to_pydict()
        for k, t in enumerate(table["task"]):
            where = self.summary_dir / part_name(t)
            if t not in tasks:
                raise InputError(f"{where} is not a task of this sweep; use --overwrite to "
                                 "start again")
            for name, v in tasks[t].items():
                if table[name][k] != v:
                    raise InputError(f"{where} has {name} = {table[name][k]!r}, its task "
                                     f"{v!r}; use --overwrite to start again")

    # -- writing --------------------------------------------------------------------------------
    def write(self, index: int, values: dict[str, float], summary: dict[str, Any],
              branches: dict[str, Any] | None) -> None:
        """A task's branches (if any), then its summary row: each atomically."""
        pa, _ = _pa()
        if branches is not None:
            n = len(branches["branch"])
            cols = {"task": np.full(n, index, np.int64),
                    **{k: np.full(n, float(v)) for k, v in values.items()}, **branches}
            table = pa.Table.from_pydict({f.name: cols[f.name] for f in self.branch_schema},
                                         schema=self.branch_schema)
            write_atomic(self.branch_dir / part_name(index), table)
        row = {"task": index, **values, **summary}
        table = pa.Table.from_pylist([{f.name: row.get(f.name) for f in self.summary_schema}],
                                     schema=self.summary_schema)
        write_atomic(self.summary_dir / part_name(index), table)


def read_table(directory: Path, schema, columns: list[str] | None = None,
               filters=None):
    """The parts of one table as a pyarrow Table (empty, with the schema, if there are
    none)."""
    import pyarrow.dataset as ds

    names = [n for n in os.listdir(directory) if _PART.fullmatch(n)] \
        if directory.is_dir() else []
    if not names:
        table = schema.empty_table()
        return table.select(columns) if columns else table
    try:
        dataset = ds.dataset(directory, schema=schema, format="parquet")
        return dataset.to_table(columns=columns, filter=filters)
    except (OSError, ValueError) as exc:
        raise InputError(f"{directory} cannot be read: {exc}") from None


def _jsonable(value: Any) -> Any:
    from .results_io import _jsonable as base

    return base(value)
