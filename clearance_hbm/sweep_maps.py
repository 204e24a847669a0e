"""Design maps of a two-parameter grid, and the period-doubling loci drawn over them.

A grid with two axes of several values each (x the first, y the second; further axes of one
value only, no sample) gives heat maps (PNG, ``DIR/maps/``) of the cells' highest peak and
highest stable peak of the first measure, the hysteresis width, the share of the band without a
stable period-1 response, and the region where a sub-harmonic branch exists. Failed cells are
grey with a cross.

Loci (``loci=True``): in every row of the grid (y fixed) each run of neighbouring cells with a
period doubling gives tasks that continue the period doublings of its first and of its last
cell in (x, Omega) with :func:`clearance_hbm.loci.locus` (minimally augmented systems, exactly
on the bifurcation); a family of doublings present at one end of the run only is so continued
as well (one present at both ends is then found twice, the same curve). Where a locus turns
in x the two doublings of a period-doubling interval meet and the sub-harmonic region ends
(``doubling_interval_end``): those x values, row by row, are the region's boundary as the loci
find it, drawn as white circles over the maps; the loci themselves, in (x, Omega), are in
``maps/pd_loci.png``. They run on the sweep's executor and are stored like the tasks
(``DIR/loci.parquet/``, one part per row and start cell, written atomically, skipped when
present).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from formulation.errors import InputError

from .problem import HBProblem
from .sweep_store import SweepStore, loci_schema, part_name, write_atomic
from .sweep_summary import FAILED, OK, TaskJob, _LOCK, model_at

#: heat maps: column (with {m}: the first measure) -> title
MAPS = (("{m}_highest_peak", "highest {m} peak"),
        ("{m}_highest_stable_peak", "highest stable {m} peak"),
        ("hysteresis_width", "hysteresis width (Omega between two folds)"),
        ("unstable_fraction", "share of the band without a stable period-1 response"),
        ("subharmonic", "sub-harmonic branch exists"))


def two_parameter_grid(spec) -> tuple[Any, Any] | None:
    """(x axis, y axis) of a grid with exactly two axes of several values and no sample."""
    if spec.sample is not None:
        return None
    axes = [g for g in spec.grid if len(g.values) > 1]
    return (axes[0], axes[1]) if len(axes) == 2 else None


def _fixed(spec) -> dict[str, float]:
    return {g.name: g.values[0] for g in spec.grid if len(g.values) == 1}


# -- loci ---------------------------------------------------------------------------------------
def locus_task(problem: HBProblem, job: TaskJob, fixed: dict[str, float], x: str,
               x_range: tuple[float, float], x_start: float, y: str, y_value: float,
               row: int) -> dict[str, Any]:
    """The period-doubling loci in (x, Omega) from the cell (x_start, y_value): rows of the loci
    table (never raises: a failure is one row with its message)."""
    from .loci import LocusOptions, locus

    with _LOCK:
        base = {"row": row, y: y_value, "start": x_start}
        try:
            import warnings

            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message=".*recommended.*")
                model = model_at(problem.model, {**fixed, y: y_value, x: x_start})
                scale = 1.0 if job.omega_unit == "rad/s" else model.reference_frequency()
                frf = dataclasses.replace(job.options, branch_switching=False)
                result = locus(model, "period-doubling", x, x_range[0], x_range[1],
                               job.omega_start * scale, job.omega_end * scale,
                               problem.settings, LocusOptions(frf=frf))
        except Exception as exc:  # recorded, never raised
            text = str(exc) if isinstance(exc, InputError) else \
                f"internal error ({type(exc).__name__}): {exc}"
            return {"rows": [{**base, "status": FAILED, "message": text, "kind": None,
                              "locus": None, x: math.nan, "Omega": math.nan}]}
        w_r = result.reference_frequency
        rows = []
        for lc in result.loci:
            for p in lc.points:
                rows.append({"kind": "point", "locus": lc.index, x: p.parameter,
                             "Omega": p.omega / w_r})
        for e in result.events:
            rows.append({"kind": e.kind, "locus": e.locus, x: e.parameter,
                         "Omega": e.omega / w_r})
        status = OK if all(lc.success for lc in result.loci) else FAILED
        message = "; ".join([result.message] + [f"locus {lc.index}: " + "; ".join(lc.messages)
                                                for lc in result.loci])
        if not rows:
            rows = [{"kind": None, "locus": None, x: math.nan, "Omega": math.nan}]
        return {"rows": [{**base, "status": status, "message": message, **r} for r in rows]}


def period_doubling_loci(spec, store: SweepStore, pool) -> list[Path]:
    """Run the loci tasks of a two-parameter grid on ``pool`` (module docstring); returns the
    loci folder."""
    import concurrent.futures as cf

    import pyarrow as pa

    from .sweep_store import read_table

    axes = two_parameter_grid(spec)
    if axes is None:
        return []
    gx, gy = axes
    schema = loci_schema(gx.name, gy.name)
    summary = read_table(store.summary_dir, store.summary_schema,
                         ["task", gx.name, gy.name, "status", "period_doublings"]).to_pydict()
    cells = {(summary[gx.name][k], summary[gy.name][k]): (summary["status"][k] == OK and
                                                         (summary["period_doublings"][k] or 0)
                                                         > 0)
             for k in range(len(summary["task"]))}
    store.loci_dir.mkdir(parents=True, exist_ok=True)
    problem, job, fixed = spec.problem(), spec.job(), _fixed(spec)
    x_range = (min(gx.values), max(gx.values))
    xs = sorted(gx.values)
    futures = {}
    for j, yv in enumerate(gy.values):
        runs, run = [], []
        for xv in xs:
            if cells.get((xv, yv)):
                run.append(xv)
            elif run:
                runs.append(run)
                run = []
        if run:
            runs.append(run)
        for r, cells_run in enumerate(runs):
            # from both ends of the run: a family of doublings found at one end only (two
            # families can share a run) is continued too; one family from both ends is the
            # same locus twice
            for e, start in enumerate(dict.fromkeys((cells_run[0], cells_run[-1]))):
                path = store.loci_dir / part_name(j * 1000 + 2 * r + e)
                if path.exists():
                    continue
                fut = pool.executor.submit(locus_task, problem, job, fixed, gx.name, x_range,
                                           start, gy.name, yv, j)
                futures[fut] = path
    for fut in cf.as_completed(futures):
        rows = fut.result()["rows"]
        table = pa.Table.from_pylist([{f.name: r.get(f.name) for f in schema} for r in rows],
                                     schema=schema)
        write_atomic(futures[fut], table)
    return [store.loci_dir]


# -- maps ---------------------------------------------------------------------------------------
def _edges(values: np.ndarray) -> np.ndarray:
    v = np.sort(np.asarray(values, float))
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def design_maps(sweep, out: str | Path | None = None) -> list[Path]:
    """Heat maps (PNG) of a two-parameter grid sweep (module docstring) into ``out``
    (default ``DIR/maps``); [] for any other sweep."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    spec = sweep.spec
    axes = two_parameter_grid(spec)
    if axes is None:
        return []
    gx, gy = axes
    out = Path(out) if out is not None else sweep.directory / "maps"
    out.mkdir(parents=True, exist_ok=True)
    df = sweep.summary
    xs, ys = np.sort(np.array(gx.values)), np.sort(np.array(gy.values))
    ix = {v: k for k, v in enumerate(xs)}
    iy = {v: k for k, v in enumerate(ys)}
    failed = np.zeros((len(ys), len(xs)), bool)
    missing = np.ones((len(ys), len(xs)), bool)
    for _, r in df.iterrows():
        i, j = iy.get(r[gy.name]), ix.get(r[gx.name])
        if i is None or j is None:
            continue
        missing[i, j] = False
        failed[i, j] = r["status"] == FAILED
    loci = sweep.loci
    ends = None
    if loci is not None and len(loci):
        ends = loci[loci["kind"] == "doubling_interval_end"]
    m = spec.measures[0]
    files = []
    for column, title in MAPS:
        column, title = column.format(m=m), title.format(m=m)
        Z = np.full((len(ys), len(xs)), np.nan)
        for _, r in df.iterrows():
            i, j = iy.get(r[gy.name]), ix.get(r[gx.name])
            if i is None or j is None or r["status"] == FAILED:
                continue
            v = r[column]
            Z[i, j] = math.nan if v is None or (isinstance(v, float) and math.isnan(v)) \
                else float(v)
        fig, ax = plt.subplots(figsize=(6.4, 4.8))
        if column == "subharmonic":
            cmap = ListedColormap(["#dde6f0", "#d9534f"])
            mesh = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(Z), cmap=cmap,
                                 vmin=0, vmax=1, shading="flat")
            bar = fig.colorbar(mesh, ax=ax, ticks=[0.25, 0.75])
            bar.ax.set_yticklabels(["no", "yes"])
        else:
            mesh = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(Z),
                                 cmap="viridis", shading="flat")
            fig.colorbar(mesh, ax=ax, label=column)
        bad = np.argwhere(failed)
        if bad.size:
            ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_where(~failed, failed * 1.0),
                          cmap=ListedColormap(["0.6"]), shading="flat")
            ax.plot(xs[bad[:, 1]], ys[bad[:, 0]], "kx", ms=6, ls="none", label="failed")
        if ends is not None and len(ends):
            ax.plot(ends[gx.name], ends[gy.name], "o", mfc="w", mec="k", ms=6, ls="none",
                    label="end of a period-doubling interval (locus in "
                          f"{gx.name}, Omega)")
        if (ends is not None and len(ends)) or bad.size:
            ax.legend(fontsize=7, loc="best")
        ax.set_xlabel(gx.name)
        ax.set_ylabel(gy.name)
        ax.set_title(title + ("" if not missing.any() else
                              f" ({int(missing.sum())} cell(s) not computed yet)"), fontsize=10)
        fig.tight_layout()
        path = out / f"map_{column.replace(':', '_').replace('@', '_')}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)
    if loci is not None and len(loci):
        files.append(_loci_figure(loci, gx.name, gy.name, out / "pd_loci.png"))
    return files


def _loci_figure(loci, x: str, y: str, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    pts = loci[loci["kind"] == "point"]
    values = sorted(set(pts[y]))
    cmap = plt.get_cmap("viridis")
    for k, yv in enumerate(values):
        colour = cmap(k / max(1, len(values) - 1))
        for _, grp in pts[pts[y] == yv].groupby(["start", "locus"]):
            ax.plot(grp[x], grp["Omega"], "-", color=colour, lw=1.2)
        ax.plot([], [], "-", color=colour, label=f"{y} = {yv:.4g}")
    ends = loci[loci["kind"] == "doubling_interval_end"]
    ax.plot(ends[x], ends["Omega"], "o", mfc="w", mec="k", ls="none",
            label="end of a period-doubling interval")
    ax.set_xlabel(x)
    ax.set_ylabel("Omega")
    ax.set_title(f"period-doubling loci in ({x}, Omega), one per row of the grid", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
