"""Fig. 12: HBM (n_max = 12) with its unstable parts against numerical simulation, F_m = F_p =
0.25, b = 1, zeta = 0.015, alpha = 0.25 (parameters stated in the caption).

The paper: in the sub-harmonic regime "E" (Omega > 1.0) numerical simulation (NS) and the HBM
"agree very well even at the sub-harmonic resonant peak" (the HBM re-run with period 2 tau_p,
Section 2: q omega_p in place of omega); around the super-harmonic regimes "F" the simulations
"generate only the periodic stable solutions. Therefore, such simulations miss the unstable
parts". The analog-computer simulations (AS) of the figure are not available here.

What is drawn: the rms of delta about its mean (the standard deviation the analog computer
measured) and delta_max / delta_min, each against Omega; the period-1 HBM curve in black, the
switched period-2 (and period-4) branches in their own colours, unstable parts dashed (Hill
stability), NSD circles and NSU asterisks. Every NS point with a periodic steady state is checked
against the HBM Newton-solved at its frequency from its own orbit (period 1 or 2).
"""

from __future__ import annotations

import sys
from typing import Sequence

import numpy as np

from clearance_hbm.branch import FrequencyResponse
from clearance_hbm.plots import stability_runs
from formulation import cases
from formulation.equations import Model

from . import figures, runner
from .sweeps import (QUANTITIES, SimulationSweep, concat, hbm_at_sweep, hbm_curve,
                     response_columns, simulation_sweep)

NAME = "fig12"
TITLE = "Fig. 12: HBM (n_max = 12) with unstable parts vs NSU/NSD, F_m = F_p = 0.25, alpha = 0.25"
ALPHA = 0.25
#: colours of the HBM branches by period (NSD circles are red, so period 2 is not)
PERIOD_COLOURS = {1: "k", 2: "tab:blue", 4: "tab:green"}
#: a sweep point "lies on" an HBM stretch if its max and min are this close to the stretch's,
#: interpolated linearly between continuation points (rad): loose, as the points can be far
#: apart, yet far below the distance between coexisting solutions away from bifurcations
ON_RUN_TOL = 1e-2


def stability_stretches(response: FrequencyResponse, flag: int) -> list[dict]:
    """Every stretch of every branch with stability ``flag`` (1 stable, 0 unstable): its period,
    points and Omega interval, which ends at the located special points where there are some
    (the points themselves can lie well inside it where the continuation steps are long)."""
    w_r = response.reference_frequency
    runs = []
    for b in response.branches:
        x = b.omega / w_r
        for start, stop, f in stability_runs(b.stable):
            if f != flag:
                continue
            # a run's slice reaches one point into the next run: ``last`` is its own last one
            last = stop - 1 if b.stable[stop - 1] == flag else stop - 2
            ends = [x[start], x[last]]
            for sp in b.special:
                if sp.index == start - 1:
                    ends[0] = sp.omega / w_r
                if sp.index == last:
                    ends[1] = sp.omega / w_r
            # the neighbouring points too, so that the segments reach the bifurcations
            lo, hi = max(start - 1, 0), min(last + 2, len(b))
            runs.append({"branch": b.index, "q": b.q, "Omega": x[lo:hi],
                         "max": b.column("max")[lo:hi], "min": b.column("min")[lo:hi],
                         "interval": (float(min(ends)), float(max(ends)))})
    return runs


def lies_on(run: dict, Om: float, period: int, mx: float, mn: float) -> bool:
    """Is a sweep point (Om, period, max, min) on the run: inside its Omega interval, of its
    period, and max and min within ON_RUN_TOL of a segment of the run bracketing Om?"""
    lo, hi = run["interval"]
    if period != run["q"] or not lo <= Om <= hi:
        return False
    x = run["Omega"]
    for j in range(len(x) - 1):
        a, b = x[j], x[j + 1]
        if min(a, b) <= Om <= max(a, b) and a != b:
            t = (Om - a) / (b - a)
            ymax = run["max"][j] + t * (run["max"][j + 1] - run["max"][j])
            ymin = run["min"][j] + t * (run["min"][j + 1] - run["min"][j])
            if abs(ymax - mx) < ON_RUN_TOL and abs(ymin - mn) < ON_RUN_TOL:
                return True
    return False


def merge(intervals: list[tuple[float, float]]) -> list[list[float]]:
    out: list[list[float]] = []
    for lo, hi in sorted(intervals):
        if out and lo <= out[-1][1]:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append([lo, hi])
    return out


