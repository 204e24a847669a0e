"""Figs. 6 and 7: max, mean and min of delta against Omega for a gear pair with backlash
(alpha = 0), Case 1 (single-sided impacts, softening) and Case 2 (double-sided impacts,
hardening); HBM with n_max = 12 and n_max = 1 against up-sweep (NSU) and down-sweep (NSD)
numerical simulation.

The paper: the n_max = 12 HBM and simulation "match with great accuracy for all frequency
spans"; Case 1 softens to Omega ~ 0.95 and n_max = 1 misses the peak (its delta_min even shows
double-sided impact, up to 50% larger); Case 2 hardens to Omega ~ 0.82 after the lower
transition is reached, and n_max = 1 is good at the peak but not around the single- to
double-sided turn "B".
"""

from __future__ import annotations

import sys
from typing import Sequence

import numpy as np

from formulation import cases

from . import figures, runner
from .curves import curve_gap, extreme
from .sweeps import concat, hbm_at_sweep, hbm_curve, response_columns, up_and_down

NAME = "fig6-7"
TITLE = "Figs. 6 and 7: backlash (alpha = 0), Cases 1 and 2, HBM n_max 12 and 1 vs NSU/NSD"
QUANTITIES = ("max", "mean", "min")


def one_case(study: runner.Study, label: str, model, Omega: tuple[float, float],
             sweep_count: int) -> dict[str, float]:
    """Curves, sweeps, figure and numbers of one case; returns the numbers the claims need."""
    study.describe(label, model.parameters(), inferred=True)
    curves = {}
    for H in (12, 1):
        curves[H] = hbm_curve(model, Omega[1], Omega[0], harmonics=H, log=study.log)
    nsu, nsd = up_and_down(model, *Omega, sweep_count, log=study.log)
    tag = label.lower().replace(" ", "")
    study.write_csv(f"{tag}_hbm.csv", concat(response_columns(curves[12], "HBM n_max=12"),
                                            response_columns(curves[1], "HBM n_max=1")))
    study.write_csv(f"{tag}_simulation.csv", concat(nsu.columns(), nsd.columns()))

    fig, _ = figures.extremes_figure(
        [figures.Curve(curves[12], figures.HBM12, "-", "k"),
         figures.Curve(curves[1], figures.HBM1, "-.", "tab:blue")], [nsd, nsu],
        model.clearance, f"{label} (alpha = 0, inferred parameters)")
    study.save_figure(fig, f"{tag}.png")

    found: dict[str, float] = {}
    for H in (12, 1):
        Om, value = extreme(curves[H], "max")
        found[f"peak_Omega_{H}"], found[f"peak_{H}"] = Om, value
        study.report(f"{tag}_peak_Omega_nmax{H}", Om, f"{label}: HBM n_max = {H} peak of "
                     f"delta_max at Omega")
        study.report(f"{tag}_peak_max_nmax{H}", value, f"{label}: HBM n_max = {H} peak delta_max")
    found["peak_change"] = study.report(
        f"{tag}_peak_nmax1_vs_nmax12", found["peak_1"] / found["peak_12"] - 1.0,
        f"{label}: relative difference of the peak delta_max, n_max = 1 against 12")
    _, lo12 = extreme(curves[12], "min", lowest=True)
    _, lo1 = extreme(curves[1], "min", lowest=True)
    study.report(f"{tag}_lowest_min_nmax12", lo12, f"{label}: lowest delta_min, n_max = 12")
    study.report(f"{tag}_lowest_min_nmax1", lo1, f"{label}: lowest delta_min, n_max = 1")
    b = model.clearance.b_minus
    found["double_12"] = study.report(f"{tag}_double_sided_nmax12", bool(lo12 < -b),
                                      f"{label}: delta_min below -b with n_max = 12 "
                                      "(double-sided impacts)")
    found["double_1"] = study.report(f"{tag}_double_sided_nmax1", bool(lo1 < -b),
                                     f"{label}: delta_min below -b with n_max = 1")

    errors = []
    for sweep in (nsu, nsd):
        ref = hbm_at_sweep(model, sweep, 12)
        for q in QUANTITIES:
            d = np.abs(sweep[q] - ref[q])
            errors.append(np.nanmax(d) if np.any(np.isfinite(d)) else np.nan)
    found["error"] = study.report(f"{tag}_max_error_hbm12_vs_simulation", float(np.nanmax(errors)),
                 f"{label}: largest |NS - HBM(n_max = 12)| in max/mean/min at the "
                 f"{2 * sweep_count} sweep points (HBM solved at each simulated frequency)")
    gaps = [curve_gap(curves[12], Om, v, "max", periods=(1,))
            for sweep in (nsu, nsd) for Om, v, q in zip(sweep.Omega, sweep["max"], sweep.period)
            if q == 1]
    found["gap"] = study.report(f"{tag}_max_gap_simulation_to_curve", max(gaps, default=np.nan),
                                f"{label}: largest distance in delta_max of a period-1 sweep "
                                "point from the n_max = 12 curve (linear interpolation between "
                                "curve points)")
    jumps = [s.label for s in (nsu, nsd)]
    study.report(f"{tag}_sweeps_periodic", [int(s.periodic.sum()) for s in (nsu, nsd)],
                 f"{label}: periodic steady states found by {' / '.join(jumps)}")
    return found


def run(study: runner.Study) -> None:
    if study.quick:
        span, count = (0.6, 1.0), 4
    else:
        span, count = (0.2, 1.6), 57
    c1 = one_case(study, "Case 1", cases.case1(0.0), span, count)
    c2 = one_case(study, "Case 2", cases.case2(0.0), span, count)
    # the paper's claims, each set against what was computed
    study.note(f"Case 1: paper softens to Omega ~ 0.95 with single-sided impacts; HBM n_max = 12 "
               f"peaks at Omega {c1['peak_Omega_12']:.3f}, "
               f"{'double' if c1['double_12'] else 'single'}-sided")
    study.note(f"Case 1: paper's n_max = 1 delta_min shows double-sided impact; here it "
               f"{'does' if c1['double_1'] else 'does not'} (peak delta_max "
               f"{100 * c1['peak_change']:+.1f}% against n_max = 12; the paper: up to 50%)")
    study.note(f"Case 2: paper hardens to Omega ~ 0.82 with double-sided impacts; HBM n_max = 12 "
               f"peaks at Omega {c2['peak_Omega_12']:.3f}, "
               f"{'double' if c2['double_12'] else 'single'}-sided; n_max = 1 peak "
               f"{100 * c2['peak_change']:+.1f}% (the paper: n_max = 1 agrees well at the peak)")
    study.note("Case 1 and Case 2 parameters are inferred (Table 3 of the paper is missing): "
               "zeta 0.025, b 0.1745 rad, F_m 0.05, F_p 0.0035 (Case 1) / 0.03 (Case 2)")


def main(argv: Sequence[str] | None = None) -> int:
    return runner.main(run, NAME, TITLE, argv)


if __name__ == "__main__":
    sys.exit(main())
