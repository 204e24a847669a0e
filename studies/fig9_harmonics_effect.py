"""Fig. 9: effect of the number of harmonics in the HBM, n_max = 1 against n_max = 12, and
comparison with up-sweep (NSU) and down-sweep (NSD) numerical simulation; delta_max, delta_m and
delta_min against Omega for Case 2 with alpha = 0.25.

The paper: the n_max = 1 and 12 curves differ by "around 10 to 15 dB over 0.0 < Omega < 0.5"
(the super-harmonic regime, where all higher harmonics are active); in a small regime "C"
(Omega ~ 0.44) HBM and simulation do not match, the simulation finding a period-doubling cascade
towards quasi-periodic motion where the HBM assumes a tau_p-periodic one; in the sub-harmonic
regime "D" the tau_p solution is unstable and a 2 tau_p HBM run matches the simulation exactly.

Here the HBM curves are those of studies.sweeps.hbm_curve (the n_max = 12 one with Hill stability
and switching onto the period-2 branches); the accuracy check is against the simulations, with
the HBM solved at each simulated frequency and period from the simulated orbit (hbm_at_sweep).
The dB difference is 20 log10 of the ratio of the n_max = 12 to the n_max = 1 rms (about the
mean) and of the dynamic amplitude (p2p / 2), at every n_max = 12 period-1 point below Omega 0.5.
"""

from __future__ import annotations

import sys
from typing import Sequence

import numpy as np

from clearance_hbm.branch import PERIOD_DOUBLING, FrequencyResponse
from formulation import cases

from . import figures, runner
from .curves import branch_spans, extreme, special_omegas, values_at
from .fig6_7_backlash import QUANTITIES
from .sweeps import (SimulationSweep, concat, hbm_at_sweep, hbm_curve, response_columns,
                     up_and_down)

NAME = "fig9"
TITLE = "Fig. 9: HBM n_max 1 vs 12 against NSU/NSD, Case 2 (alpha = 0.25)"
#: the paper's super-harmonic regime "0.0 < Omega < 0.5"
SUPER_LIMIT = 0.5


def db_difference(curve12: FrequencyResponse, curve1: FrequencyResponse, quantity: str,
                  below: float = SUPER_LIMIT) -> tuple[np.ndarray, np.ndarray]:
    """(Omega, 20 log10(y12 / y1)) at every period-1 point of the n_max = 12 curve below
    ``below``, y1 interpolated on the n_max = 1 period-1 curve (single-valued there: it has no
    fold below Omega 0.5, checked)."""
    w_r = curve12.reference_frequency
    b1 = curve1.branches[0]
    x1, y1 = b1.omega / w_r, b1.column(quantity)
    keep = x1 < below * 1.05
    if np.any(np.diff(x1[keep]) <= 0):
        raise RuntimeError("the n_max = 1 curve folds below Omega 0.5; no single-valued dB ratio")
    Om, db = [], []
    for b in curve12.branches:
        if b.q != 1:
            continue
        x = b.omega / w_r
        sel = (x < below) & (x >= x1.min())
        Om += list(x[sel])
        db += list(20.0 * np.log10(b.column(quantity)[sel] / np.interp(x[sel], x1, y1)))
    return np.array(Om), np.array(db)


def doubling_intervals(response: FrequencyResponse, end: float) -> list[tuple[float, float]]:
    """Omega intervals between successive period doublings of the period-1 branch (the last one
    open to ``end``): where the tau_p solution is unstable to a period-2 motion."""
    pd = sorted(special_omegas(response, PERIOD_DOUBLING, 1))
    return [(pd[i], pd[i + 1] if i + 1 < len(pd) else end) for i in range(0, len(pd), 2)]