def draw(study: runner.Study, response: FrequencyResponse, nsu: SimulationSweep,
         nsd: SimulationSweep, model: Model, H: int) -> None:
    fig, axes = figures.figure(2, 1, size=(7.5, 7.0))
    for ax, quantities in zip(axes, (("rms",), ("max", "min"))):
        for k, q in enumerate(quantities):
            for period, colour in PERIOD_COLOURS.items():
                label = None
                if k == 0:
                    label = f"HBM (n_max = {H})" + ("" if period == 1 else f", period {period}")
                figures.draw_hbm(ax, response, q, label if any(
                    b.q == period for b in response.branches) else None, "-", colour,
                    periods=(period,))
            figures.draw_sweep(ax, nsd, q, label="NSD" if k == 0 else "_NSD")
            figures.draw_sweep(ax, nsu, q, label="NSU" if k == 0 else "_NSU")
            # orbits of a period no HBM branch has: say which
            periods = {b.q for b in response.branches}
            for sweep in (nsu, nsd):
                for o, y, p in zip(sweep.Omega, sweep[q], sweep.period):
                    if p > 0 and p not in periods and q != "min":
                        ax.annotate(f"{sweep.label}: period {p}", (o, y), fontsize=6,
                                    xytext=(-4 if o > 1.5 else 4, 6), color="0.3",
                                    textcoords="offset points", ha="right" if o > 1.5
                                    else "left")
        if "max" in quantities:
            figures.draw_transitions(ax, model.clearance.b_plus, model.clearance.b_minus)
        figures.finish_axes(ax, ylabel="delta_rms (rad)" if "rms" in quantities
                            else "delta_max, delta_min (rad)", xlabel=ax is axes[-1],
                            legend=ax is axes[0])
    axes[0].plot([], [], "--", color="0.3", lw=0.9, label="unstable (dashed)")
    axes[0].legend(loc="best", fontsize=7)
    axes[0].set_title("Fig. 12: F_m = F_p = 0.25, b = 1, zeta = 0.015, alpha = 0.25 "
                      "(AS not available)", fontsize=9)
    axes[1].text(0.99, 0.97, "upper set: delta_max, lower set: delta_min",
                 transform=axes[1].transAxes, ha="right", va="top", fontsize=7, color="0.3")
    study.save_figure(fig, "fig12.png")


