"""Where sub-harmonics exist over (alpha, F_p) for the Fig. 12/13 case (zeta 0.015, b = 1,
F_m = 0.25), cell by cell against the paper's crossover criterion l = G - Omega_P1 >= Omega_P1.

The paper (Section 6) states the criterion for three values of alpha at F_p = 0.25: "When
l >= Omega_P1, a sub-harmonic resonance will appear." Here it is checked over a map: a sweep
(:mod:`clearance_hbm.sweep`, one frequency response per cell with stability and switching onto
period-doubled branches, on a local process pool) gives per cell

- found: a genuine period-2 branch switched from the period-1 branch at a doubling above
  Omega_P1 (the Fig. 13 study's definition: sub-harmonic content above 1e-3 somewhere on it);
- Omega_P1: the Omega of the largest delta_max of the period-1 branch; G: the highest Omega
  where delta_m of that branch crosses +b or -b, located by Brent's method on the harmonic balance
  (both as in ``studies/fig13_mean_crossover.py``, here on the branch read back from the
  sweep's stored coefficients); infinity if delta_m never leaves the first stage;
- predicted: l = G - Omega_P1 >= Omega_P1; agree: predicted == found.

The period-doubling loci of each F_p row are continued in (alpha, Omega) (the sweep's
``loci``); where a locus turns in alpha a period-2 region closes, drawn over the map: the
region's boundary in alpha at that F_p as the loci find it (one per family of doublings: at
F_p = 0.3 the quick map also has a period-2 branch near the primary resonance at alpha = 0,
confirmed by simulation, a family apart from the one above Omega = 1.1).
"""

from __future__ import annotations

import math
import sys
from typing import Sequence

import numpy as np

from formulation import cases

from . import runner
from .fig13_mean_crossover import MIN_SUBHARMONIC_CONTENT, crossings, primary_peak

NAME = "subharmonic-map"
TITLE = ("Sub-harmonic map over (alpha, F_p), Fig. 12/13 case: where period-2 branches exist "
         "against the crossover criterion l = G - Omega_P1 >= Omega_P1")


def grid(quick: bool) -> dict:
    if quick:
        return {"alpha": (0.0, 0.15), "Fp": (0.25, 0.3), "span": (2.0, 0.7), "H": 4}
    return {"alpha": tuple(float(a) for a in np.linspace(0.0, 0.25, 6)),
            "Fp": tuple(float(f) for f in np.linspace(0.15, 0.3, 4)), "span": (2.0, 0.25),
            "H": 12}


def cell_criterion(sweep, row) -> dict:
    """G, Omega_P1, l, predicted and found of one recorded cell."""
    task = int(row["task"])
    branches = sweep.branches(task)
    main = next(b for b in branches if b.parent is None)
    model = main.model
    cross = crossings(main, model.clearance.b_plus) + crossings(main, -model.clearance.b_minus)
    G = max((c["Omega"] for c in cross), default=math.inf)
    P1 = primary_peak(main)[0]
    intervals = list(row["pd_intervals"]) if row["pd_intervals"] is not None else []
    found = any(iv["genuine"] and iv["q"] == 2 and iv["parent"] == main.index and
                iv["start"] > P1 for iv in intervals)
    ell = G - P1
    return {"G": G, "G_crossings": len(cross), "Omega_P1": P1, "l": ell,
            "predicted": bool(ell >= P1), "found": bool(found)}