def sweep_errors(model, sweeps: Sequence[SimulationSweep]) -> dict[str, float]:
    """Largest |NS - HBM(n_max = 12)| in max/mean/min at the sweeps' periodic points, the HBM
    solved at each simulated frequency with the simulated period (orbits of period 1 and longer
    apart)."""
    worst = {"period1": np.nan, "longer": np.nan, "period1_Omega": np.nan}
    for s in sweeps:
        ref = hbm_at_sweep(model, s, 12)
        periods = s.period
        for key, sel in (("period1", periods == 1), ("longer", periods > 1)):
            d = np.max([np.abs(s[q] - ref[q]) for q in QUANTITIES], axis=0)
            d = np.where(sel, d, np.nan)
            if np.any(np.isfinite(d)) and not np.nanmax(d) <= worst[key]:
                i = int(np.nanargmax(d))
                worst[key] = float(d[i])
                if key == "period1":
                    worst["period1_Omega"] = float(s.Omega[i])
    return worst


def run(study: runner.Study) -> None:
    model = cases.case2(0.25)
    study.describe("Case 2", model.parameters(), inferred=True)
    if study.quick:
        span, count, switching = (0.34, 0.5), 3, False
    else:
        span, count, switching = (0.2, 1.6), 71, True
    curves = {12: hbm_curve(model, *span, harmonics=12, switching=switching, log=study.log),
              1: hbm_curve(model, *span, harmonics=1, log=study.log)}
    nsu, nsd = up_and_down(model, *span, count, log=study.log)
    study.write_csv("hbm.csv", concat(response_columns(curves[12], "HBM n_max=12"),
                                      response_columns(curves[1], "HBM n_max=1")))
    study.write_csv("simulation.csv", concat(nsu.columns(), nsd.columns()))
    shaded = doubling_intervals(curves[12], span[1])

    def shade(ax) -> None:
        for k, (lo, hi) in enumerate(shaded):
            ax.axvspan(lo, hi, color="0.9", zorder=0,
                       label="tau_p solution unstable (period doubling)" if k == 0 else None)

    lines = [figures.Curve(curves[12], figures.HBM12, "-", "k"),
             figures.Curve(curves[1], figures.HBM1, "-.", "tab:blue")]
    if switching:
        lines.append(figures.Curve(curves[12], "HBM (n_max = 12), period 2 tau_p", "-",
                                   "tab:green", periods=(2, 4), lw=0.9))
    fig, _ = figures.extremes_figure(lines, [nsd, nsu], model.clearance,
                                     "Case 2 (alpha = 0.25, inferred parameters)", shade)
    study.save_figure(fig, "fig9.png")

    # -- n_max = 1 against n_max = 12 -------------------------------------------------------------
    for H in (12, 1):
        Om, value = extreme(curves[H], "max")
        study.report(f"peak_Omega_nmax{H}", Om, f"HBM n_max = {H}: peak of delta_max at Omega")
        study.report(f"peak_max_nmax{H}", value, f"HBM n_max = {H}: peak delta_max (rad)")
        study.report(f"lowest_min_nmax{H}", extreme(curves[H], "min", lowest=True)[1],
                     f"HBM n_max = {H}: lowest delta_min (rad)")
    for quantity, name in (("rms", "rms"), ("p2p", "dynamic amplitude")):
        Om, db = db_difference(curves[12], curves[1], quantity)
        i = int(np.argmax(np.abs(db)))
        study.report(f"db_{quantity}_largest", float(db[i]),
                     f"largest 20 log10(n_max 12 / n_max 1) of the {name}, "
                     f"Omega {span[0]:g}-{SUPER_LIMIT:g} (dB)")
        study.report(f"db_{quantity}_largest_Omega", float(Om[i]), "  ... at Omega")
        study.report(f"db_{quantity}_median", float(np.median(db)),
                     f"median dB difference of the {name} over the same points")
    study.report("folds_nmax1", special_omegas(curves[1], "fold"),
                 "HBM n_max = 1 folds at Omega")
    study.report("folds_nmax12", special_omegas(curves[12], "fold", 1),
                 "HBM n_max = 12 folds (period 1) at Omega")

    # -- against simulation ---------------------------------------------------------------------
    errors = sweep_errors(model, (nsu, nsd))
    study.report("max_error_period1", errors["period1"],
                 f"largest |NS - HBM(n_max = 12)| in max/mean/min at the period-1 sweep points "
                 f"(of {2 * count}), HBM solved at each simulated frequency (rad)")
    study.report("max_error_period1_Omega", errors["period1_Omega"], "  ... at Omega")
    study.report("max_error_longer_periods", errors["longer"],
                 "the same at the sweep points of period 2 or longer, HBM with that period (rad)")
    study.report("period_doublings_nmax12", special_omegas(curves[12], PERIOD_DOUBLING, 1),
                 "period doublings of the n_max = 12 period-1 branch at Omega")
    if switching:
        study.report("period2_branches", branch_spans(curves[12], 2),
                     "period-2 branches reached by switching (Omega range)")
        study.report("period4_branches", len(branch_spans(curves[12], 4)),
                     "period-4 branches reached by switching (a further doubling)")
    odd, consistent, mismatch = [], 0, []
    for s in (nsu, nsd):
        for Om, p, mx in zip(s.Omega, s.period, s["max"]):
            if p == 1:
                continue
            odd.append([s.label, float(Om), int(p)])
            here = values_at(curves[12], float(Om), "max")
            consistent += bool(here) and all(flag == 0 for _, flag in here)
            if here:
                mismatch.append((float(Om), min(abs(mx - v) for v, _ in here)))
    study.report("sweep_points_not_period1", odd,
                 "sweep points whose steady state is not period 1 [sweep, Omega, period "
                 "(0: none found)]")
    study.report("not_period1_where_hbm_unstable", [consistent, len(odd)],
                 "of those, how many lie where every n_max = 12 period-1 solution is unstable")
    for tag, inside in (("C", lambda Om: Om < 1.0), ("D", lambda Om: Om >= 1.0)):
        d = [v for Om, v in mismatch if inside(Om)]
        study.report(f"mismatch_{tag}", float(max(d)) if d else None,
                     f"largest |NS - nearest period-1 HBM| of delta_max at those points "
                     f"{'below' if tag == 'C' else 'from'} Omega 1 (rad): the paper's "
                     f"mismatch in '{tag}'")
    study.report("sweeps_periodic", [int(s.periodic.sum()) for s in (nsu, nsd)],
                 f"periodic steady states found by NSU / NSD (of {count} each)")

    study.note("Case 2 parameters are inferred (Table 3 of the paper is missing): zeta 0.025, "
               "alpha 0.25, b 0.1745 rad, F_m 0.05, F_p 0.03")
    study.note(f"the dB difference is measured from Omega {span[0]:g} (the computed range), "
               "not from 0")
    if study.quick:
        study.note("quick version: Omega 0.34-0.5, 3 sweep frequencies, no branch switching")
        return
    largest = abs(study.numbers["db_rms_largest"])
    if not 10.0 <= largest <= 15.0:
        study.note(f"the n_max 1 / 12 difference reaches {largest:.1f} dB in rms "
                   f"({abs(study.numbers['db_p2p_largest']):.1f} dB in dynamic amplitude), not "
                   "the paper's 10-15 dB")
    periods = sorted({p for _, Om, p in odd if Om < 1.0})
    if periods and 0 not in periods:
        matched = errors["longer"] < 1e-3
        study.note("near 'C' the simulation settles on periodic motion of period(s) "
                   f"{periods} tau_p, "
                   + ("which the HBM at that period matches (see max_error_longer_periods)"
                      if matched else "which the HBM at that period does not match to 1e-3")
                   + "; no quasi-periodic motion or period-doubling cascade was found with the "
                   "inferred parameters")


def main(argv: Sequence[str] | None = None) -> int:
    return runner.main(run, NAME, TITLE, argv)


if __name__ == "__main__":
    sys.exit(main())