def run(study: runner.Study) -> None:
    model = cases.fig12(ALPHA)
    study.describe("Fig. 12", model.parameters(), inferred=False)
    if study.quick:
        span, H = (1.0, 2.0), 6
        up, down = [1.3, 1.45], [1.4]
    else:
        span, H = (0.2, 2.0), 12
        up = list(np.linspace(*span, 37))
        down = up[::-1]
    response = hbm_curve(model, span[1], span[0], harmonics=H, log=study.log)
    nsu = simulation_sweep(model, up, "NSU", log=study.log)
    nsd = simulation_sweep(model, down, "NSD", log=study.log)
    study.write_csv("fig12_hbm.csv", response_columns(response, f"HBM n_max={H}"))
    study.save_response(response, "fig12_response")
    draw(study, response, nsu, nsd, model, H)

    w_r = response.reference_frequency
    specials = [{"kind": sp.kind, "Omega": round(sp.omega / w_r, 6),
                 "q": response.branch(sp.branch).q} for sp in response.special_points]
    study.report("special_points", specials, f"special points of HBM n_max = {H} (q = period of "
                 "the branch they lie on)")
    pds = sorted(s["Omega"] for s in specials if s["kind"] == "period_doubling" and s["q"] == 1)
    study.report("period_doublings_period1", pds, "period doublings on the period-1 branch at "
                 "Omega")
    # region "E": the period-2 branch(es) above Omega = 1
    sub = [b for b in response.branches if b.q == 2 and len(b) and b.omega.min() / w_r > 1.0]
    if sub:
        top = max(sub, key=lambda b: float(b.column("max").max()))
        i = int(np.argmax(top.column("max")))
        study.report("subharmonic_peak_Omega", float(top.omega[i] / w_r),
                     "region E: peak of delta_max of the period-2 branch at Omega")
        study.report("subharmonic_peak_max", float(top.column("max")[i]),
                     "region E: peak delta_max of the period-2 branch (rad)")

    # NS against HBM at the NS frequencies, per period of the simulated orbit
    rows: dict[str, list] = {k: [] for k in ("sweep", "Omega", "period", "q_hbm",
                                             *[f"ns_{q}" for q in QUANTITIES],
                                             *[f"hbm_{q}" for q in QUANTITIES])}
    errors: dict[int, list[float]] = {}
    region_e: list[float] = []
    for sweep in (nsu, nsd):
        ref = hbm_at_sweep(model, sweep, 12)
        for i, Om in enumerate(sweep.Omega):
            rows["sweep"].append(sweep.label)
            rows["Omega"].append(Om)
            rows["period"].append(int(sweep.period[i]))
            rows["q_hbm"].append(ref["q"][i])
            for q in QUANTITIES:
                rows[f"ns_{q}"].append(sweep[q][i])
                rows[f"hbm_{q}"].append(ref[q][i])
            if np.isfinite(ref["q"][i]):
                e = max(abs(sweep[q][i] - ref[q][i]) for q in ("max", "mean", "min"))
                errors.setdefault(int(sweep.period[i]), []).append(e)
                if int(sweep.period[i]) == 2 and Om > 1.0:
                    region_e.append(e)
    study.write_csv("fig12_simulation.csv", concat(nsu.columns(), nsd.columns()))
    study.write_csv("fig12_ns_vs_hbm.csv", rows)
    periods = np.concatenate([nsu.period, nsd.period])
    for q in sorted(set(int(p) for p in periods if p > 0) | {1, 2}):
        e = errors.get(q, [])
        solved = int(np.sum(periods == q))
        study.report(f"max_error_period{q}", float(max(e)) if e else float("nan"),
                     f"largest |NS - HBM(n_max = 12)| in max/mean/min at the periodic "
                     f"period-{q} sweep points (HBM Newton-solved with q = {q} from each "
                     f"simulated orbit; {len(e)} of {solved} converged)")
    study.report("max_error_region_E", float(max(region_e)) if region_e else float("nan"),
                 f"largest |NS - HBM| at the {len(region_e)} period-2 sweep points above "
                 "Omega 1 (region E)")
    Omegas = np.concatenate([nsu.Omega, nsd.Omega])
    labels = [nsu.label] * len(nsu.Omega) + [nsd.label] * len(nsd.Omega)
    for value in sorted(set(int(p) for p in periods) - {1}):
        found = sorted((lab, round(float(o), 4)) for lab, o, p in zip(labels, Omegas, periods)
                       if p == value)
        what = "not periodic" if value == 0 else f"period {value}"
        study.report("not_periodic_points" if value == 0 else f"period{value}_points",
                     [f"{lab} {o:g}" for lab, o in found], f"sweep points of {what}")
    reachable = {int(b.q) for b in response.branches}
    beyond = sorted(set(int(p) for p in periods if p > 0) - reachable)
    if beyond:
        study.note(f"The sweeps found orbits of period {beyond} (excitation periods), which the "
                   "HBM curve does not contain: branch switching reaches only the periods "
                   "doubled from period 1 (2, 4); the HBM solved with that q at those "
                   "frequencies from the simulated orbit is compared above.")

    # unstable HBM parts: which of them did any sweep point land on?
    def on_run(r: dict) -> bool:
        return any(lies_on(r, o, int(p), mx, mn) for s in (nsu, nsd) for o, mx, mn, p in
                   zip(s.Omega, s["max"], s["min"], s.period))

    runs = stability_stretches(response, 0)
    missed = [r["interval"] for r in runs if not on_run(r)]
    study.report("unstable_parts", len(runs), "unstable stretches of the HBM branches")
    study.report("unstable_parts_reached", len(runs) - len(missed), "of them with a sweep "
                 f"point on them (same period, max and min within {ON_RUN_TOL} rad)")
    study.report("unstable_Omega_not_reached", [[round(a, 4), round(b, 4)] for a, b in
                                                merge(missed)],
                 "Omega ranges covered by unstable HBM parts that no sweep point reached")

    study.note("The analog-computer simulations (AS, squares in the paper's Fig. 12) are not "
               "available; only NS (this library's time integration) and the HBM are compared.")
    study.note("Drawn: delta_rms (rms about the mean, the standard deviation the analog "
               "simulations reported) and delta_max / delta_min; the period-2 and period-4 "
               "branches switched at period doublings are drawn in their own colours.")
    if study.quick:
        study.note(f"quick version: HBM n_max = {H} on Omega {span[0]}-{span[1]} only (region "
                   "E), NSU at Omega 1.3 and 1.45, NSD at 1.4")


def main(argv: Sequence[str] | None = None) -> int:
    return runner.main(run, NAME, TITLE, argv)


if __name__ == "__main__":
    sys.exit(main())