def run(study: runner.Study) -> None:
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    from clearance_hbm.frf import FRFOptions
    from clearance_hbm.sweep import Grid, SweepSpec, load_sweep, run_sweep, same_spec
    from clearance_hbm.sweep_maps import _edges
    from formulation.residual import HBSettings

    from .sweeps import samples_for

    g = grid(study.quick)
    base = cases.fig12(0.25)
    study.describe("Fig. 12/13 case", base.parameters(), inferred=False)
    spec = SweepSpec(base, (Grid("alpha", g["alpha"]), Grid("Fp", g["Fp"])),
                     omega_start=g["span"][0], omega_end=g["span"][1],
                     settings=HBSettings(g["H"], samples_for(g["H"])),
                     options=FRFOptions(max_period=2), measures=("max",))
    folder = study.path("sweep")
    resumed = same_spec(folder, spec)
    report = run_sweep(spec, folder, overwrite=not resumed, loci=True,
                       progress=False if study.options.quiet else None)
    study.log(report.message)
    sweep = load_sweep(folder)
    df = sweep.summary
    rows = []
    for _, r in df.iterrows():
        out = {"alpha": float(r["alpha"]), "Fp": float(r["Fp"]), "status": r["status"]}
        if r["status"] == "ok":
            out.update(cell_criterion(sweep, r))
        else:
            out.update({"G": math.nan, "G_crossings": 0, "Omega_P1": math.nan, "l": math.nan,
                        "predicted": None, "found": None})
        out["agree"] = None if out["found"] is None else out["predicted"] == out["found"]
        rows.append(out)
    study.write_csv("subharmonic_map.csv", {k: [r[k] for r in rows] for k in rows[0]})

    # the map: found (colour) and predicted (marker), the loci's period-2 region ends
    xs, ys = np.array(sorted(g["alpha"])), np.array(sorted(g["Fp"]))
    Z = np.full((len(ys), len(xs)), np.nan)
    for r in rows:
        if r["found"] is not None:
            Z[list(ys).index(r["Fp"]), list(xs).index(r["alpha"])] = float(r["found"])
    fig, ax = plt.subplots(figsize=(6.8, 4.8))
    ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(Z), shading="flat",
                  cmap=ListedColormap(["#dde6f0", "#d9534f"]), vmin=0, vmax=1)
    for r in rows:
        if r["predicted"] is None:
            ax.plot(r["alpha"], r["Fp"], "kx")
            continue
        ax.plot(r["alpha"], r["Fp"], "s" if r["predicted"] else "o", ms=9,
                mfc="k" if r["predicted"] else "w", mec="k")
        if not r["agree"]:
            ax.plot(r["alpha"], r["Fp"], "*", ms=16, mfc="none", mec="gold", mew=1.5)
    loci = sweep.loci
    ends = loci[loci["kind"] == "doubling_interval_end"] if loci is not None else None
    if ends is not None and len(ends):
        ax.plot(ends["alpha"], ends["Fp"], "D", mfc="w", mec="tab:blue", ms=7, ls="none")
    ax.plot([], [], "s", mfc="k", mec="k", ls="none", label="criterion l >= Omega_P1 holds")
    ax.plot([], [], "o", mfc="w", mec="k", ls="none", label="criterion fails")
    ax.plot([], [], "*", mfc="none", mec="gold", ls="none", ms=12, label="criterion disagrees")
    ax.plot([], [], "D", mfc="w", mec="tab:blue", ls="none",
            label="period-2 region closes (PD locus turns in alpha)")
    ax.set_xlabel("alpha")
    ax.set_ylabel("F_p")
    ax.set_title("red: period-2 branch above Omega_P1 found; blue-grey: none", fontsize=9)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
    study.save_figure(fig, "subharmonic_map.png")

    ok = [r for r in rows if r["found"] is not None]
    agree = [r for r in ok if r["agree"]]
    study.report("cells", len(rows), "cells of the map")
    study.report("cells_failed", len(rows) - len(ok), "cells whose frequency response failed "
                 "or did not cover the range (not evaluated)")
    study.report("cells_found", sum(r["found"] for r in ok),
                 "cells with a period-2 branch above Omega_P1")
    study.report("cells_predicted", sum(r["predicted"] for r in ok),
                 "cells where l >= Omega_P1 (the criterion predicts one)")
    study.report("cells_agree", len(agree), "cells where the criterion agrees with the HBM")
    study.report("disagreements", [[r["alpha"], r["Fp"], r["predicted"], r["found"]]
                                   for r in ok if not r["agree"]],
                 "cells where it does not: [alpha, F_p, predicted, found]")
    for fp in g["Fp"]:
        row = sorted((r for r in ok if r["Fp"] == fp), key=lambda r: r["alpha"])
        alphas = ", ".join(f"{r['alpha']:g}" for r in row)
        study.report(f"Fp{fp:g}_found", [r["found"] for r in row],
                     f"F_p {fp:g}: found, alpha {alphas}")
        study.report(f"Fp{fp:g}_predicted", [r["predicted"] for r in row],
                     f"F_p {fp:g}: predicted")
        if ends is not None:
            e = sorted({round(float(a), 6) for a in ends[ends["Fp"] == fp]["alpha"]})
            study.report(f"Fp{fp:g}_region_ends_at_alpha", e,
                         f"F_p {fp:g}: alpha where a period-doubling locus turns (a period-2 "
                         "region ends there; one value per family of doublings)")
    study.report("sweep_tasks", [report.tasks, report.computed, report.skipped, report.failed],
                 "sweep tasks: total, computed, skipped (resumed), failed")
    study.note("found uses the Fig. 13 study's definition (a genuine period-2 branch switched "
               "at a doubling above Omega_P1); G and Omega_P1 are located on the period-1 "
               "branch read back from the sweep's stored coefficients.")
    study.note(f"the period-2 content threshold is {MIN_SUBHARMONIC_CONTENT:g}; the sweep's "
               f"files (Parquet tables, manifest, design maps) are in {folder}/")
    if study.quick:
        study.note(f"quick version: n_max = {g['H']}, Omega {g['span'][1]}-{g['span'][0]}, "
                   f"{len(rows)} cells")


def main(argv: Sequence[str] | None = None) -> int:
    return runner.main(run, NAME, TITLE, argv)


if __name__ == "__main__":
    sys.exit(main())
