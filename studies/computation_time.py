"""Computation time of the Fig. 8 case (Case 2, alpha = 0.25): the HBM frequency response
against up (NSU) and down (NSD) numerical-simulation sweeps over the same Omega range, measured
side by side in one run.

The paper (Section 5): the HBM analyses, "an initial run with tau_p period for primary and super
harmonics, and a second run with 2 tau_p period for the sub-harmonic peak", take 350 s, against
"at least 3460 s" for the NSU and NSD sweeps (a ratio of 9.9), because the simulation must wait
for the steady state and refine its steps in sub- and super-harmonic and quasi-periodic regimes.
The conclusion quotes a quarter of the simulation's time.

Here the HBM run is studies.sweeps.hbm_curve with n_max = 12, N = 256 and Hill stability at every
point, once for the period-1 curve alone and once with automatic switching onto the period-2
branches (what the paper's two runs give). The sweeps are studies.sweeps.up_and_down (each
frequency started from the previous steady state, steady state to 1e-8) on a uniform grid with
Delta Omega = 0.01: the grid is our choice, stated in the output; the HBM places its points
adaptively (densely at folds), so the time per point is reported for both. Seconds depend on the
machine and its load; the ratio measured in one run is the comparable number.
"""

from __future__ import annotations

import sys
import time
from typing import Sequence

import numpy as np

from formulation import cases

from clearance_hbm.branch import FOLD

from . import figures, runner
from .curves import special_omegas
from .sweeps import hbm_curve, up_and_down

NAME = "timing"
TITLE = "Computation time: HBM (n_max = 12) vs NSU + NSD simulation sweeps, Fig. 8 case"
PAPER_HBM_S = 350.0
PAPER_NS_S = 3460.0
#: spacing of the simulation sweeps' frequency grid
SWEEP_STEP = 0.01


def timed(fn, *args, **kwargs):
    """(result, wall seconds) of one call."""
    t = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t


def run(study: runner.Study) -> None:
    model = cases.case2(0.25)
    study.describe("Case 2", model.parameters(), inferred=True)
    if study.quick:
        span, count = (0.6, 0.7), 2
    else:
        span = (0.2, 1.6)
        count = int(round((span[1] - span[0]) / SWEEP_STEP)) + 1

    period1, t_period1 = timed(hbm_curve, model, *span, harmonics=12, switching=False,
                               log=study.log)
    full, t_full = timed(hbm_curve, model, *span, harmonics=12, switching=True, log=study.log)
    (nsu, nsd), _ = timed(up_and_down, model, *span, count, log=study.log)

    step = (span[1] - span[0]) / (count - 1)
    n_period1 = len(period1.branches[0])
    n_full = sum(len(b) for b in full.branches)
    n_sims = nsu.Omega.size + nsd.Omega.size
    t_ns = nsu.seconds + nsd.seconds
    study.report("hbm_period1_s", t_period1,
                 f"HBM period-1 curve with stability, Omega {span[0]:g}-{span[1]:g} (s)")
    study.report("hbm_period1_points", n_period1, "  ... its points")
    study.report("hbm_full_s", t_full, "HBM with switching onto the period-2 branches (s)")
    study.report("hbm_full_points", n_full, "  ... its points on all branches")
    study.report("hbm_full_branches", [[b.q, len(b)] for b in full.branches],
                 "  ... its branches [period, points]")
    study.report("hbm_s_per_point", t_full / n_full, "HBM time per point (s)")
    study.report("nsu_s", nsu.seconds, f"NSU sweep, {nsu.Omega.size} frequencies (s)")
    study.report("nsd_s", nsd.seconds, f"NSD sweep, {nsd.Omega.size} frequencies (s)")
    study.report("ns_s", t_ns, "NSU + NSD (s)")
    study.report("ns_s_per_frequency", t_ns / n_sims, "simulation time per frequency (s)")
    study.report("ns_periods_integrated", int(nsu.periods_run.sum() + nsd.periods_run.sum()),
                 "excitation periods integrated by NSU + NSD")
    study.report("ratio_ns_over_hbm", t_ns / t_full,
                 f"NS / HBM time, measured here (the paper: {PAPER_NS_S:g} / {PAPER_HBM_S:g} = "
                 f"{PAPER_NS_S / PAPER_HBM_S:.1f})")
    study.report("ratio_per_point", (t_ns / n_sims) / (t_full / n_full),
                 "simulation time per frequency / HBM time per point")
    study.report("paper_ratio", PAPER_NS_S / PAPER_HBM_S, "the paper's ratio")
    study.report("sweep_grid", {"Omega_from": span[0], "Omega_to": span[1],
                                "frequencies": count,
                                "step": (span[1] - span[0]) / (count - 1)},
                 "simulation grid (each of NSU and NSD)")
    study.report("sweep_periods_found", {s.label: sorted({int(p) for p in s.period})
                                         for s in (nsu, nsd)},
                 "steady-state periods found by the sweeps (0: none)")

    study.write_csv("timing.csv", {
        "run": ["HBM period 1", "HBM with switching", "NSU", "NSD", "paper HBM", "paper NS"],
        "seconds": [t_period1, t_full, nsu.seconds, nsd.seconds, PAPER_HBM_S, PAPER_NS_S],
        "points": [n_period1, n_full, nsu.Omega.size, nsd.Omega.size, None, None],
        "measured_here": [1, 1, 1, 1, 0, 0]})
    study.write_csv("sweep_periods.csv", {
        "sweep": [nsu.label] * nsu.Omega.size + [nsd.label] * nsd.Omega.size,
        "Omega": np.concatenate([nsu.Omega, nsd.Omega]),
        "period": np.concatenate([nsu.period, nsd.period]),
        "periods_integrated": np.concatenate([nsu.periods_run, nsd.periods_run])})

    fig, axes = figures.figure(1, 2, size=(10.0, 4.0), sharex=False)
    ax = axes[0]
    names = ["HBM\nperiod 1", "HBM with\nswitching", "NSU", "NSD", "NSU +\nNSD"]
    secs = [t_period1, t_full, nsu.seconds, nsd.seconds, t_ns]
    ax.bar(names, secs, color=["0.3", "0.3", "tab:red", "tab:red", "tab:red"])
    for x, y in enumerate(secs):
        ax.annotate(f"{y:.1f} s", (x, y), ha="center", va="bottom", fontsize=8)
    ax.set_ylabel("wall time here (s)")
    ax.set_title(f"measured: NS / HBM = {t_ns / t_full:.1f} (paper {PAPER_NS_S / PAPER_HBM_S:.1f})",
                 fontsize=10)
    ax.tick_params(axis="x", labelsize=8)
    ax.grid(alpha=0.3, axis="y")
    ax = axes[1]
    for s, style in ((nsu, figures.SWEEP_MARKERS["NSU"]), (nsd, figures.SWEEP_MARKERS["NSD"])):
        ax.plot(s.Omega, s.periods_run, label=s.label, **style)
    w_r = full.reference_frequency
    for b in full.branches:
        ax.plot(b.omega / w_r, np.zeros(len(b)), "|", color="0.3", ms=6,
                label="HBM points" if b is full.branches[0] else None)
    figures.finish_axes(ax, ylabel="excitation periods integrated")
    ax.set_title("where the simulation spends its time", fontsize=10)
    study.save_figure(fig, "timing.png")

    study.note("Case 2 parameters are inferred (Table 3 of the paper is missing)")
    study.note(f"simulation grid: {count} equally spaced frequencies for each of NSU and NSD "
               f"(Delta Omega {(span[1] - span[0]) / (count - 1):.3g}), against "
               f"{n_period1} adaptively placed HBM period-1 points; a sweep gives no unstable "
               "solutions")
    folds = special_omegas(full, FOLD, 1)
    pairs = sorted((abs(a - b), min(a, b), max(a, b)) for a, b in zip(folds[::2], folds[1::2]))
    if pairs:
        width, lo, hi = pairs[0]
        study.report("narrowest_overhang", [lo, hi],
                     "narrowest overhang of the HBM period-1 curve, between folds at Omega")
        if width < step:
            study.note(f"the narrowest overhang (Omega {lo:.4f}-{hi:.4f}, {width:.4f} wide) is "
                       f"narrower than the sweep step {step:.3g}: the sweeps cannot resolve it")
    study.note("times are wall-clock on a shared machine, HBM and simulation measured in the "
               "same run; the paper's 350 s and 3460 s are from its 2005 machine and code; the "
               "period-1 HBM run comes first and includes building the CasADi Functions (also "
               "in a fresh process: those of earlier studies in the same process are reused)")
    if study.quick:
        study.note(f"quick version: Omega {span[0]:g}-{span[1]:g} and {count} sweep frequencies "
                   "only; its ratio says nothing about the paper's")


def main(argv: Sequence[str] | None = None) -> int:
    return runner.main(run, NAME, TITLE, argv)


if __name__ == "__main__":
    sys.exit(main())
